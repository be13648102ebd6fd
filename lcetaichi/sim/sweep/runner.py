"""Running a sweep: every point of a definition not yet in its folder's table, on local worker
processes or a Dask cluster, each row appended to the table as its point ends; the progress.

A killed sweep keeps every finished line; ``resume`` skips those points (and continues a
killed point from its checkpoint, if it wrote one).  A point that fails (invalid scene,
blow-up, dead worker) is recorded with its error and the sweep goes on.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Mapping

from lcetaichi.sim.sweep.definition import RESUME_FIELDS, SweepDefinition, write_definition
from lcetaichi.sim.sweep.executors import Task, cores, run_dask, run_local
from lcetaichi.sim.sweep.grid import SweepError
from lcetaichi.sim.sweep.points import light_columns
from lcetaichi.sim.sweep.table import (FORMAT, POINTS_DIR, RESULTS_CSV, RESULTS_JSON, SWEEP_FILE,
                                       ResultsTable, read_meta, read_results)

__all__ = ["run_sweep"]


class _Progress:
    """A tqdm bar (points done, failed, time left) on a terminal; else one line per point."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool, name: str):
        self.total, self.done, self.failed, self.name = total, done, failed, name
        self.enabled, self.bar = enabled, None
        self.t0, self.start_done = time.perf_counter(), done
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=done, unit="pt", desc=name, file=sys.stderr,
                            smoothing=0.0, dynamic_ncols=True)
            self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix(completed=self.done - self.failed, failed=self.failed, refresh=True)

    def update(self, row: Mapping[str, Any]) -> None:
        self.done += 1
        self.failed += row["status"] != "completed"
        if self.bar is not None:
            self.bar.update(1)
            self._postfix()
        elif self.enabled:
            rate = (time.perf_counter() - self.t0) / max(1, self.done - self.start_done)
            left = rate * (self.total - self.done)
            what = row["status"] if row["status"] != "completed" else (
                "snapped" if row.get("snapped") else "stayed")
            print(f"{self.name}: [{self.done}/{self.total}] point {row['index']} {what} in "
                  f"{row['wall_s']:.1f} s ({self.failed} failed; about {left / 60:.1f} min left)",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _prepare_folder(out: Path, defn: SweepDefinition, resume: bool, force: bool) -> None:
    """Check that ``out`` can take the sweep (or, with ``resume``, holds this sweep); clear the
    tables (and, with ``force``, the old points) of a sweep started over."""
    from lcetaichi.io import output

    meta_path = out / SWEEP_FILE
    if resume:
        meta = read_meta(out) if meta_path.exists() else None
        if meta is None:
            raise SweepError(f"nothing to resume in {out}: no {SWEEP_FILE}")
        old = {k: meta["definition"].get(k) for k in RESUME_FIELDS}
        new = {k: defn.to_dict()[k] for k in RESUME_FIELDS}
        new = json.loads(json.dumps(output.json_safe(new)))  # as sweep.json holds it
        diff = [k for k in RESUME_FIELDS if old[k] != new[k]]
        if diff:
            what = ", ".join("the scene's content" if k == "base_scene" else k for k in diff)
            raise SweepError(f"{out} holds a different sweep ({what} differ); resume with the same "
                             f"scene, --preset, --set and --grid, or start another --out")
        return
    if meta_path.exists() and not force:
        raise SweepError(f"{out} already holds a sweep: pass --resume to continue it or --force "
                         f"to start it over")
    if not meta_path.exists() and out.is_dir() and any(out.iterdir()) and not force:
        raise SweepError(f"{out} exists and is not a sweep folder: choose another --out")
    if force and meta_path.exists():
        shutil.rmtree(out / POINTS_DIR, ignore_errors=True)
    for name in (RESULTS_CSV, RESULTS_JSON):
        (out / name).unlink(missing_ok=True)


def _tasks(defn: SweepDefinition, out: Path, done: Mapping[int, dict], resume: bool) -> list[Task]:
    """A task for every point of ``defn`` not in ``done``, in index order."""
    return [Task(p, dict(scene_path=str(defn.scene), overrides=p.values,
                         out_dir=str((out / p.folder).resolve()), preset=defn.preset,
                         sets=list(defn.sets), arch=defn.arch, render=defn.render,
                         resume=resume)) for p in defn.points() if p.index not in done]


def _announce(defn: SweepDefinition, out: Path, tasks: list, groups: list, size: int,
              workers: int | None, scheduler: Any) -> None:
    where = (f"Dask cluster {scheduler}" if scheduler is not None else
             f"{max(1, min(workers or cores(), len(groups)))} local worker process(es)"
             + (f", batches of {size}" if size > 1 else ""))
    print(f"sweep {defn.name}: {defn.size} points ({' x '.join(str(len(a.values)) for a in defn.axes)}) "
          f"of {defn.scene.name}{f' at preset {defn.preset}' if defn.preset else ''}, "
          f"{len(tasks)} to run on {where} -> {out}", file=sys.stderr, flush=True)


def run_sweep(defn: SweepDefinition, out_dir: str | Path, *, workers: int | None = None,
              scheduler: Any = None, resume: bool = False, retry_failed: bool = False,
              force: bool = False, progress: bool = True, threads: int | None = None,
              batch: int = 1) -> dict:
    """Run every point of ``defn`` not yet in ``out_dir``'s table; returns a summary
    (counts, ``rows`` sorted by index).  Local worker processes (``workers``, default: the
    cores; ``threads``: Taichi CPU threads per worker, default cores // workers) unless
    ``scheduler`` (a Dask scheduler address, or anything ``distributed.Client`` accepts).
    ``batch`` > 1: each worker task runs up to that many consecutive points as one batch
    (`run_points`)."""
    from lcetaichi.io import output

    out = Path(out_dir)
    _prepare_folder(out, defn, resume, force)
    points = defn.points()
    columns = defn.columns()
    table = ResultsTable(out / RESULTS_CSV, columns)
    rows: dict[int, dict] = {}
    if resume:
        rows = {r["index"]: r for r in read_results(out)
                if r["status"] == "completed" or not retry_failed}
    else:
        write_definition(out, defn)
    table.rewrite(rows[i] for i in sorted(rows))  # clean: no partial line, no retried rows
    before = len(rows)
    tasks = _tasks(defn, out, rows, resume)
    size = max(1, int(batch))
    groups = [tasks[k:k + size] for k in range(0, len(tasks), size)]
    base_light = light_columns(defn.base_scene, {}, defn.keys)
    if progress:
        _announce(defn, out, tasks, groups, size, workers, scheduler)
    bar = _Progress(len(points), before, sum(r["status"] != "completed" for r in rows.values()),
                    progress, defn.name)
    t0 = time.perf_counter()

    def write_json_table() -> None:
        output.write_json(out / RESULTS_JSON, {
            "format": FORMAT, "name": defn.name, "columns": columns, "points": len(points),
            "finished": len(rows), "failed": sum(r["status"] != "completed" for r in rows.values()),
            "rows": [rows[i] for i in sorted(rows)]})

    def on_row(task: Task, row: dict) -> None:
        row = {"index": task.point.index, "point": task.point.folder, **row}
        for name, value in base_light.items():
            if row.get(name) is None:
                row[name] = value
        table.append(row)
        rows[task.point.index] = row
        write_json_table()
        bar.update(row)

    try:
        if not tasks:
            pass
        elif scheduler is not None:
            run_dask(groups, scheduler, on_row)
        else:
            run_local(groups, workers, threads, on_row)
    finally:
        bar.close()
        write_json_table()
    ordered = [rows[i] for i in sorted(rows)]
    return {"name": defn.name, "out_dir": str(out), "points": len(points), "previous": before,
            "run": len(rows) - before, "completed": sum(r["status"] == "completed" for r in ordered),
            "failed": sum(r["status"] != "completed" for r in ordered),
            "pending": len(points) - len(rows), "wall_s": time.perf_counter() - t0, "rows": ordered}
