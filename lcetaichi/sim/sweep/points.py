"""One grid point, or a batch of points, run as full scene runs; Taichi thread ownership.

``run_point`` and ``run_points`` are pure functions of their (picklable) arguments: local
worker processes and Dask workers run the same ones, so both give the same rows.
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from lcetaichi.args import one_line
from lcetaichi.sim.sweep.definition import base_overrides
from lcetaichi.scene.overrides import toml_value
from lcetaichi.sim.sweep.table import COLUMNS_AFTER, OUTCOME

__all__ = ["STAGE_KEY", "light_stage", "light_columns", "empty_row", "run_point", "run_points"]

# a swept key of a stage's light: the plot and the table's light columns read it
STAGE_KEY = re.compile(r"stages\.(\d+)\.(intensity_mW_cm2|width_um|mask)$")


def light_stage(raw: Mapping | None, keys: Iterable[str]) -> int | None:
    """The stage whose light the sweep varies: the stage of a swept intensity/width/mask key,
    else the first lit stage with a mask other than uniform."""
    for key in keys:
        m = STAGE_KEY.match(key)
        if m:
            return int(m.group(1))
    for i, st in enumerate((raw or {}).get("stages") or []):
        if st.get("light") == "on" and st.get("mask") not in (None, "uniform"):
            return i
    return None


def light_columns(raw: Mapping | None, values: Mapping[str, Any], keys: Iterable[str] = ()) -> dict:
    """mask, intensity_mW_cm2 and width_um of the lit stage (`light_stage`), swept values first."""
    k = light_stage(raw, [*values, *keys])
    out = {"mask": None, "intensity_mW_cm2": None, "width_um": None}
    if k is None:
        return out
    stages = (raw or {}).get("stages") or []
    if k < len(stages):
        for name in out:
            out[name] = stages[k].get(name)
    for name in out:  # the swept value wins (and is all there is when the scene is invalid)
        if f"stages.{k}.{name}" in values:
            out[name] = values[f"stages.{k}.{name}"]
    return out


def empty_row(values: Mapping[str, Any]) -> dict:
    """A failed point's row before anything is known: its swept values, every column None."""
    row = dict(values)
    row.update({c: None for c in COLUMNS_AFTER})
    row["status"] = "failed"
    return row


# Taichi's CPU runtime may only be driven from the thread that started it (an assertion in
# its LLVM context), and one process has one runtime.  run_point therefore runs the FE part on
# the main thread, or, from any other thread (a Dask worker's task threads), on one dedicated
# thread per process; a lock keeps two points from sharing the runtime at once.
_taichi_lock = threading.Lock()
_taichi_thread = {"executor": None, "owner": None}
_executor_lock = threading.Lock()


def _claim_taichi() -> None:
    """Make the calling thread the one that owns Taichi (restarting it if another started it)."""
    from lcetaichi import backend

    me = threading.get_ident()
    arch = backend.current_arch()
    if arch is not None:
        owner = _taichi_thread["owner"] or threading.main_thread().ident
        if owner != me:
            backend.init(arch)  # ti.reset + ti.init here; the scene's precision follows in ensure()
    _taichi_thread["owner"] = me


def _locked(fn: Callable, *args) -> Any:
    with _taichi_lock:
        _claim_taichi()
        return fn(*args)


def _on_taichi_thread(fn: Callable, *args) -> Any:
    if threading.current_thread() is threading.main_thread():
        return _locked(fn, *args)
    with _executor_lock:
        if _taichi_thread["executor"] is None:
            from concurrent.futures import ThreadPoolExecutor
            _taichi_thread["executor"] = ThreadPoolExecutor(1, thread_name_prefix="lcetaichi-taichi")
    return _taichi_thread["executor"].submit(_locked, fn, *args).result()


def run_point(scene_path: str | Path, overrides: Mapping[str, Any], out_dir: str | Path,
              preset: str | None = None, *, sets: Sequence[str] = (), arch: str = "cpu",
              render: bool = False, resume: bool = False) -> dict:
    """Run one grid point: the scene with ``preset``, ``output.render = false`` (unless
    ``render``), the fixed ``sets`` and then ``overrides`` ({dotted key: value}), written to
    ``out_dir``.  With ``resume``, a checkpoint left in ``out_dir`` by a killed run of the same
    scene is continued.

    Returns the row: the swept values, mask / intensity_mW_cm2 / width_um of the lit stage,
    status ("completed" or "failed"), the outcome (initial_state, final_state, snapped,
    snap_time_s, mid_deflection_um, energy_release_mJ_cm3, steps; None when failed), wall_s and
    error (one line, None when completed).  Never raises for a failed point (only for
    KeyboardInterrupt).  Picklable: it is what local workers and Dask workers run.
    """
    return _on_taichi_thread(_run_point, str(scene_path), dict(overrides), str(out_dir), preset,
                             tuple(sets), arch, render, resume)


