"""Run a scene end to end: start the backend, build the Simulation, run its stages
(`sim.stages`), summarize and write the results (summary.json, trajectory.npz, frames).

The clocks and the initial state are `sim.simulation`'s; what is recorded, `sim.recorder`'s;
what the terminal shows while it goes, `sim.progress`'s.
"""

from __future__ import annotations

import functools
import json
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from lcetaichi import backend
from lcetaichi.version import __version__
from lcetaichi.fe import measure
from lcetaichi.errors import RunError
from lcetaichi.io import output
from lcetaichi.io.results import (CHECKPOINT_FILE, RUN_DIRS, RUN_FILES, RUN_MARKERS, SUMMARY_FILE,
                                  TRAJECTORY_FILE, with_units)
from lcetaichi.scene.model import first_lit_stage
from lcetaichi.sim import checkpoint
from lcetaichi.sim.interrupts import Interrupted, catching_signals
from lcetaichi.sim.recorder import Recorder
from lcetaichi.sim.cycles import find_cycles
from lcetaichi.sim.snaps import find_snaps
from lcetaichi.sim.chunks import drive
from lcetaichi.sim.simulation import Simulation
from lcetaichi.sim.stages import StageLoop

# A snap's duration scale (radians of the first mode): an explicit run's kinetic peak is sought
# from this before the crossing, and its ringing read over twice this after (sim/snaps.py).
SNAP_WINDOW_RADIANS = 20.0
# the first snap's actuation figures that the summary carries at its top level
SNAP_FIGURES = ("swing_at_fold_um", "largest_swing_um", "transit_ms", "peak_speed_mm_s",
                "mean_power_snap_W_cm3", "mean_power_from_light_W_cm3")


class RunInterrupted(Interrupted):
    """A run stopped by Ctrl-C or SIGTERM after writing its summary (status "interrupted"),
    trajectory and a checkpoint of the state at the stop.  time_s: the physical time reached;
    checkpoint_s: the time of the checkpoint a resume continues from (None: no checkpoint,
    start over); signum: the signal (exit status 128 + signum)."""

    def __init__(self, out_dir: Path, time_s: float, checkpoint_s: float | None, signum: int):
        self.out_dir = Path(out_dir)
        super().__init__(signum, f"interrupted at t = {time_s:.4g} s; results so far in {out_dir}",
                         time_s, checkpoint_s)


def _check_out_dir(out_dir: Path, scene, force: bool) -> None:
    """Refuse (unless force) a folder holding another scene's run, or a finished run of this
    one; a run of this scene that did not finish (running, interrupted, failed) is rerun."""
    summary = out_dir / SUMMARY_FILE
    if not summary.exists() or force:
        return
    try:
        old = json.loads(summary.read_text())
    except (OSError, ValueError):
        old = None
    if not isinstance(old, dict) or old.get("scene") != scene.raw:
        raise RunError(f"{out_dir} holds the results of a different run; choose another "
                       f"--out or pass --force to overwrite")
    if old.get("status") == "completed":
        raise RunError(f"{out_dir} holds a finished run of this scene; use --force to overwrite "
                       f"it or --resume to continue a killed run")


def clear_run_outputs(out_dir: Path) -> list[Path]:
    """Remove what an earlier run left in out_dir (RUN_FILES, RUN_DIRS; never another file).
    Returns the paths removed."""
    removed = []
    for name in RUN_FILES:
        removed += [p for p in (out_dir / name, *out_dir.glob(f".{name}.*.tmp")) if p.is_file()]
    for sub, patterns in RUN_DIRS.items():
        removed += [p for pattern in patterns for p in (out_dir / sub).glob(pattern) if p.is_file()]
    for path in removed:
        path.unlink()
    for sub in RUN_DIRS:
        if (out_dir / sub).is_dir() and not any((out_dir / sub).iterdir()):
            (out_dir / sub).rmdir()
    return removed


def versions() -> dict:
    import scipy
    import taichi
    return {"lcetaichi": __version__, "taichi": ".".join(map(str, taichi.__version__)),
            "numpy": np.__version__, "scipy": scipy.__version__,
            "python": platform.python_version()}


