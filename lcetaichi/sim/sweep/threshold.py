"""``lcetaichi threshold``: where a scene's outcome changes as one scene key varies.

``lcetaichi threshold SCENE --vary KEY --range A:B`` runs the scene at ``--coarse N`` evenly
spaced values of KEY from A to B, then bisects every bracket of neighbouring values whose
outcomes differ until it is at most ``--tol`` wide (in KEY's own scene-file units).  The
outcome of a run is (snapped or not, final state) from its summary.  Every run is a sweep
point: the same value checks before any Taichi start (`definition.load_definition`), the same
`points.run_point` (in this process, or on the sweep's local worker processes,
`executors.run_local`, for the rounds with several points when ``--workers`` > 1).

The search itself, `find_crossings`, is a pure function of an ``evaluate(values) -> outcomes``
callable: the tests drive it with synthetic outcomes.  A change between two coarse values that
changes back before the next one (an island narrower than the coarse spacing) is not seen.

The folder (``--out``, default runs/thresholds/<scene>_<key>):

    threshold.json   the search: scene, key, range, tol, preset, overrides, every evaluated
                     point (value, outcome, snap time after light-on, wall time) and every
                     crossing (low, high, outcome below and above); rewritten atomically
                     after every point
    points/NNNN_KEY=VALUE/   each run's folder (summary.json, trajectory.npz), NNNN in the
                     order the points ran

``--across KEY2=A2:B2:STEP`` traces a boundary instead: one such search, in one such folder, for
every value of a second key (lcetaichi.sim.sweep.boundary, which registers the command with
that option; this module does not import it).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable, Hashable, Sequence

from lcetaichi.version import __version__
from lcetaichi.args import PRESET_HELP, ArgumentError, parse_number, parse_range
from lcetaichi.io.results import SUMMARY_FILE
from lcetaichi.scene.overrides import toml_value
from lcetaichi.sim.sweep.definition import (Point, SweepDefinition, base_overrides,
                                            load_definition, value_text)
from lcetaichi.sim.sweep.executors import Task, run_local
from lcetaichi.sim.sweep.grid import Axis, SweepError, check_key
from lcetaichi.sim.sweep.points import run_point
from lcetaichi.sim.sweep.table import POINTS_DIR

__all__ = ["DEFAULT_SOLVER_OVERRIDE", "DEFAULT_COARSE", "DEFAULT_TOL_FRACTION", "FORMAT",
           "THRESHOLD_FILE", "DEFAULT_ROOT", "Crossing", "find_crossings", "outcome_of",
           "outcome_text", "report", "run_threshold", "search_spec", "SPEC_FIELDS", "register"]

# The --set that every threshold run gets first (before the user's own --set, which can
# override it): thresholds come from quasi-static runs (SPEC section 7: the snap of an explicit
# run lags the light by ~1/R, and the quasi-static one needs no time scaling).
DEFAULT_SOLVER_OVERRIDE: str | None = "dynamics.solver=quasistatic"

DEFAULT_COARSE = 5  # values of the coarse scan, A and B included
DEFAULT_TOL_FRACTION = 0.01  # default --tol: this fraction of B - A
FORMAT = "lcetaichi-threshold/1"
THRESHOLD_FILE = "threshold.json"
DEFAULT_ROOT = Path("runs") / "thresholds"

USAGE = ("lcetaichi threshold SCENE --vary KEY --range A:B [--coarse N] [--tol X] "
         "[--preset NAME] [--set KEY=VALUE]... [--workers N] [--out DIR] [--force]")

_INT_TEXT = re.compile(r"[+-]?[0-9]+")

# (lower value, higher value, outcome at the lower, outcome at the higher)
Crossing = tuple[float, float, Hashable, Hashable]


# --------------------------------------------------------------------------------------------
# The search (pure)


def _midpoint(lo: float, hi: float, integer: bool) -> float | None:
    """The value between ``lo`` and ``hi`` to run next, or None when there is none."""
    if integer:
        return (lo + hi) // 2 if hi - lo > 1 else None
    mid = float(f"{(lo + hi) / 2:.12g}")  # as grid values are written (no last-digit noise)
    if not lo < mid < hi:
        mid = (lo + hi) / 2
    return mid if lo < mid < hi else None


def find_crossings(evaluate: Callable[[list], list], values: Sequence[float], tol: float, *,
                   integer: bool = False) -> list[Crossing]:
    """Where the outcome changes: ``evaluate`` (a list of values -> their outcomes, any values
    that compare with ==) runs the sorted coarse ``values`` in one call, then, round by round,
    the midpoints of every bracket of neighbouring values whose outcomes differ (one call per
    round, every bracket's midpoint in it), keeping each half whose ends differ, until a
    bracket is at most ``tol`` wide (``integer``: or its ends are neighbouring integers).
    A midpoint with a third outcome splits its bracket into two crossings.  Returns the
    crossings (low, high, outcome at low, outcome at high), sorted by value."""
    if not tol > 0:
        raise ValueError(f"tol must be > 0, not {tol!r}")
    values = sorted(values)
    known = dict(zip(values, evaluate(list(values))))
    brackets = [(a, b) for a, b in zip(values, values[1:]) if known[a] != known[b]]
    done: list[tuple[float, float]] = []
    while brackets:
        split, mids = [], []
        for a, b in brackets:
            mid = None if b - a <= tol else _midpoint(a, b, integer)
            if mid is None:
                done.append((a, b))
            else:
                split.append((a, b))
                mids.append(mid)
        if not mids:
            break
        known.update(zip(mids, evaluate(mids)))
        brackets = [(lo, hi) for (a, b), m in zip(split, mids) for lo, hi in ((a, m), (m, b))
                    if known[lo] != known[hi]]
    return [(a, b, known[a], known[b]) for a, b in sorted(done)]


# --------------------------------------------------------------------------------------------
# Outcomes of runs


def outcome_of(row: dict) -> tuple | None:
    """A sweep row's outcome: (snapped, final state), or None for a failed run."""
    if row.get("status") != "completed":
        return None
    return (bool(row.get("snapped")), row.get("final_state"))


def outcome_text(outcome: tuple | None) -> str:
    if outcome is None:
        return "failed"
    snapped, final = outcome
    return f"{'snapped' if snapped else 'no snap'}, ends {final}"


def _outcome_json(outcome: tuple | None) -> dict | None:
    return None if outcome is None else {"snapped": outcome[0], "final_state": outcome[1]}


def _snap_after_light(out_dir: Path) -> float | None:
    """The run's snap time after light-on, from its summary.json (None: no snap, no file)."""
    try:
        return json.loads((out_dir / SUMMARY_FILE).read_text()).get("snap_time_after_light_s")
    except (OSError, ValueError):
        return None


class _Runs:
    """``evaluate`` for `find_crossings`: each value a sweep point of ``defn``'s scene with
    KEY at that value, in ``out/points/``; each finished point recorded and ``save``d."""

    def __init__(self, defn: SweepDefinition, out: Path, workers: int, threads: int | None,
                 progress: bool, save: Callable[[], None]):
        self.defn, self.key, self.out = defn, defn.keys[0], out
        self.workers, self.threads, self.progress, self.save = workers, threads, progress, save
        self.points: list[dict] = []  # in the order they ran
        self.rounds = 0

    def _task(self, index: int, value: float) -> Task:
        folder = f"{POINTS_DIR}/{index:04d}_{self.key}={value_text(value)}"
        d = self.defn
        return Task(Point(index, {self.key: value}, folder), dict(
            scene_path=str(d.scene), overrides={self.key: value},
            out_dir=str((self.out / folder).resolve()), preset=d.preset, sets=list(d.sets),
            arch=d.arch, render=False, resume=False))

    def _record(self, task: Task, row: dict) -> None:
        value = task.point.values[self.key]
        out_dir = Path(task.kwargs["out_dir"])
        outcome = outcome_of(row)
        point = {"index": task.point.index, "round": self.rounds, "value": value,
                 "folder": task.point.folder, "status": row.get("status"),
                 "outcome": _outcome_json(outcome), "initial_state": row.get("initial_state"),
                 "snap_time_after_light_s": _snap_after_light(out_dir) if row.get("snapped") else None,
                 "mid_deflection_um": row.get("mid_deflection_um"), "steps": row.get("steps"),
                 "wall_s": row.get("wall_s"), "error": row.get("error")}
        self.points.append(point)
        self.save()
        if self.progress:
            print(f"threshold: [round {self.rounds}] {self.key} = {value_text(value)}: "
                  f"{outcome_text(outcome)} in {point['wall_s'] or 0.0:.1f} s"
                  + (f" ({point['error']})" if point["error"] else ""), file=sys.stderr, flush=True)

    def __call__(self, values: list) -> list:
        tasks = [self._task(len(self.points) + k, v) for k, v in enumerate(values)]
        rows: dict[int, dict] = {}

        def on_row(task: Task, row: dict) -> None:
            rows[task.point.index] = row
            self._record(task, row)

        if self.workers > 1 and len(tasks) > 1:
            run_local([[t] for t in tasks], self.workers, self.threads, on_row)
        else:  # in this process: the same run_point a worker runs
            for task in tasks:
                on_row(task, run_point(**task.kwargs))
        self.rounds += 1
        return [outcome_of(rows[t.point.index]) for t in tasks]


# --------------------------------------------------------------------------------------------
# A search end to end


def _prepare_folder(out: Path, force: bool) -> None:
    """Refuse a folder holding an earlier search (unless ``force``: its runs are removed) or
    other files."""
    if (out / THRESHOLD_FILE).exists():
        if not force:
            raise SweepError(f"{out} already holds a threshold search: pass --force to start it "
                             f"over, or choose another --out")
        shutil.rmtree(out / POINTS_DIR, ignore_errors=True)
    elif out.is_dir() and any(out.iterdir()) and not force:
        raise SweepError(f"{out} exists and is not a threshold folder: choose another --out")


# The fields of threshold.json that say which search it holds (`search_spec`)
SPEC_FIELDS = ("scene", "key", "range", "coarse", "tol", "integer", "preset", "overrides")


def search_spec(defn: SweepDefinition, lo: float, hi: float, *, coarse: int = DEFAULT_COARSE,
                tol: float | None = None, integer: bool = False) -> dict:
    """What identifies the search `run_threshold` makes with these arguments: SPEC_FIELDS as
    its threshold.json writes them (``tol`` None: the default, DEFAULT_TOL_FRACTION of the
    range; ``coarse``: the number of distinct coarse values)."""
    lo, hi = (lo, hi) if integer else (float(lo), float(hi))
    return {"scene": str(defn.scene), "key": defn.keys[0], "range": [lo, hi],
            "coarse": len(_coarse_values(lo, hi, coarse, integer)),
            "tol": (hi - lo) * DEFAULT_TOL_FRACTION if tol is None else tol, "integer": integer,
            "preset": defn.preset, "overrides": list(defn.sets)}


def run_threshold(defn: SweepDefinition, lo: float, hi: float, out_dir: str | Path, *,
                  coarse: int = DEFAULT_COARSE, tol: float | None = None, integer: bool = False,
                  workers: int = 1, threads: int | None = None, force: bool = False,
                  progress: bool = True) -> dict:
    """Search ``defn``'s one axis key from ``lo`` to ``hi`` (`find_crossings` over ``coarse``
    evenly spaced values; ``tol`` default DEFAULT_TOL_FRACTION of the range) and write
    ``out_dir/threshold.json``; returns what it holds.  ``workers`` > 1: rounds of several
    points run on that many local worker processes (``threads`` Taichi threads each)."""
    from lcetaichi.io import output

    out = Path(out_dir)
    _prepare_folder(out, force)
    spec = search_spec(defn, lo, hi, coarse=coarse, tol=tol, integer=integer)
    lo, hi = spec["range"]
    tol = spec["tol"]
    values = _coarse_values(lo, hi, coarse, integer)
    record: dict[str, Any] = {
        "format": FORMAT, "status": "running", **spec, "arch": defn.arch,
        "points": [], "crossings": [], "wall_s": 0.0,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "lcetaichi": __version__}
    t0 = time.perf_counter()

    def save() -> None:
        record["points"] = sorted(runs.points, key=lambda p: p["value"])
        record["wall_s"] = time.perf_counter() - t0
        output.write_json(out / THRESHOLD_FILE, record)

    runs = _Runs(defn, out, workers, threads, progress, save)
    save()
    try:
        found = find_crossings(runs, values, tol, integer=integer)
    except BaseException:
        record["status"] = "interrupted"
        save()
        raise
    record["crossings"] = [{"low": a, "high": b, "width": b - a, "below": _outcome_json(oa),
                            "above": _outcome_json(ob)} for a, b, oa, ob in found]
    record["status"] = "finished"
    record["failed"] = sum(p["status"] != "completed" for p in runs.points)
    save()
    return record


def _coarse_values(lo: float, hi: float, n: int, integer: bool) -> list:
    values = parse_range(f"{lo!r}:{hi!r}:{n}", "--range")
    if integer:
        return sorted({int(round(v)) for v in values})
    return [float(f"{v:.12g}") for v in values]


# --------------------------------------------------------------------------------------------
# The command


def value_at(raw: Any, key: str) -> Any:
    """The value at dotted ``key`` in a scene's raw dict, or None."""
    node = raw
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict):
            node = node.get(part)
        else:
            return None
    return node


