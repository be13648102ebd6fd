"""The free-strip curves l(I), h(I), kappa(I): loading the table and interpolating it.

The table (``lcetaichi/data/free_strip_along.csv`` by default; provisional laminate estimate
until the FE regenerates it with ``lcetaichi free-strip``) has the columns
``intensity_mW_cm2, length_ratio, thickness_ratio, curvature_rad_per_um,
curvature_per_current_rad_per_um``; ``#`` lines are comments (the generator's parameters).
Curvature is per reference length, positive = bending towards the light.

Interpolation is a C2 cubic spline in intensity (the beam model differentiates through it in
continuation); intensities beyond the table end are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from lcetaichi.analytic.laminate import TABLE_COLUMNS
from lcetaichi.errors import LceError

__all__ = ["FreeStripTable", "FreeStripProps", "load_free_strip_table", "DEFAULT_TABLE"]

DEFAULT_TABLE = Path(__file__).resolve().parent.parent / "data" / "free_strip_along.csv"


class FreeStripTableError(LceError, ValueError):
    """A free-strip table that cannot be read or does not cover the requested intensity."""


@dataclass(frozen=True)
class FreeStripProps:
    """Steady free-strip properties at one intensity.

    ``length_ratio`` and ``thickness_ratio`` are dimensionless; ``curvature_rad_per_um`` is
    per reference length (positive towards the light).
    """

    intensity_mW_cm2: float
    length_ratio: float
    thickness_ratio: float
    curvature_rad_per_um: float


class FreeStripTable:
    """Interpolated free-strip curves; ``props(I)`` gives l, h and kappa at intensity I (mW/cm^2)."""

    def __init__(self, columns: dict[str, np.ndarray], source: str, header: list[str]):
        self.columns = columns
        self.source = source
        self.header = header
        i = columns["intensity_mW_cm2"]
        self.intensity_range = (float(i[0]), float(i[-1]))
        self._splines = {
            name: CubicSpline(i, columns[name], bc_type="natural")
            for name in ("length_ratio", "thickness_ratio", "curvature_rad_per_um")
        }

    def props(self, intensity_mW_cm2: float) -> FreeStripProps:
        """Interpolated properties at ``intensity_mW_cm2`` (must lie inside the table)."""
        lo, hi = self.intensity_range
        I = float(intensity_mW_cm2)
        if not lo - 1e-9 <= I <= hi + 1e-9:
            raise FreeStripTableError(
                f"intensity {I} mW/cm2 is outside the free-strip table {self.source} "
                f"({lo}..{hi} mW/cm2); extend the table (lcetaichi analytic laminate --max ...)")
        I = min(max(I, lo), hi)
        return FreeStripProps(
            intensity_mW_cm2=I,
            length_ratio=float(self._splines["length_ratio"](I)),
            thickness_ratio=float(self._splines["thickness_ratio"](I)),
            curvature_rad_per_um=float(self._splines["curvature_rad_per_um"](I)),
        )


def load_free_strip_table(path: str | Path | None = None) -> FreeStripTable:
    """Read a free-strip CSV (default: the packaged table) into an interpolating table."""
    path = Path(path) if path is not None else DEFAULT_TABLE
    try:
        text = path.read_text()
    except OSError as exc:
        raise FreeStripTableError(f"cannot read free-strip table {path}: {exc}") from exc
    header = [ln[1:].strip() for ln in text.splitlines() if ln.startswith("#")]
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    names = [c.strip() for c in rows[0].split(",")]
    missing = [c for c in TABLE_COLUMNS[:4] if c not in names]
    if missing:
        raise FreeStripTableError(f"free-strip table {path} lacks the columns {missing}")
    data = np.array([[float(v) for v in ln.split(",")] for ln in rows[1:]])
    columns = {name: data[:, k] for k, name in enumerate(names)}
    order = np.argsort(columns["intensity_mW_cm2"])
    columns = {k: v[order] for k, v in columns.items()}
    if np.any(np.diff(columns["intensity_mW_cm2"]) <= 0):
        raise FreeStripTableError(f"free-strip table {path} repeats an intensity")
    return FreeStripTable(columns, str(path), header)
