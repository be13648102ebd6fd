"""The sweep folder's record: its layout, sweep.json (read back) and the results table.

    sweep.json      the definition (scene, preset, --set, grid) and the list of points
    results.csv     one line per finished point, appended and fsynced as each point ends
    results.json    every finished point, sorted by index (rewritten atomically)
    points/NNNN_KEY=VALUE_.../   each point's run folder (summary.json, trajectory.npz)
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from lcetaichi.args import one_line
from lcetaichi.scene.overrides import toml_value
from lcetaichi.sim.sweep.grid import SweepError

__all__ = ["FORMAT", "SWEEP_FILE", "RESULTS_CSV", "RESULTS_JSON", "POINTS_DIR", "DEFAULT_ROOT",
           "COLUMNS_BEFORE", "COLUMNS_AFTER", "OUTCOME", "ResultsTable", "read_results",
           "read_meta", "csv_text"]

FORMAT = "lcetaichi-sweep/1"
SWEEP_FILE = "sweep.json"
RESULTS_CSV = "results.csv"
RESULTS_JSON = "results.json"
POINTS_DIR = "points"
DEFAULT_ROOT = Path("runs") / "sweeps"

# Columns of the results table: index and folder, the swept keys (one column each, named by
# their dotted key), then these.  intensity_mW_cm2 / width_um / mask are those of the lit stage
# (the stage whose keys are swept, else the first masked stage), so lcetaichi.analytic's
# ``--fe RESULTS.csv`` reads the table as it is.
COLUMNS_BEFORE = ("index", "point")
COLUMNS_AFTER = ("mask", "intensity_mW_cm2", "width_um", "status", "initial_state", "final_state",
                 "snapped", "snap_time_s", "mid_deflection_um", "energy_release_mJ_cm3", "snap_count",
                 "cycles", "period_s", "travel_direction", "steps", "wall_s", "error")
# the columns a point's run summary gives (snap_count: the length of its `snaps`)
OUTCOME = ("initial_state", "final_state", "snapped", "snap_time_s", "mid_deflection_um",
           "energy_release_mJ_cm3", "snap_count", "cycles", "period_s", "travel_direction", "steps")
_FLOAT_COLUMNS = {"intensity_mW_cm2", "width_um", "snap_time_s", "mid_deflection_um",
                  "energy_release_mJ_cm3", "period_s", "wall_s"}
_INT_COLUMNS = {"index", "steps", "snap_count", "cycles", "travel_direction"}


def csv_text(value: Any) -> str:
    """A value as a CSV cell: None and non-finite floats empty, text on one line."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, str):
        return " ".join(value.split())
    return toml_value(value) if isinstance(value, (list, tuple, dict)) else str(value)


def _from_csv(column: str, text: str) -> Any:
    if text == "":
        return None
    if column in _INT_COLUMNS:
        return int(text)
    if column in _FLOAT_COLUMNS:
        return float(text)
    if column == "snapped":
        return text == "true"
    return text


class ResultsTable:
    """results.csv: a header, then one line per finished point, each flushed and fsynced."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.path, self.columns = Path(path), list(columns)

    def line(self, row: Mapping[str, Any]) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([csv_text(row.get(c)) for c in self.columns])
        return buf.getvalue()

    def rewrite(self, rows: Iterable[Mapping[str, Any]]) -> None:
        from lcetaichi.io import output

        text = self.line({c: c for c in self.columns}) + "".join(self.line(r) for r in rows)
        output.write_text(self.path, text)

    def append(self, row: Mapping[str, Any]) -> None:
        with open(self.path, "a", encoding="utf-8", newline="") as fh:
            fh.write(self.line(row))
            fh.flush()
            os.fsync(fh.fileno())


def read_results(sweep_dir: str | Path) -> list[dict]:
    """The finished points of a sweep folder, from results.csv: a trailing partial line (a
    killed sweep) and malformed lines are ignored; for an index written twice the last wins.
    Sorted by index; values typed (swept values as in sweep.json)."""
    sweep_dir = Path(sweep_dir)
    meta = read_meta(sweep_dir)
    points = {p["index"]: p for p in meta["points"]}
    path = sweep_dir / RESULTS_CSV
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return []
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]  # the point being written when the sweep died
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if not header:
        return []
    rows: dict[int, dict] = {}
    for fields in reader:
        if len(fields) != len(header):
            continue
        raw = dict(zip(header, fields))
        try:
            row = {c: _from_csv(c, v) for c, v in raw.items() if c in COLUMNS_BEFORE or c in COLUMNS_AFTER}
        except ValueError:
            continue
        index = row.get("index")
        if index not in points or row.get("status") not in ("completed", "failed"):
            continue
        row.update(points[index]["values"])
        rows[index] = row
    return [rows[i] for i in sorted(rows)]


def read_meta(sweep_dir: Path) -> dict:
    """The sweep.json of ``sweep_dir`` (SweepError when it is missing or not a sweep's)."""
    path = Path(sweep_dir) / SWEEP_FILE
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise SweepError(f"{sweep_dir}: not a sweep folder (no {SWEEP_FILE})") from None
    except (OSError, ValueError) as e:
        raise SweepError(f"{path}: unreadable: {one_line(e, typed=True)}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise SweepError(f"{path}: not a {FORMAT} file")
    return meta