@functools.lru_cache(maxsize=1)
def git_commit() -> tuple[str | None, bool | None]:
    """(commit, dirty) of the package's source when it is a git checkout (the folder above
    lcetaichi/ is the top of the work tree), else (None, None).  Never raises."""
    source = Path(__file__).resolve().parents[2]
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel", "HEAD"], cwd=source,
                             capture_output=True, text=True, timeout=10)
        lines = top.stdout.split()
        if top.returncode != 0 or len(lines) != 2 or Path(lines[0]).resolve() != source:
            return None, None
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                cwd=source, capture_output=True, text=True, timeout=10)
        return lines[1], (bool(status.stdout.strip()) if status.returncode == 0 else None)
    except (OSError, subprocess.SubprocessError, ValueError):
        return None, None


def taichi_threads() -> int | None:
    """Taichi's CPU thread count in force (None before Taichi starts, or if unknown)."""
    try:
        import taichi as ti
        return int(ti.lang.impl.current_cfg().cpu_max_num_threads)
    except Exception:  # noqa: BLE001 - provenance must never fail a run
        return None


def make_provenance(preset: str | None = None, command: list[str] | None = None,
                    resumed: bool = False, started: datetime | None = None) -> dict:
    """How this run was made: the preset, the command line (None outside the CLI) and the
    folder it ran in, the package version and git commit, the start time (UTC, ISO 8601;
    default now), whether it resumed a checkpoint, Taichi's arch and CPU threads."""
    commit, dirty = git_commit()
    started = started or datetime.now(timezone.utc)
    return {"preset": preset, "command": None if command is None else list(command),
            "cwd": str(Path.cwd()) if command is not None else None,
            "lcetaichi": __version__, "git_commit": commit, "git_dirty": dirty,
            "started_utc": started.isoformat(timespec="seconds"),
            "resumed": bool(resumed), "arch": backend.current_arch(),
            "taichi_cpu_threads": taichi_threads()}


def light_on_time(scene, reports: list[dict]) -> float | None:
    """When the light came on [s]: the start of the first lit stage (the end of the one before;
    0 when the scene starts lit, as the flat-strip scenes do).  None: it never came on, or its
    stage has not started yet."""
    first = first_lit_stage(scene.stages)
    if first is None:
        return None
    if first == 0:
        return 0.0
    return reports[first - 1]["end_time_s"] if first <= len(reports) else None


