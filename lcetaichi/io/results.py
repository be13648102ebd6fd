"""The run folder: what a run leaves on disk, and reading it back.

    RUN_DIR/trajectory.npz   arrays of `lcetaichi.sim.recorder.Recorder.arrays` (below)
    RUN_DIR/summary.json     the run's outcome, its scene echo ("scene") and "status"
                             ("running" while a live run rewrites both files)

trajectory.npz, T trajectory samples, S snapshots, N nodes, E Q9 elements (SI units; UNITS
below is this table's unit column, and the file records it as its ``units`` entry):

    =================  ==========  ======  =====  ===========================================
    array              shape       dtype   unit   meaning
    =================  ==========  ======  =====  ===========================================
    time               (T,)        float   s      physical time
    stage              (T,)        int32   index  stage index of the sample
    mid_x, mid_y       (T,)        float   m      mid-span mid-surface node position
    mid_deflection     (T,)        float   m      mid_y - h0/2
    energy_<k>         (T,)        float   J/m    the ENERGY_KEYS of fe/report.py, per unit depth
    residual           (T,)        float   1      largest free-node force / (mu * spacing)
    snap_time          (S,)        float   s      snapshot time (a stage end may repeat one)
    snap_stage         (S,)        int32   index  stage index of the snapshot
    snap_x             (S, N, 2)   float   m      node positions
    snap_cis           (S, N)      float   1      cis fraction
    node_X             (N, 2)      float   m      reference node positions
    elem_nodes         (E, 9)      int     index  Q9 connectivity (local node p + 3 q)
    grid_shape         (2,)        int     count  node grid (gx, gy); node i + gx j
    mid_surface        (gx,)       int     index  ids of the mid-surface node row, left to right
    midspan_node       ()          int     index  the mid-span mid-surface node
    stability_time     (Q,)        float   s      quasi-static equilibria (empty for explicit runs)
    lowest_eigenvalue  (Q,)        float   1/s^2  lowest lambda of K phi = lambda M phi there
    stability_stage    (Q,)        int32   index  stage index of each equilibrium
    units              ()          str     -      JSON object: array name -> unit (UNITS)
    =================  ==========  ======  =====  ===========================================

``units`` is a 0-d unicode array, so numpy reads it without pickle:
``json.loads(str(np.load(path)["units"]))``.  ``with_units(arrays)`` adds it before writing;
`load_run` takes it out of the arrays again (and falls back to UNITS for a file without it).

`load_run` here returns the plain pair (arrays, summary) that extraction and export read; the
`Run` object of the Python API (`lcetaichi.load_run`) is `lcetaichi.io.runfolder`'s.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from lcetaichi.errors import LceError
from lcetaichi.fe.report import ENERGY_KEYS
from lcetaichi.fe.report import UNITS as REPORT_UNITS

__all__ = ["TRAJECTORY_FILE", "SUMMARY_FILE", "CHECKPOINT_FILE", "LATEST_FILE", "GIF_FILE",
           "TRAJECTORY_CSV", "RUN_FILES", "RUN_DIRS", "RUN_MARKERS", "UNITS", "UNITS_KEY",
           "ResultsError", "with_units", "read_run", "load_run"]

# The run folder's files: every module that writes or reads one names it from here.
TRAJECTORY_FILE = "trajectory.npz"
SUMMARY_FILE = "summary.json"
CHECKPOINT_FILE = "checkpoint.npz"  # while a run can be resumed (removed when it completes)
LATEST_FILE = "latest.png"  # the newest frame, redrawn while the run goes
GIF_FILE = "run.gif"
TRAJECTORY_CSV = "trajectory.csv"  # lcetaichi extract --csv
# What a run, and the commands that read a run folder back (render, extract --out RUN_DIR),
# write into a run folder: a fresh run over an old one removes these (and only these) first, so
# no stale frame, ParaView series or extract outlives the run it came from.
RUN_FILES = (SUMMARY_FILE, TRAJECTORY_FILE, CHECKPOINT_FILE, LATEST_FILE, GIF_FILE, TRAJECTORY_CSV,
             *(f"{what}.{ext}" for what in ("midspan", "surface", "energies", "shape")
               for ext in ("csv", "png", "json")))
RUN_DIRS = {"frames": ("frame_*.png",), "snapshots": ("snap_*.png",),
            "paraview": ("snap_*.vtu", "run.pvd")}
# A folder holding one of these is a run folder (only then is anything removed).
RUN_MARKERS = (SUMMARY_FILE, TRAJECTORY_FILE, CHECKPOINT_FILE)
UNITS_KEY = "units"

# The unit of every trajectory.npz array (SI; "1" dimensionless, "index"/"count" integers).
UNITS: dict[str, str] = {
    "time": "s", "stage": "index", "mid_x": "m", "mid_y": "m", "mid_deflection": "m",
    **{k: REPORT_UNITS[k] for k in ENERGY_KEYS}, "residual": "1",
    "snap_time": "s", "snap_stage": "index", "snap_x": "m", "snap_cis": "1",
    "node_X": "m", "elem_nodes": "index", "grid_shape": "count", "mid_surface": "index",
    "midspan_node": "index",
    "stability_time": "s", "lowest_eigenvalue": "1/s^2", "stability_stage": "index",
}


class ResultsError(LceError):
    """The folder is not a run folder, or lacks what was asked for."""


def with_units(arrays: dict) -> dict:
    """``arrays`` plus the ``units`` entry (a JSON string as a 0-d array) naming the unit of
    each array that UNITS knows; what `write_results` passes to the npz writer."""
    units = {k: UNITS[k] for k in arrays if k in UNITS}
    return {**arrays, UNITS_KEY: np.array(json.dumps(units, ensure_ascii=False))}


def _units_of(raw, path: Path) -> dict:
    try:
        units = json.loads(str(raw))
    except ValueError:
        units = None
    if not isinstance(units, dict) or not all(isinstance(v, str) for v in units.values()):
        raise ResultsError(f"{path}: its 'units' entry is not a JSON object of unit names")
    return units


def read_run(run_dir) -> tuple[dict, dict, dict]:
    """(arrays of trajectory.npz without ``units``, summary.json or {} when absent, the units
    of the arrays: the file's own, else UNITS for the arrays it knows)."""
    run_dir = Path(run_dir)
    path = run_dir / TRAJECTORY_FILE
    if not run_dir.is_dir():
        what = "is not a folder" if run_dir.exists() else "no such folder"
        raise ResultsError(f"{run_dir}: {what}, so no trajectory.npz to read (give a run folder, "
                           f"e.g. runs/<scene name>)")
    if not path.exists():
        raise ResultsError(f"{run_dir}: no trajectory.npz (not a run folder, or the run has not "
                           f"written its results yet)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ResultsError(f"{path}: not a readable trajectory file ({e})") from None
    raw_units = arrays.pop(UNITS_KEY, None)
    units = (_units_of(raw_units, path) if raw_units is not None
             else {k: UNITS[k] for k in arrays if k in UNITS})
    summary_path = run_dir / SUMMARY_FILE
    summary = {}
    if summary_path.exists():
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise ResultsError(f"{summary_path}: not readable JSON ({e})") from None
    return arrays, summary, units


def load_run(run_dir) -> tuple[dict, dict]:
    """(arrays of trajectory.npz, summary.json or {} when absent)."""
    arrays, summary, _ = read_run(run_dir)
    return arrays, summary