def key_unit(key: str) -> str:
    """The scene-file unit of ``key`` as its schema names it ("" when it has none)."""
    from lcetaichi.scene.schema import SCHEMA, STAGE_KEYS

    parts = key.split(".")
    keys = STAGE_KEYS if parts[0] == "stages" else SCHEMA.get(parts[0], ())
    for k in keys:
        if k.name == parts[-1] or (len(parts) > 1 and k.name == parts[-2]):
            kind = getattr(k.type, "item", k.type)  # a Pair's numbers
            for t in getattr(kind, "alternatives", (kind,)):
                if getattr(t, "unit", ""):
                    return t.unit
    return ""


def _count(text: str | None, option: str, default: int | None, least: int) -> int | None:
    if text is None:
        return default
    try:
        return int(parse_number(text, option, integer=True, at_least=least))
    except ArgumentError as e:
        raise SweepError(str(e)) from None


def _read_range(text: str, coarse: int | None) -> tuple[Any, Any, int]:
    """``--range A:B`` (or ``A:B:N``: N coarse values) -> (A, B, N); integers stay integers."""
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise SweepError(f"--range {text!r}: expected A:B, the two ends of the range (or A:B:N, "
                         f"N coarse values)")
    if len(parts) == 3:
        n = _count(parts[2], "--range A:B:N: N", None, 2)
        if coarse is not None and coarse != n:
            raise SweepError(f"--range {text!r} gives {n} coarse values but --coarse {coarse}")
    else:
        n = coarse or DEFAULT_COARSE
    try:
        a, b = (parse_number(t, f"--range {text!r}: {name}") for t, name in zip(parts, "AB"))
    except ArgumentError as e:
        raise SweepError(str(e)) from None
    if not a < b:
        raise SweepError(f"--range {text!r}: A must be less than B")
    # integers in, integers out (an integer key such as mesh.rows); else floats
    a, b = (int(v) if _INT_TEXT.fullmatch(t.strip()) else v for t, v in zip(parts, (a, b)))
    return a, b, n