def summarize(sim: Simulation, recorder: Recorder, reports: list[dict], wall: float,
              status: str = "completed", message: str | None = None,
              provenance: dict | None = None, *, solver, interrupt=None) -> dict:
    """summary.json of a run that has ended (or is running): `solver` (the run's
    `sim.solver.Solver`) gives its counts, `interrupt` (an `Interrupted`) where and when it
    stopped."""
    scene, mesh = sim.scene, sim.mesh
    x = sim.engine.positions()
    arrays = recorder.arrays()
    d = measure.midspan_deflection(mesh, x)
    # the light acts on the state the stages before the first lit one leave
    light_on = light_on_time(scene, reports)
    t_start = light_on if light_on is not None else 0.0
    outcome = measure.snap_outcome(arrays["time"], arrays["mid_deflection"], mesh.thickness, t_start)
    energies = sim.engine.energies()
    volume = mesh.length * mesh.thickness
    # 20 radians of the first mode: the snap's duration, in physical seconds of the light
    window = SNAP_WINDOW_RADIANS / sim.omega1 / sim.mech_per_second
    snaps = find_snaps(arrays, mesh.thickness, light_on, sim.mech_per_second, window, volume)
    first = snaps[0] if outcome["snapped"] and snaps else {}
    work = solver.summary_fields(t_start)
    if light_on is None:
        work["fold_time_after_light_s"] = None
    summary = {
        "name": scene.name, "status": status, "message": message,
        "solver": scene.dynamics.solver,
        **outcome,
        # the same crossing, timed from when the light came on (independent of how long the
        # dark preparation took to meet its steady test); null when the light never came on
        "light_on_s": light_on,
        "snap_time_after_light_s": (outcome["snap_time_s"] - t_start
                                    if outcome["snap_time_s"] is not None and light_on is not None
                                    else None),
        # fold_time_after_light_s (quasi-static: the first fold after light-on; the snap time
        # is the fold plus the transit), newton_steps, newton_iterations, dynamic_steps, quasistatic
        **work,
        "interrupted_at_s": interrupt.time_s if interrupt is not None else None,
        "checkpoint_time_s": interrupt.checkpoint_s if interrupt is not None else None,
        # the first snap's (every snap: `snaps`); the release from rest to rest (sim/snaps.py)
        "energy_release_mJ_cm3": first.get("energy_release_mJ_cm3"),
        **{key: first.get(key) for key in SNAP_FIGURES},
        "snaps": snaps,
        # repeated snapping: complete cycles after the first, their period, half the mid-span's
        # peak-to-peak, which way the snaps run along the strip (sim/cycles.py)
        **find_cycles(snaps, arrays, mesh.thickness),
        "mid_deflection_um": d * 1e6,
        "length_ratio": measure.length_ratio(mesh, x),
        "thickness_ratio": measure.thickness_ratio(mesh, x),
        "energies_J_per_m": energies,
        "energy_density_mJ_cm3": {k: v / volume * 1e-3 for k, v in energies.items()},
        "stages": reports, "steps": sim.steps, "wall_s": wall,
        "time_step_s": sim.dt if np.isfinite(sim.dt) else None,  # null: no explicit step taken
        "time_step_limit_s": sim.stability["dt_limit"],
        "omega1_rad_s": sim.omega1, "mech_seconds_per_second": sim.mech_per_second,
        # how much faster the light's clock runs than the mechanics' (explicit: omega_1 tau / R;
        # quasi-static: 1): the snap's transit, speeds and power are on the mechanics' clock,
        # every other time on the light's
        "light_clock_compression": 1.0 / sim.mech_per_second,
        "mesh": {"rows": mesh.ny, "elements_along": mesh.nx, "nodes": mesh.node_count,
                 "element": "Q9 (9-node quadratic quadrilateral), mean-dilatation bulk"},
        "warnings": sim.warnings,
        "scene": scene.raw, "versions": versions(), "provenance": provenance,
    }
    if scene.strip.boundary == "free":
        k_ref, k_cur = measure.curvature(mesh, x)
        summary["curvature_rad_per_um"] = k_ref * 1e-6
        summary["curvature_per_current_rad_per_um"] = k_cur * 1e-6
    else:
        summary["curvature_rad_per_um"] = None
        summary["curvature_per_current_rad_per_um"] = None
    return summary


def write_results(out_dir: Path, summary: dict, recorder: Recorder) -> None:
    output.write_npz(out_dir / TRAJECTORY_FILE, **with_units(recorder.arrays()))
    output.write_json(out_dir / SUMMARY_FILE, summary)


