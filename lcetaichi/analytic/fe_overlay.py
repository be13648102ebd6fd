"""Hooks that read FE results for overlay on the beam model's plots.

The contract the FE side conforms to:

* ``RUN_DIR/trajectory.npz`` is an FE run folder's trajectory (see ``recorder.Recorder``): node
  positions ``snap_x`` of shape ``(n_snapshots, n_nodes, 2)`` in metres, the mid-surface node
  ids ``mid_surface``, the reference positions ``node_X`` and the times ``snap_time``; the
  mid-surface of the snapshot at a chosen time (default the end of the lit stage, from
  ``summary.json``; `read_fe_final_shape`: the last) is returned in um, lab frame, ``x`` from the left clamp (x = 0) and ``y`` up (away from the
  light) from the clamp line (the reference mid-surface, y = h0/2).
* a sweep's results CSV has the columns ``intensity_mW_cm2``, ``width_um`` and ``snapped``
  (1/0 or true/false); an optional ``mask`` column (aperture/screen) filters the rows.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from lcetaichi.errors import LceError

__all__ = ["lit_stage_end", "read_fe_shape", "read_fe_final_shape", "read_fe_sweep"]


class FeOverlayError(LceError, ValueError):
    """FE output that the overlay cannot read."""


def lit_stage_end(run_dir: str | Path) -> float | None:
    """The run time [s] at which the light's first stage ended (summary.json: the first stage
    to end after light-on), the state the beam model's steady light compares with; None
    without a summary, a light-on time or such a stage."""
    import json

    try:
        summary = json.loads((Path(run_dir) / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    on = summary.get("light_on_s")
    ends = [r.get("end_time_s") for r in summary.get("stages") or []]
    later = [t for t in ends if on is not None and t is not None and t > on]
    return float(later[0]) if later else None


def read_fe_shape(run_dir: str | Path, at_s: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray, float | None]:
    """(x_um, y_um, time_s) of the mid-surface in the last snapshot of an FE run folder at or
    before run time at_s (default: the end of the light's first stage, `lit_stage_end`; without
    one, or without snapshot times, the last snapshot; time_s None without them)."""
    path = Path(run_dir) / "trajectory.npz"
    try:
        with np.load(path) as data:
            snap = np.asarray(data["snap_x"], float)
            ids = np.asarray(data["mid_surface"], int)
            node_X = np.asarray(data["node_X"], float)
            times = np.asarray(data["snap_time"], float) if "snap_time" in data.files else None
    except (OSError, KeyError, ValueError) as exc:
        raise FeOverlayError(f"cannot read the FE snapshots from {path}: {exc}") from exc
    if snap.ndim != 3 or snap.shape[0] == 0 or snap.shape[2] != 2:
        raise FeOverlayError(f"{path}: snap_x must have shape (snapshots, nodes, 2)")
    if times is not None and len(times) != len(snap):
        times = None  # not one per snapshot: no times to pick by
    at = lit_stage_end(run_dir) if at_s is None else float(at_s)
    i = len(snap) - 1
    if at is not None and times is not None:
        # the last snapshot at or before the time (a snapshot after it is another state)
        before = np.nonzero(times <= at + 1e-12)[0]
        i = int(before[-1]) if len(before) else 0
    clamp_line = node_X[ids, 1].mean()  # the reference mid-surface height, h0/2
    x, y = snap[i][ids, 0] * 1e6, (snap[i][ids, 1] - clamp_line) * 1e6
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep], (None if times is None else float(times[i]))


def read_fe_final_shape(run_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(x_um, y_um) of the mid-surface in the last snapshot of an FE run folder."""
    x, y, _t = read_fe_shape(run_dir, at_s=float("inf"))
    return x, y


def read_fe_sweep(path: str | Path, mask: str | None = None) -> dict[str, np.ndarray]:
    """FE sweep results: arrays ``intensity_mW_cm2``, ``width_um``, ``snapped`` (bool)."""
    path = Path(path)
    try:
        with path.open() as fh:
            rows = [r for r in csv.DictReader(ln for ln in fh if not ln.startswith("#"))]
    except OSError as exc:
        raise FeOverlayError(f"cannot read FE results {path}: {exc}") from exc
    if mask is not None and rows and "mask" in rows[0]:
        rows = [r for r in rows if r["mask"] == mask]
    # a failed or unfinished point is no outcome: drop it rather than draw it as "stayed"
    if rows and "status" in rows[0]:
        rows = [r for r in rows if r["status"] == "completed"]
    rows = [r for r in rows if r.get("snapped", "").strip() != ""]
    try:
        return {
            "intensity_mW_cm2": np.array([float(r["intensity_mW_cm2"]) for r in rows]),
            "width_um": np.array([float(r["width_um"]) for r in rows]),
            "snapped": np.array([r["snapped"].strip().lower() in ("1", "true", "yes")
                                 for r in rows]),
        }
    except (KeyError, ValueError) as exc:
        raise FeOverlayError(f"{path}: need columns intensity_mW_cm2, width_um, snapped ({exc})"
                             ) from exc