def search_definition(args: argparse.Namespace, a, b) -> tuple[SweepDefinition, bool]:
    """The search's sweep definition (the scene, preset and sets checked, and KEY at A and B,
    before any Taichi start) and whether KEY is an integer key."""
    from lcetaichi.scene.schema import load_scene

    try:
        key = check_key(args.vary)
    except SweepError:
        raise SweepError(f"--vary {args.vary!r}: not a dotted scene key, e.g. "
                         f"stages.1.width_um") from None
    sets = ([DEFAULT_SOLVER_OVERRIDE] if DEFAULT_SOLVER_OVERRIDE else []) + list(args.set)
    defn = load_definition(args.scene, [Axis(key, (a, b))], args.preset, sets, render=False,
                           arch=args.arch, option="--vary")
    raw = load_scene(defn.scene, base_overrides(defn.preset, False, defn.sets)
                     + [f"{key}={toml_value(a)}"]).raw
    value = value_at(raw, key)
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise SweepError(f"--vary {key}: not a number in the scene ({value_text(value)}): "
                         f"a threshold varies a numeric key")
    return defn, isinstance(value, int)


def bracket_text(lo: float, hi: float) -> tuple[str, str]:
    """``lo`` and ``hi`` to 4 significant figures (more when those would read the same)."""
    for digits in range(4, 17):
        a, b = f"{lo:.{digits}g}", f"{hi:.{digits}g}"
        if a != b:
            return a, b
    return repr(lo), repr(hi)