class LiveOutput:
    """Called after every chunk: the live renderer's latest.png and snapshot frames, and every
    `every_wall_s` seconds a complete trajectory.npz and a summary marked "running", so a long
    run can be watched and a killed run keeps what it made.  `progress`: the terminal display
    (`sim.progress.Progress`), or None; `provenance`: the summary's (default: made here)."""

    def __init__(self, out_dir: Path, scene, wall0: float, every_wall_s: float = 20.0,
                 progress=None, provenance: dict | None = None, *, solver, stop=None,
                 on_sample=None):
        self.out_dir, self.wall0, self.every, self.solver = out_dir, wall0, every_wall_s, solver
        self.on_sample = on_sample  # the caller's own hook: on_sample(sim, recorder)
        self.stop = stop  # the run's interrupts.StopRequest: a signal cuts a live frame short
        self.last = time.perf_counter()
        self.progress = progress
        self.provenance = provenance if provenance is not None else make_provenance()
        self.renderer = None
        if scene.output.render:
            from lcetaichi.io.render import LiveRenderer
            self.renderer = LiveRenderer(out_dir, scene.raw)

    def stage_start(self, sim, k: int, t0_s: float, end_s: float) -> None:
        if self.progress is not None:
            self.progress.stage_start(sim, k, t0_s, end_s)

    def __call__(self, sim, recorder) -> None:
        if self.renderer is not None:
            if self.stop is not None:
                self.stop.abortable(self.renderer, sim, recorder)
            else:
                self.renderer(sim, recorder)
        if self.progress is not None:
            self.progress.chunk(sim, recorder)
        if self.on_sample is not None:
            self.on_sample(sim, recorder)
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.last = now
            summary = summarize(sim, recorder, [], now - self.wall0, status="running",
                                provenance=self.provenance, solver=self.solver)
            write_results(self.out_dir, summary, recorder)

    def finish(self, sim, recorder, render: bool = True) -> None:
        """The display closed and (with render) the renderer's last frame drawn."""
        if self.progress is not None:
            self.progress.close(sim)
        if self.renderer is not None and render:
            self.renderer.finish(sim, recorder)


def run_scene(scene, out_dir, arch: str = "cpu", force: bool = False, quiet: bool = False,
              resume: bool = False, preset: str | None = None,
              command: list[str] | None = None, solver_options=None,
              render_interrupted: bool = False, on_sample=None) -> dict:
    """Run a scene end to end and write summary.json, trajectory.npz and (unless
    output.render = false) frames, latest.png and run.gif into out_dir.  With resume=True,
    continue the run whose checkpoint is in out_dir.  solver_options: the solver's tuning
    (`sim.quasistatic.QuasiStaticOptions`; None: its defaults).  on_sample(sim, recorder):
    called after every trajectory sample (a study's own monitor; it must not change the state).

    A folder holding another scene's run, or a finished run of this scene, is refused unless
    force; what an earlier run left there is removed first (`clear_run_outputs`).  Unless quiet,
    stderr shows the progress (`sim.progress`) and a result line.  preset, command: recorded in
    the summary's "provenance" (the CLI passes its --preset and command line).

    Ctrl-C or SIGTERM (from the main thread) stops the run at the solver's next safe point:
    a checkpoint of the state there, the summary (status "interrupted", interrupted_at_s,
    checkpoint_time_s) and the trajectory are written, no frames unless render_interrupted,
    and `RunInterrupted` is raised.

    Taichi is started for the scene's precision, and restarted when its runtime already holds
    fields (a run before this one in the process): fields built before the call are released."""
    out_dir = Path(out_dir)
    started = datetime.now(timezone.utc)
    state = checkpoint.load(out_dir, scene) if resume else None
    if not resume:
        prepare_out_dir(out_dir, scene, force)
    with catching_signals() as stop:
        return _run(scene, out_dir, arch, quiet, state, preset, command, solver_options,
                    render_interrupted, started, stop, on_sample)


