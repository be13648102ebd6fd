"""``lcetaichi threshold ... --across KEY2=A2:B2:STEP``: a phase boundary, traced as one
threshold search over KEY for every value of a second key.

For every value of KEY2 from A2 to B2 in steps of STEP (both ends included, scene-file units),
`threshold.run_threshold` searches KEY from A to B with ``KEY2=value`` as one more ``--set``
(after the others).  The values run coarse to fine (`coarse_to_fine`: every 4th step first,
then every 2nd, then the rest), so that an early look at the folder already spans the range.

The folder (``--out``, default runs/thresholds/<scene>_<KEY>_across_<leaf of KEY2>):

    boundary.json       the trace (FORMAT): scene, key, across, the values, and per value its
                        folder, status and crossings; rewritten atomically after every value
    <leaf>=<value>/     each value's ordinary threshold folder (threshold.json, points/), e.g.
                        width_um=125/

Resuming: a value whose folder already holds a finished threshold.json of the same search
(`threshold.search_spec`: scene, key, range, coarse, tol, integer, preset and overrides, the
KEY2 entry included) is reused, not rerun; one holding an unfinished search of the same kind
is run again from its start; one holding a different search is refused (`force`: rerun).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from lcetaichi.version import __version__
from lcetaichi.args import ArgumentError, parse_number, parse_range
from lcetaichi.scene.overrides import toml_value
from lcetaichi.sim.sweep.definition import SweepDefinition, load_definition, value_text
from lcetaichi.sim.sweep.grid import SweepError, check_key
from lcetaichi.sim.sweep import threshold as _threshold

__all__ = ["FORMAT", "BOUNDARY_FILE", "parse_across", "across_values", "coarse_to_fine",
           "value_folder", "value_definition", "trace_boundary", "read_boundary", "value_line",
           "boundary_label", "cmd_across", "register"]

FORMAT = "lcetaichi-boundary/1"
BOUNDARY_FILE = "boundary.json"

_INT_TEXT = re.compile(r"[+-]?[0-9]+")
_SOLVER_TEXT = {"quasistatic": "quasi-static"}


# --------------------------------------------------------------------------------------------
# The values of KEY2 and their order


def across_values(a: float, b: float, step: float, integer: bool = False) -> list:
    """A to B in steps of ``step``, both ends included (B - A must be a whole number of
    steps); floats rounded to 12 significant digits, as grid values are."""
    if not step > 0:
        raise SweepError(f"--across: STEP must be > 0, not {step:g}")
    if not a <= b:
        raise SweepError(f"--across: A2 = {a:g} is above B2 = {b:g}")
    if integer:
        if (b - a) % step:
            raise SweepError(f"--across: {b} - {a} is not a whole number of steps of {step}")
        return list(range(int(a), int(b) + 1, int(step)))
    steps = (b - a) / step
    n = round(steps)
    if abs(steps - n) > 1e-9 * max(1.0, steps):
        raise SweepError(f"--across: {b:g} - {a:g} is not a whole number of steps of {step:g} "
                         f"({steps:.6g} steps)")
    try:
        values = parse_range(f"{a!r}:{b!r}:{n + 1}", "--across") if n else (a,)
    except ArgumentError as e:
        raise SweepError(str(e)) from None
    return [float(f"{v:.12g}") for v in values]


def parse_across(text: str) -> tuple[str, list]:
    """``KEY2=A2:B2:STEP`` -> (KEY2, its values from A2 to B2); integers stay integers."""
    key, sep, spec = text.partition("=")
    parts = spec.split(":")
    if not sep or len(parts) != 3:
        raise SweepError(f"--across {text!r}: expected KEY2=A2:B2:STEP, e.g. "
                         f"stages.1.width_um=100:500:25")
    try:
        key = check_key(key.strip())
    except SweepError:
        raise SweepError(f"--across {text!r}: {key.strip()!r} is not a dotted scene key, e.g. "
                         f"stages.1.width_um") from None
    try:
        a, b, step = (parse_number(t, f"--across {text!r}: {name}")
                      for t, name in zip(parts, ("A2", "B2", "STEP")))
    except ArgumentError as e:
        raise SweepError(str(e)) from None
    integer = all(_INT_TEXT.fullmatch(t.strip()) for t in parts)
    if integer:
        a, b, step = int(a), int(b), int(step)
    return key, across_values(a, b, step, integer)


def coarse_to_fine(n: int) -> list[int]:
    """The order to run ``n`` values in: every 4th index first (0, 4, 8, ...), then the rest of
    every 2nd (2, 6, ...), then the others (1, 3, 5, ...)."""
    first = list(range(0, n, 4))
    second = [i for i in range(0, n, 2) if i % 4]
    return first + second + list(range(1, n, 2))


def value_folder(key: str, value: Any) -> str:
    """A value's folder name: the leaf of ``key``, ``=``, the value (``width_um=125``,
    ``width_um=112.5``)."""
    name = f"{key.rsplit('.', 1)[-1]}={value_text(value)}"
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", name)


def value_definition(defn: SweepDefinition, key: str, value: Any) -> SweepDefinition:
    """``defn`` (a threshold search's one-axis definition) with ``key=value`` as one more
    fixed override, after the others; checked on the scene as `load_definition` checks."""
    return load_definition(defn.scene, defn.axes, defn.preset,
                           [*defn.sets, f"{key}={toml_value(value)}"], render=defn.render,
                           arch=defn.arch, option="--vary")


# --------------------------------------------------------------------------------------------
# The trace


def _read_json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _existing(folder: Path, spec: dict) -> tuple[str, dict | None]:
    """What a value's folder holds: ("none", None), ("finished", record) for a finished search
    of ``spec``, ("unfinished", record) for one that did not finish, or ("different: WHY",
    record) for another search."""
    path = folder / _threshold.THRESHOLD_FILE
    if not path.exists():
        if folder.is_dir() and any(folder.iterdir()):
            return "different: it is not a threshold folder", None
        return "none", None
    rec = _read_json(path)
    if rec is None or rec.get("format") != _threshold.FORMAT:
        return f"different: {path.name} is not a readable {_threshold.FORMAT} file", rec
    for k in _threshold.SPEC_FIELDS:
        if rec.get(k) != spec[k]:
            return f"different: {k} {json.dumps(rec.get(k))} there, {json.dumps(spec[k])} now", rec
    return ("finished" if rec.get("status") == "finished" else "unfinished"), rec


def _check_trace_folder(out: Path, record: dict, force: bool) -> None:
    """Refuse a folder holding another trace (other scene, key or across key) or files that are
    not a trace's, unless ``force``."""
    if force:
        return
    path = out / BOUNDARY_FILE
    if path.exists():
        old = _read_json(path)
        if old is None or old.get("format") != FORMAT:
            raise SweepError(f"{path} is not a readable {FORMAT} file: pass --force to overwrite "
                             f"it, or choose another --out")
        for k in ("scene", "key", "across"):
            if old.get(k) != record[k]:
                raise SweepError(f"{out} holds a boundary trace of {old.get('key')} across "
                                 f"{old.get('across')} on {old.get('scene')}: pass --force to "
                                 f"trace {record['key']} across {record['across']} there, or "
                                 f"choose another --out")
    elif out.is_dir() and any(out.iterdir()):
        raise SweepError(f"{out} exists and is not a boundary trace folder (no {BOUNDARY_FILE}): "
                         f"choose another --out")


def _check_across(defn: SweepDefinition, across: str) -> None:
    if across == defn.keys[0]:
        raise SweepError(f"--across {across}: the key the search varies (--vary); choose another")
    if any(s.partition("=")[0].strip() == across for s in defn.sets):
        raise SweepError(f"--across {across}: also given by --set; drop one")


def _crossings(rec: dict) -> list[dict]:
    return [{k: c[k] for k in ("low", "high", "width", "below", "above")}
            for c in rec.get("crossings", [])]


def trace_boundary(defn: SweepDefinition, across: str, values: Sequence, lo: float, hi: float,
                   out_dir: str | Path, *, coarse: int = _threshold.DEFAULT_COARSE,
                   tol: float | None = None, integer: bool = False, workers: int = 1,
                   threads: int | None = None, force: bool = False, progress: bool = True,
                   on_value=None) -> dict:
    """One `threshold.run_threshold` of ``defn``'s axis key from ``lo`` to ``hi`` for every
    value of ``across`` in ``values``, that value as the last fixed override; each value's
    search in ``out_dir/<leaf>=<value>/``, run in `coarse_to_fine` order (a folder holding
    the same search, finished, is reused), and ``out_dir/boundary.json`` rewritten after every
    value.  ``on_value(entry, record)`` is called after each value (the boundary's entry for
    it and its threshold.json).  Returns what boundary.json holds."""
    from lcetaichi.io import output

    out = Path(out_dir)
    values = sorted(values)
    if not values:
        raise SweepError("--across: no values")
    _check_across(defn, across)
    folders = [value_folder(across, v) for v in values]
    if len(set(folders)) < len(folders):
        raise SweepError(f"--across: values closer than the 6 digits of their folder names "
                         f"({', '.join(folders[:4])}...): choose a coarser STEP")
    defns = [value_definition(defn, across, v) for v in values]  # every value checked first
    specs = [_threshold.search_spec(d, lo, hi, coarse=coarse, tol=tol, integer=integer)
             for d in defns]
    order = coarse_to_fine(len(values))
    record: dict[str, Any] = {
        "format": FORMAT, "status": "running", "scene": str(defn.scene), "key": defn.keys[0],
        "across": across, "values": list(values), "order": [values[i] for i in order],
        "range": specs[0]["range"], "coarse": specs[0]["coarse"], "tol": specs[0]["tol"],
        "integer": integer, "preset": defn.preset, "overrides": list(defn.sets),
        "solver": ((defns[0].base_scene or {}).get("dynamics") or {}).get("solver"),
        "arch": defn.arch,
        "results": [{"value": v, "folder": f, "status": "pending", "reused": False,
                     "crossings": [], "points": 0, "failed": 0, "wall_s": None}
                    for v, f in zip(values, folders)],
        "wall_s": 0.0, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "lcetaichi": __version__}
    _check_trace_folder(out, record, force)
    # refuse a value folder holding another search before any run, not half way through
    found = [_existing(out / f, s) for f, s in zip(folders, specs)]
    for f, (state, _) in zip(folders, found):
        if state.startswith("different") and not force:
            raise SweepError(f"{out / f} holds a different threshold search "
                             f"({state.partition(': ')[2]}): "
                             f"pass --force to rerun it, or choose another --out")
    t0 = time.perf_counter()

    def save() -> None:
        record["wall_s"] = time.perf_counter() - t0
        output.write_json(out / BOUNDARY_FILE, record)

    save()
    for n, i in enumerate(order):
        entry, (state, rec) = record["results"][i], found[i]
        if state != "finished":
            if progress:
                print(f"threshold: {across} = {value_text(values[i])} ({n + 1}/{len(values)}) "
                      f"-> {out / folders[i]}", file=sys.stderr, flush=True)
            entry["status"] = "running"
            save()
            try:
                rec = _threshold.run_threshold(defns[i], lo, hi, out / folders[i], coarse=coarse,
                                               tol=tol, integer=integer, workers=workers,
                                               threads=threads, force=state != "none",
                                               progress=progress)
            except BaseException:
                entry["status"] = record["status"] = "interrupted"
                save()
                raise
        entry.update(status="finished", reused=state == "finished", crossings=_crossings(rec),
                     points=len(rec.get("points", [])), failed=rec.get("failed", 0),
                     wall_s=rec.get("wall_s"))
        if n == len(order) - 1:
            record["status"] = "finished"
        save()
        if on_value is not None:
            on_value(entry, rec)
    return record


def read_boundary(folder: str | Path) -> dict:
    """A trace folder's boundary.json (SweepError when it has none, or not this format)."""
    path = Path(folder) / BOUNDARY_FILE
    if not path.exists():
        raise SweepError(f"{folder}: not a boundary trace folder (no {BOUNDARY_FILE}; "
                         f"lcetaichi threshold ... --across KEY2=A2:B2:STEP writes one)")
    data = _read_json(path)
    if data is None or data.get("format") != FORMAT:
        raise SweepError(f"{path}: not a readable {FORMAT} file")
    return data


def boundary_label(trace: dict) -> str:
    """The legend of a trace: "FE boundary (SOLVER)", the solver from its last
    dynamics.solver override, else the one its scene had."""
    solver = trace.get("solver")
    for s in trace.get("overrides", []):
        k, _, v = s.partition("=")
        if k.strip() == "dynamics.solver":
            solver = v.strip().strip("\"'")
    return f"FE boundary ({_SOLVER_TEXT.get(solver, solver)})" if solver else "FE boundary"


# --------------------------------------------------------------------------------------------
# The command: ``lcetaichi threshold``, registered here (threshold.register, and --across)


def value_line(entry: dict, key: str, unit: str = "") -> str:
    """One line for a value: its folder name and every crossing's bracket and outcomes."""
    u = f" {unit}" if unit else ""
    head = f"{entry['folder']}:"
    if entry["status"] != "finished":
        return f"{head} {entry['status']}"
    parts = []
    for c in entry["crossings"]:
        a, b = _threshold.bracket_text(c["low"], c["high"])
        parts.append(f"{a} < {key} < {b}{u} ({_threshold.outcome_text(_threshold.from_json(c['below']))}"
                     f" -> {_threshold.outcome_text(_threshold.from_json(c['above']))})")
    n = len(parts)
    text = f"{head} {n} crossing{'' if n == 1 else 's'}" + (": " + "; ".join(parts) if parts else "")
    extra = [f"{entry['failed']} failed"] if entry["failed"] else []
    extra += ["reused"] if entry["reused"] else []
    return text + (f" [{', '.join(extra)}]" if extra else "")


def cmd_across(args: argparse.Namespace) -> int:
    """``lcetaichi threshold SCENE --vary KEY --range A:B ... --across KEY2=A2:B2:STEP``."""
    a, b, n, tol, workers, threads = _threshold.search_options(args)
    across, values = parse_across(args.across)
    defn, integer = _threshold.search_definition(args, a, b)
    key = defn.keys[0]
    value = _threshold.value_at(defn.base_scene or {}, across)  # None: unset, or no such key
    if value is not None and (not isinstance(value, (int, float)) or isinstance(value, bool)):
        raise SweepError(f"--across {across}: not a number in the scene ({value_text(value)}): "
                         f"a boundary is traced across a numeric key")
    if isinstance(value, float):  # 100:500:50 across a float key: the same search as 100.0:...
        values = [float(v) for v in values]
    _check_across(defn, across)
    for v in values:  # every value checked on the scene before the first line
        value_definition(defn, across, v)
    leaf = across.rsplit(".", 1)[-1]
    out = (Path(args.out) if args.out
           else _threshold.DEFAULT_ROOT / f"{defn.scene.stem}_{key}_across_{leaf}")
    unit = _threshold.key_unit(key)
    if not args.quiet:
        print(f"threshold: {key} from {value_text(a)} to {value_text(b)} across {across} = "
              f"{value_text(values[0])} .. {value_text(values[-1])} ({len(values)} values) on "
              f"{defn.scene.name}{f' at preset {defn.preset}' if defn.preset else ''}, {n} coarse "
              f"values each -> {out}", file=sys.stderr, flush=True)

    def on_value(entry: dict, rec: dict) -> None:
        print(value_line(entry, key, unit), flush=True)

    try:
        record = trace_boundary(defn, across, values, a, b, out, coarse=n, tol=tol,
                                integer=integer, workers=workers, threads=threads,
                                force=args.force, progress=not args.quiet, on_value=on_value)
    except KeyboardInterrupt:
        print(f"threshold: interrupted; the values done are in {out / BOUNDARY_FILE} (run the "
              f"same command again to go on: finished values are reused)", file=sys.stderr)
        raise
    results = record["results"]
    failed = sum(r["failed"] for r in results)
    if not args.quiet:
        reused = sum(r["reused"] for r in results)
        print(f"threshold: {len(results)} values ({reused} reused), "
              f"{sum(r['points'] for r in results)} runs, {record['wall_s']:.1f} s -> "
              f"{out / BOUNDARY_FILE}", file=sys.stderr)
    if failed:
        print(f"threshold: {failed} run(s) failed (their errors are in the values' "
              f"{_threshold.THRESHOLD_FILE})", file=sys.stderr)
    return 1 if failed else 0


def _cmd(args: argparse.Namespace) -> int:
    return _threshold.cmd_threshold(args) if args.across is None else cmd_across(args)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``threshold`` (threshold.register) with ``--across`` to a top-level
    ``add_subparsers()``."""
    p = _threshold.register(subparsers)
    p.usage = _threshold.USAGE.replace(" [--workers N]", " [--across KEY2=A2:B2:STEP] [--workers N]")
    p.epilog += (f" With --across, one such search per value of KEY2, each in DIR/<leaf of "
                 f"KEY2>=<value>/, and DIR/{BOUNDARY_FILE}.")
    p.add_argument("--across", metavar="KEY2=A2:B2:STEP",
                   help="trace a boundary: one search for every value of the dotted key KEY2 "
                        "from A2 to B2 in steps of STEP (both included, scene-file units), "
                        "KEY2=value one more --set; values run every 4th first, then every "
                        "2nd, then the rest; a value whose folder holds the same search, "
                        "finished, is reused")
    p.set_defaults(func=_cmd)
