"""Read results back out of a run folder: mid-span trajectory, lit-face isomerization, energies,
mid-surface shape; as arrays (importable), CSV, PNG plots (with their data as JSON beside them)
or a short table on the terminal.

    lcetaichi extract RUN_DIR --what midspan|surface|energies|shape|vtu|csv
                      [--time T] [--csv FILE] [--plot FILE] [--out DIR]

The functions return SI arrays (m, s, J/m, rad); the CSV files and tables speak um and carry
the unit in every column name.  ``--what vtu`` and ``--what csv`` are the ParaView series and
the full trajectory table of `lcetaichi.io.export`.

Reads a run folder (`lcetaichi.io.results`: ``trajectory.npz`` and, when present,
``summary.json``); numpy only (the plots of `lcetaichi.io.plots` import matplotlib when they
draw; never Taichi).
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from lcetaichi.fe import measure
from lcetaichi.io.export import write_trajectory_csv, write_vtu_series
from lcetaichi.io.output import write_csv
from lcetaichi.io.plots import plot_extraction
from lcetaichi.fe.report import ENERGY_KEYS, csv_column
from lcetaichi.io.results import TRAJECTORY_CSV, ResultsError, load_run

__all__ = ["midspan", "surface", "energies", "shape", "register", "WHAT"]

WHAT = ("midspan", "surface", "energies", "shape", "vtu", "csv")


class ExtractError(ResultsError):
    """The run folder lacks what was asked for, or the request does not apply to it."""


def _arrays(run):
    """Accept a run folder or an already loaded arrays dict."""
    return run if isinstance(run, dict) else load_run(run)[0]


def midspan(run) -> dict:
    """Mid-span mid-surface node against time: x (the sideways swing that comes before the
    vertical jump of a snap), y, and the deflection y - h0/2 [m]; time [s], stage index."""
    a = _arrays(run)
    return {"time": a["time"], "x": a["mid_x"], "y": a["mid_y"],
            "deflection": a["mid_deflection"], "stage": a["stage"]}


def surface(run) -> dict:
    """Cis fraction of the lit face (bottom node row, j = 0) against reference position X [m]
    and snapshot time t [s]: a space-time image cis[t, X]; stage[t] the snapshot's stage."""
    a = _arrays(run)
    gx = int(a["grid_shape"][0])
    bottom = np.arange(gx)  # node i + gx j with j = 0
    return {"X": a["node_X"][bottom, 0], "t": a["snap_time"], "cis": a["snap_cis"][:, bottom],
            "stage": a["snap_stage"]}


def energies(run) -> dict:
    """Time [s] and the elastic, nematic, kinetic and dissipated energies [J/m, per unit depth]."""
    a = _arrays(run)
    out = {"time": a["time"], "stage": a["stage"]}
    out.update({k: a[k] for k in ENERGY_KEYS})
    return out


def snapshot_index(run, time: float | None = None) -> int:
    """Index of the snapshot nearest `time` [s] (None: the last one)."""
    t = _arrays(run)["snap_time"]
    if len(t) == 0:
        raise ExtractError("the run holds no snapshot")
    return len(t) - 1 if time is None else int(np.argmin(np.abs(t - float(time))))


def shape(run, time: float | None = None) -> dict:
    """Mid-surface at the snapshot nearest `time` (default: the last): reference arc length S0,
    current x(S0), y(S0) [m], deflection angle theta(S0) [rad] and stretch ds/dS0; with the
    snapshot's time and index."""
    a = _arrays(run)
    i = snapshot_index(a, time)
    ids = a["mid_surface"]
    mesh = SimpleNamespace(mid_surface=ids, node_X=a["node_X"])
    x = a["snap_x"][i]
    S0, theta, stretch = measure.mid_surface_angle(mesh, x)
    return {"S0": S0, "x": x[ids, 0], "y": x[ids, 1], "theta": theta, "stretch": stretch,
            "time": float(a["snap_time"][i]), "index": i, "stage": int(a["snap_stage"][i])}


# --------------------------------------------------------------------------------------------
# Tables: (column names with units, rows) for CSV and the terminal

def _table(what: str, data: dict) -> tuple[list[str], np.ndarray]:
    um = 1e6
    if what == "midspan":
        return (["time_s", "stage", "mid_x_um", "mid_y_um", "deflection_um"],
                np.column_stack([data["time"], data["stage"], data["x"] * um, data["y"] * um,
                                 data["deflection"] * um]))
    if what == "energies":
        return (["time_s", "stage"] + [csv_column(k) for k in ENERGY_KEYS],
                np.column_stack([data["time"], data["stage"]] + [data[k] for k in ENERGY_KEYS]))
    if what == "surface":  # long format: one row per (snapshot, lit-face node)
        nt, nx = data["cis"].shape
        return (["time_s", "stage", "X_um", "cis_fraction"],
                np.column_stack([np.repeat(data["t"], nx), np.repeat(data["stage"], nx),
                                 np.tile(data["X"] * um, nt), data["cis"].ravel()]))
    if what == "shape":
        return (["S0_um", "x_um", "y_um", "theta_rad", "stretch"],
                np.column_stack([data["S0"] * um, data["x"] * um, data["y"] * um, data["theta"],
                                 data["stretch"]]))
    raise ValueError(what)