def _run(scene, out_dir: Path, arch: str, quiet: bool, state, preset, command, solver_options,
         render_interrupted: bool, started, stop, on_sample) -> dict:
    wall0 = time.perf_counter()
    progress = None
    if not quiet:
        from lcetaichi.sim.progress import Progress
        progress = Progress(scene)
    # a runtime that holds fields (an earlier run in this process) is restarted: the run's
    # kernels then come from the offline cache instead of compiling afresh (backend.fresh)
    backend.fresh(arch, scene.mesh.float_bits)
    made = make_provenance(preset, command, resumed=state is not None, started=started)
    if progress is not None:
        progress.compiling()
    sim = Simulation(scene, arch=arch)
    recorder = Recorder(sim, scene.output.snapshots)
    loop = StageLoop(sim, recorder, checkpoint_dir=out_dir, stop=stop, options=solver_options)
    live = LiveOutput(out_dir, scene, wall0, progress=progress, provenance=made, solver=loop.solver,
                      stop=stop, on_sample=on_sample)
    loop.on_chunk = live
    if progress is not None and state is not None:
        progress.note(f"{scene.name}: resuming at t = "
                      f"{float(state['time_mech']) / sim.mech_per_second:.4g} s from {out_dir}")
    status, message, reports, interrupt = "completed", None, [], None
    try:
        reports = drive(sim, loop.chunks(state))
    except RunError as err:
        status, message, reports = "failed", str(err), loop.reports
    except KeyboardInterrupt as stop_:  # Interrupted: a signal at a safe point (or at once)
        interrupt = stop_ if isinstance(stop_, Interrupted) else Interrupted(message=str(stop_))
        if interrupt.time_s is None:  # it came between two safe points: no checkpoint of it
            interrupt.time_s, interrupt.checkpoint_s = sim.time, _checkpoint_time(out_dir, sim)
        status, message = "interrupted", str(stop_) or "interrupted by the user (Ctrl-C)"
        reports = loop.reports
        stop.signum = None  # acted on: only a signal from here on stops the writing
    finally:
        stop.armed = True  # a signal while the results are written waits for them
        live.finish(sim, recorder, render=status != "interrupted" or render_interrupted)
    summary = finish_run(sim, recorder, live, reports, time.perf_counter() - wall0, status,
                         message, out_dir, quiet, solver=loop.solver, interrupt=interrupt,
                         render=status != "interrupted" or render_interrupted, stop=stop)
    if status == "failed":
        raise RunError(f"{message} (last good state kept in {out_dir})")
    if interrupt is not None:
        raise RunInterrupted(out_dir, sim.time, interrupt.checkpoint_s, interrupt.signum)
    return summary


def _checkpoint_time(out_dir: Path, sim: Simulation) -> float | None:
    path = out_dir / CHECKPOINT_FILE
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return float(data["time_mech"]) / sim.mech_per_second
    except (OSError, ValueError, KeyError):
        return None


def prepare_out_dir(out_dir: Path, scene, force: bool) -> None:
    """Refuse a folder holding another scene's run, or a finished run of this one (unless
    force); remove what an earlier run left there (its stale checkpoint too)."""
    _check_out_dir(out_dir, scene, force)
    if any((out_dir / name).exists() for name in RUN_MARKERS):  # a run folder, not just any
        clear_run_outputs(out_dir)


def finish_run(sim: Simulation, recorder: Recorder, live: LiveOutput, reports: list[dict],
               wall: float, status: str, message: str | None, out_dir: Path, quiet: bool,
               extra: dict | None = None, *, solver, interrupt=None, render: bool = True,
               stop=None) -> dict:
    """Summarize a run that has ended (any status), write its results and (with render) its
    frames, and return the summary (with `extra` fields added).  stop: the run's
    `interrupts.StopRequest`, disarmed for the frames (a signal stops the drawing at once)."""
    scene = sim.scene
    summary = summarize(sim, recorder, reports, wall, status, message, live.provenance,
                        solver=solver, interrupt=interrupt)
    summary.update(extra or {})
    if live.renderer is not None:
        summary["render_ms_per_frame"] = float(np.mean(live.renderer.ms_per_frame)) if live.renderer.ms_per_frame else None
    write_results(out_dir, summary, recorder)
    if status == "completed":
        checkpoint.remove(out_dir)
    if stop is not None:
        stop.armed = False
        if stop.requested:  # it came while the results were written: they are, stop now
            raise Interrupted(stop.signum, time_s=sim.time)
    if render and scene.output.render and scene.output.frames > 0:
        from lcetaichi.io.render import render_run
        render_run(out_dir, frames=scene.output.frames)
    note = recorder.snapshot_note()
    if note and not quiet:
        print(f"lcetaichi: note: {note}", file=sys.stderr)
    if not quiet and status != "interrupted":  # an interrupted run's line is the caller's
        work = solver.work_text(summary)
        print(f"{scene.name}: {summary['final_state']} (from {summary['initial_state']}), "
              f"snapped={summary['snapped']}, mid-span {summary['mid_deflection_um']:.2f} µm, "
              f"{work} in {summary['wall_s']:.1f} s -> {out_dir}", file=sys.stderr)
    return summary