def _point_scene(scene_path: str, overrides: Mapping[str, Any], preset: str | None,
                 sets: Sequence[str], render: bool):
    """The scene of one grid point: the preset and base settings, the fixed sets, then the point."""
    from lcetaichi.scene.schema import load_scene

    return load_scene(scene_path, base_overrides(preset, render, sets)
                      + [f"{k}={toml_value(v)}" for k, v in overrides.items()])


def _point_row(overrides: Mapping[str, Any], raw: Mapping | None, summary: dict | None,
               error: str | None = None) -> dict:
    """A point's row from its run's summary (None: the run did not happen, see `error`)."""
    row = empty_row(overrides)
    row.update(light_columns(raw, overrides))
    for name in OUTCOME:
        row[name] = None if summary is None else summary.get(name)
    if summary is not None and summary.get("snaps") is not None:
        row["snap_count"] = len(summary["snaps"])
    if summary is not None and summary.get("status") == "completed":
        row["status"] = "completed"
    else:
        row["status"] = "failed"
        row["error"] = error or summary.get("message") or \
            f"the run ended with status {summary.get('status')!r}"
    return row


def _run_point(scene_path: str, overrides: dict, out_dir: str, preset: str | None,
               sets: tuple, arch: str, render: bool, resume: bool) -> dict:
    t0 = time.perf_counter()
    raw = None
    try:
        scene = _point_scene(scene_path, overrides, preset, sets, render)
        raw = scene.raw
        from lcetaichi import backend
        from lcetaichi.sim.runner import run_scene
        backend.fresh(arch, scene.mesh.float_bits)  # this point's kernels from the offline cache

        out = Path(out_dir)
        summary = run_scene(scene, out, arch=arch, force=True, quiet=True,
                            resume=resume and _checkpoint_matches(out, scene))
        row = _point_row(overrides, raw, summary)
    except Exception as e:  # a failed point is recorded, never raised
        row = _point_row(overrides, raw, None, one_line(e, typed=True))
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_points(points: Sequence[Mapping[str, Any]]) -> list[dict]:
    """Run several grid points (each a dict of `run_point`'s arguments) as batches: points
    whose strips can share an Engine (`batch.batch_key`) are advanced by the same launches.
    Returns their rows in order; a row's wall_s is its share of its batch's time.  No
    checkpoints: a killed batch is rerun whole.  Picklable, like run_point."""
    return _on_taichi_thread(_run_points, [dict(p) for p in points])


def _run_points(points: list[dict]) -> list[dict]:
    from lcetaichi.sim.batch import group_scenes, run_batch

    rows: list[dict | None] = [None] * len(points)
    scenes, where = [], []
    for i, p in enumerate(points):
        t0 = time.perf_counter()
        try:
            scenes.append(_point_scene(str(p["scene_path"]), p["overrides"], p.get("preset"),
                                       p.get("sets", ()), p.get("render", False)))
            where.append(i)
        except Exception as e:  # an invalid point: recorded, the others run
            rows[i] = _point_row(p["overrides"], None, None, one_line(e, typed=True))
            rows[i]["wall_s"] = time.perf_counter() - t0
    for group in group_scenes(scenes, len(scenes) or 1):
        members = [where[g] for g in group]
        t0 = time.perf_counter()
        try:
            from lcetaichi import backend
            backend.fresh(points[members[0]].get("arch", "cpu"), scenes[group[0]].mesh.float_bits)
            summaries = run_batch([scenes[g] for g in group],
                                  [Path(points[i]["out_dir"]) for i in members],
                                  arch=points[members[0]].get("arch", "cpu"), force=True, quiet=True)
            error = None
        except Exception as e:  # the batch could not start: every point in it failed
            summaries, error = [None] * len(group), one_line(e, typed=True)
        share = (time.perf_counter() - t0) / len(group)
        for g, i, summary in zip(group, members, summaries):
            rows[i] = _point_row(points[i]["overrides"], scenes[g].raw, summary, error)
            rows[i]["wall_s"] = share
    return rows


def _checkpoint_matches(out: Path, scene) -> bool:
    from lcetaichi.io.results import CHECKPOINT_FILE
    from lcetaichi.sim import checkpoint

    if not (out / CHECKPOINT_FILE).exists():
        return False
    try:
        checkpoint.load(out, scene)
    except Exception:  # another scene's (or unreadable): start the point afresh
        return False
    return True
