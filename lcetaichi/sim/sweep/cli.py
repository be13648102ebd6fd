"""``lcetaichi sweep``: run a scene over a grid of values, or plot a sweep folder's phase diagram.

``lcetaichi sweep SCENE --grid KEY=A:B:N --grid KEY=v1,v2 ...`` runs the cartesian product of
the axes (lcetaichi.sim.sweep.runner); ``lcetaichi sweep plot DIR [--analytic] [--boundary
TRACE_DIR]...`` draws the phase diagram (lcetaichi.sim.sweep.plot).  ``register(subparsers)`` adds the command to lcetaichi.cli.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lcetaichi.args import PRESET_HELP, ArgumentError, parse_number
from lcetaichi.sim.sweep.definition import load_definition
from lcetaichi.sim.sweep.grid import SweepError
from lcetaichi.sim.sweep.plot import plot_sweep
from lcetaichi.sim.sweep.runner import run_sweep
from lcetaichi.sim.sweep.table import DEFAULT_ROOT, RESULTS_CSV

__all__ = ["register", "USAGE"]


USAGE = ("lcetaichi sweep SCENE [--grid KEY=A:B:N | KEY=v1,v2,...]... [--preset NAME] "
         "[--set KEY=VALUE]... [--workers N | --scheduler ADDRESS] [--out DIR] [--resume] "
         "[--force]\n       lcetaichi sweep plot DIR [--analytic] [--boundary TRACE_DIR]... [--out DIR]")

_RUN_ONLY = ("grid", "set", "preset", "workers", "batch", "threads", "scheduler", "resume", "retry_failed",
             "force", "render")


# The integer options and their ranges, read here (not by argparse's type=int, whose error
# is a usage block) so that a bad one is one line
_COUNTS = {"workers": (1, None), "batch": (1, None), "threads": (1, None), "resolution": (2, 500)}


def _read_counts(args: argparse.Namespace) -> None:
    """Replace each integer option's text by its value, or refuse it (SweepError, one line)."""
    for name, (least, most) in _COUNTS.items():
        text = getattr(args, name)
        if text is not None:
            try:
                setattr(args, name, parse_number(text, f"--{name}", integer=True, at_least=least,
                                                 at_most=most))
            except ArgumentError as e:
                raise SweepError(str(e)) from None


def _cmd_sweep(args: argparse.Namespace) -> int:
    _read_counts(args)
    if args.target == "plot" and args.dir is not None:
        return _cmd_plot(args)
    if args.dir is not None:
        raise SweepError(f"unexpected argument {args.dir!r} (lcetaichi sweep SCENE takes one file; "
                         f"did you mean lcetaichi sweep plot DIR?)")
    if args.analytic or args.resolution is not None or args.boundary:
        raise SweepError("--analytic, --resolution and --boundary belong to lcetaichi sweep plot DIR")
    if args.workers is not None and args.scheduler:
        raise SweepError("--workers sets local worker processes; with --scheduler the cluster's "
                         "workers run the points")
    defn = load_definition(args.target, args.grid, args.preset, args.set,
                           render=True if args.render else None, arch=args.arch)
    out = Path(args.out) if args.out else DEFAULT_ROOT / defn.name
    try:
        summary = run_sweep(defn, out, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, retry_failed=args.retry_failed, force=args.force,
                            progress=not args.quiet, threads=args.threads, batch=args.batch or 1)
    except KeyboardInterrupt:
        print(f"sweep {defn.name}: interrupted; the finished points are in {out / RESULTS_CSV} "
              f"(add --resume to run the rest)", file=sys.stderr)
        raise
    first_error = next((r["error"] for r in summary["rows"] if r["status"] != "completed"), None)
    print(f"sweep {defn.name}: {summary['completed']} completed, {summary['failed']} failed of "
          f"{summary['points']} points ({summary['previous']} from before, {summary['run']} run now "
          f"in {summary['wall_s']:.1f} s) -> {out / RESULTS_CSV}", file=sys.stderr)
    if first_error:
        print(f"first failure: {first_error}", file=sys.stderr)
    return 1 if summary["failed"] else 0