def report(record: dict, unit: str = "") -> str:
    """The result lines: every crossing with its bracket, in the key's own units."""
    key, (lo, hi) = record["key"], record["range"]
    n, found = len(record["points"]), record["crossings"]
    head = (f"{key} from {lo:.4g} to {hi:.4g}{f' {unit}' if unit else ''} (tol {record['tol']:.4g}): "
            f"{len(found)} crossing{'' if len(found) == 1 else 's'} in {n} runs, "
            f"{record['wall_s']:.1f} s")
    if not found:
        outcomes = sorted({outcome_text(from_json(p["outcome"])) for p in record["points"]})
        return head + f"; every run: {' / '.join(outcomes)}"
    lines = [head]
    for c in found:
        a, b = bracket_text(c["low"], c["high"])
        lines.append(f"  {a} < {key} < {b}{f' {unit}' if unit else ''}: "
                     f"{outcome_text(from_json(c['below']))} -> "
                     f"{outcome_text(from_json(c['above']))}")
    return "\n".join(lines)


def from_json(outcome: dict | None) -> tuple | None:
    return None if outcome is None else (outcome["snapped"], outcome["final_state"])


def search_options(args: argparse.Namespace) -> tuple[Any, Any, int, float | None, int, int | None]:
    """The command's numbers, read and checked: (A, B, coarse values, tol or None, workers,
    threads or None)."""
    coarse = _count(args.coarse, "--coarse", None, 2)
    workers = _count(args.workers, "--workers", 1, 1)
    threads = _count(args.threads, "--threads", None, 1)
    a, b, n = _read_range(args.range, coarse)
    tol = None
    if args.tol is not None:
        try:
            tol = parse_number(args.tol, "--tol", above=0)
        except ArgumentError as e:
            raise SweepError(str(e)) from None
    return a, b, n, tol, workers, threads