def _print_table(what: str, data: dict, file=None, rows: int = 11) -> None:
    file = sys.stdout if file is None else file
    if what == "surface":
        cis = data["cis"]
        print(f"lit-face cis fraction: {cis.shape[1]} nodes over X = 0..{data['X'][-1] * 1e6:g} "
              f"µm, {cis.shape[0]} snapshots", file=file)
        columns = ["time_s", "stage", "mean", "min", "max", "lit_face_gt_half"]
        table = np.column_stack([data["t"], data["stage"], cis.mean(axis=1), cis.min(axis=1),
                                 cis.max(axis=1), (cis > 0.5).mean(axis=1)])
    else:
        columns, table = _table(what, data)
        if what == "shape":
            print(f"mid-surface at t = {data['time']:.6g} s (snapshot {data['index']})", file=file)
    n = len(table)
    pick = np.unique(np.linspace(0, n - 1, min(rows, n)).round().astype(int)) if n else []
    widths = [max(12, len(c)) for c in columns]
    print("  ".join(c.rjust(w) for c, w in zip(columns, widths)), file=file)
    for i in pick:
        cells = [str(int(v)) if c == "stage" else format(float(v), ".6g")
                 for v, c in zip(table[i], columns)]
        print("  ".join(s.rjust(w) for s, w in zip(cells, widths)), file=file)
    if n > len(pick):
        print(f"({len(pick)} of {n} rows; --csv FILE for all)", file=file)


# --------------------------------------------------------------------------------------------
# Command line

def _time_note(snap_time: np.ndarray, time: float) -> str | None:
    """The notice for a ``--time`` outside the snapshots' span (it is clamped to the nearest
    end), or None when it lies within it."""
    if len(snap_time) == 0:
        return None
    first, last = float(snap_time[0]), float(snap_time[-1])
    if time > last:
        return f"note: --time {time:g} s is after the last snapshot (t = {last:.4g} s); using it"
    if time < first:
        return f"note: --time {time:g} s is before the first snapshot (t = {first:.4g} s); using it"
    return None


def _cmd_extract(args) -> int:
    run_dir = Path(args.run_dir)
    what = args.what
    out = Path(args.out) if args.out else None
    if what == "vtu":
        paths = write_vtu_series(run_dir, out)
        print(f"wrote {len(paths) - 1} VTU files and {paths[-1]}", file=sys.stderr)
        return 0
    if what == "csv":
        path = Path(args.csv) if args.csv else (out or run_dir) / TRAJECTORY_CSV
        write_trajectory_csv(run_dir, path)
        print(f"wrote {path}", file=sys.stderr)
        return 0
    if args.time is not None and not (isinstance(args.time, float) and np.isfinite(args.time)):
        raise ExtractError(f"--time {args.time}: must be a finite time in seconds")
    arrays, summary = load_run(run_dir)
    if what == "shape":
        data = shape(arrays, args.time)
        note = None if args.time is None else _time_note(arrays["snap_time"], args.time)
        if note is not None:
            print(note, file=sys.stderr)
    else:
        if args.time is not None:
            raise ExtractError("--time applies to --what shape only")
        data = {"midspan": midspan, "surface": surface, "energies": energies}[what](arrays)
    csv_path = Path(args.csv) if args.csv else (out / f"{what}.csv" if out else None)
    plot_path = Path(args.plot) if args.plot else (out / f"{what}.png" if out else None)
    if csv_path is not None:
        write_csv(csv_path, *_table(what, data))
        print(f"wrote {csv_path}", file=sys.stderr)
    if plot_path is not None:
        plot_extraction(what, data, plot_path, summary)
        print(f"wrote {plot_path} and {plot_path.with_suffix('.json')}", file=sys.stderr)
    if csv_path is None and plot_path is None:
        _print_table(what, data)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "extract", help="read results out of a run folder (tables, CSV, plots, ParaView)",
        description="Read results out of a run folder. With neither --csv, --plot nor --out, "
                    "print a short table. --what vtu writes a ParaView series (snap_NNNN.vtu + "
                    "run.pvd) into --out (default RUN_DIR/paraview); --what csv writes the whole "
                    "trajectory to --csv (default RUN_DIR/trajectory.csv).")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run output folder")
    p.add_argument("--what", choices=WHAT, default="midspan",
                   help="midspan: mid-span x, y, deflection vs time; surface: lit-face cis "
                        "fraction vs X and time; energies; shape: mid-surface x, y, theta at "
                        "--time; vtu / csv: ParaView series / trajectory table (default midspan)")
    p.add_argument("--time", type=float, metavar="T",
                   help="physical time [s] of the snapshot for --what shape (the nearest; "
                        "default the last)")
    p.add_argument("--csv", metavar="FILE", help="write the data as CSV")
    p.add_argument("--plot", metavar="FILE", help="write a PNG plot (and FILE.json with its data)")
    p.add_argument("--out", metavar="DIR", help="write WHAT.csv, WHAT.png and WHAT.json into DIR")
    p.set_defaults(func=_cmd_extract)