def _cmd_plot(args: argparse.Namespace) -> int:
    given = [f"--{n.replace('_', '-')}" for n in _RUN_ONLY
             if getattr(args, n) not in (None, False, [])]
    if given:
        raise SweepError(f"{', '.join(given)}: not an option of lcetaichi sweep plot DIR")
    res = plot_sweep(args.dir, args.out, analytic=args.analytic, resolution=args.resolution or 31,
                     boundaries=args.boundary)
    counts = ", ".join(f"{n} {o}" for o, n in sorted(res["counts"].items()))
    drawn = "".join(f"; {b['folder']}: {len(b['bars'])} crossings drawn"
                    for b in res["report"]["boundaries"])
    print(f"{counts}{drawn}; wrote {res['files']['png']} (+ phase.json, phase.csv)", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``sweep`` (and its ``sweep plot DIR`` form) to a top-level ``add_subparsers()``."""
    p = subparsers.add_parser(
        "sweep", help="run a scene over a grid of values; plot the phase diagram",
        usage=USAGE,
        description="Run a scene over a grid of values (every grid point is a full run of the "
                    "scene with those overrides), or plot a sweep folder's phase diagram.",
        epilog="Grid: KEY=A:B:N gives N evenly spaced values from A to B; KEY=v1,v2,... lists "
               "them. KEY is any dotted scene key (as for run --set). Exit code 1 when a point "
               "failed (its error is in the table). See docs/sweeps.md.")
    p.add_argument("target", metavar="SCENE", help="scene file or sweep definition (TOML); or 'plot'")
    p.add_argument("dir", nargs="?", metavar="DIR", help="with 'plot': the sweep folder")
    p.add_argument("--grid", metavar="KEY=A:B:N|KEY=v1,v2,...", action="append", default=[],
                   help="a grid axis (repeatable; replaces the definition file's axis of that key); "
                        "checked on the scene before any point runs")
    p.add_argument("--preset", metavar="NAME", help=PRESET_HELP)
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="a fixed override for every point (after the preset)")
    p.add_argument("--workers", metavar="N", help="local worker processes, >= 1 (default: cores)")
    p.add_argument("--batch", metavar="N",
                   help="run up to N points at a time as one batch: their strips share one "
                        "engine and its launches (default 1; no checkpoints in a batch)")
    p.add_argument("--threads", metavar="N",
                   help="Taichi CPU threads per local worker, >= 1 (default: cores // workers)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the points on this Dask cluster (e.g. tcp://host:8786)")
    p.add_argument("--out", metavar="DIR",
                   help=f"sweep folder (default: {DEFAULT_ROOT}/<name>); with plot: where to write "
                        f"the plot (default: the sweep folder)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: skip the points already in its table")
    p.add_argument("--retry-failed", action="store_true", help="with --resume: rerun failed points")
    p.add_argument("--force", action="store_true", help="start the sweep in --out over")
    p.add_argument("--render", action="store_true", help="draw frames for every point (slow)")
    p.add_argument("--arch", choices=("cpu", "gpu"), default="cpu", help="Taichi backend (cpu)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--analytic", action="store_true",
                   help="plot: overlay the beam model's snap region (lcetaichi.analytic)")
    p.add_argument("--resolution", metavar="N",
                   help="plot --analytic: beam-model grid N x N, N from 2 to 500 (default 31)")
    p.add_argument("--boundary", metavar="TRACE_DIR", action="append", default=[],
                   help="plot: overlay the crossings of a boundary trace (a folder of lcetaichi "
                        "threshold ... --across, its KEY and KEY2 the plot's axes) as error "
                        "bars (repeatable)")
    p.set_defaults(func=_cmd_sweep)