def cmd_threshold(args: argparse.Namespace) -> int:
    a, b, n, tol, workers, threads = search_options(args)
    defn, integer = search_definition(args, a, b)
    key = defn.keys[0]
    out = Path(args.out) if args.out else DEFAULT_ROOT / f"{defn.scene.stem}_{key}"
    if not args.quiet:
        print(f"threshold: {key} from {value_text(a)} to {value_text(b)} on {defn.scene.name}"
              f"{f' at preset {defn.preset}' if defn.preset else ''}, {n} coarse values "
              f"-> {out}", file=sys.stderr, flush=True)
    try:
        record = run_threshold(defn, a, b, out, coarse=n, tol=tol, integer=integer,
                               workers=workers, threads=threads, force=args.force,
                               progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"threshold: interrupted; the points that ran are in {out / THRESHOLD_FILE}",
              file=sys.stderr)
        raise
    print(report(record, key_unit(key)))
    if record["failed"]:
        print(f"threshold: {record['failed']} run(s) failed (their errors are in "
              f"{out / THRESHOLD_FILE})", file=sys.stderr)
    return 1 if record["failed"] else 0


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``threshold`` to a top-level ``add_subparsers()``; returns its parser (to which
    lcetaichi.sim.sweep.boundary adds ``--across``)."""
    p = subparsers.add_parser(
        "threshold", help="find where a scene's outcome changes as one key varies",
        usage=USAGE,
        description="Find where a scene's outcome (snapped or not, final state) changes as one "
                    "scene key varies: a coarse scan from A to B, then bisection of every "
                    "bracket whose ends differ until it is at most --tol wide. Every run is a "
                    "sweep point (the scene with the preset, --set and KEY=value).",
        epilog=f"Writes DIR/{THRESHOLD_FILE} (every run and crossing) and each run's folder in "
               f"DIR/{POINTS_DIR}/. A change that changes back between two coarse values is "
               f"not seen: raise --coarse. Exit code 1 when a run failed. See docs/sweeps.md.")
    p.add_argument("scene", metavar="SCENE", help="scene file (TOML)")
    p.add_argument("--vary", metavar="KEY", required=True,
                   help="the dotted scene key to vary, e.g. stages.1.width_um (as for --set)")
    p.add_argument("--range", metavar="A:B", required=True,
                   help="the values of KEY to search, A < B, in the scene file's units "
                        "(A:B:N also sets --coarse N)")
    p.add_argument("--coarse", metavar="N",
                   help=f"values of the coarse scan, A and B included, >= 2 (default {DEFAULT_COARSE})")
    p.add_argument("--tol", metavar="X",
                   help=f"bisect until a bracket is at most X wide, in KEY's units, > 0 (default: "
                        f"{DEFAULT_TOL_FRACTION * 100:g}%% of B - A; an integer key stops at 1)")
    p.add_argument("--preset", metavar="NAME", help=PRESET_HELP)
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="a fixed override for every run (after the preset)")
    p.add_argument("--workers", metavar="N",
                   help="local worker processes for the rounds with several runs (the coarse "
                        "scan, several brackets), >= 1 (default 1: every run in this process)")
    p.add_argument("--threads", metavar="N",
                   help="Taichi CPU threads per worker process, >= 1 (default: cores // workers)")
    p.add_argument("--out", metavar="DIR",
                   help=f"output folder (default: {DEFAULT_ROOT}/<scene>_<KEY>; with --across: "
                        f"{DEFAULT_ROOT}/<scene>_<KEY>_across_<leaf of KEY2>)")
    p.add_argument("--force", action="store_true",
                   help="start over in an --out that holds a search (with --across: rerun the "
                        "values whose folders hold a different search; finished ones of the "
                        "same search are still reused)")
    p.add_argument("--arch", choices=("cpu", "gpu"), default="cpu", help="Taichi backend (cpu)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_threshold)
    return p
