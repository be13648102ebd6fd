"""One chunk of explicit dynamics, the loop that drives chunk generators, and a stage's end.

A chunk: the cis update (one light pass, or a step of a ramp), `record_steps` mechanical steps,
the clocks bumped, one chunk report (trajectory sample, steady test, blow-up check).  `chunk`
is that step for every loop that runs dynamics: the stages (`sim.stages`), the held-cis
relaxation and the snaps of the quasi-static solver (`sim.quasistatic`).
"""

from __future__ import annotations

import time
import warnings

from lcetaichi.fe import measure
from lcetaichi.errors import RunError
from lcetaichi.sim.simulation import Simulation, diagnose

# A "steady" dark stage (or a relaxation) with no cap gives up after this many radians of the
# first mode.
DEFAULT_STEADY_RADIANS = 400.0


def drive(sim: Simulation, chunks):
    """Run a chunk generator on the strip's own engine; returns what the generator returns."""
    try:
        while True:
            n, dt = next(chunks)
            sim.engine.advance(n, dt)
    except StopIteration as done:
        return done.value


def compile_chunk(sim: Simulation) -> None:
    """Launch a chunk's kernels once, changing nothing (`Solver.compile`): the leapfrog with no
    step (it adds 0.0 to the dissipated energy) and the good-state copy (each chunk keeps its
    own)."""
    sim.engine.advance(0, 0.0)
    sim.engine.mark_good()


def chunk(sim: Simulation, n: int, before=None, retry: bool = False, on_fail=None):
    """One chunk of n steps, as a generator: yields (n, dt) once, returns the chunk report.

    Marks the state good, calls `before()` (the cis update), yields where the strip must
    advance, bumps the clocks (time_mech, steps, chunks) and takes the report.  After a
    blow-up the strip is back at the good state; then, with `retry` and a time step at or
    below the measured limit, the step is halved and None returned (run the chunk again);
    otherwise `on_fail()` is called and RunError raised with the diagnosis."""
    eng = sim.engine
    eng.mark_good()  # before the light pass, so a retry redoes it from the same cis
    t_good = sim.time_mech
    if before is not None:
        before()
    yield n, sim.dt
    sim.time_mech += n * sim.dt
    sim.steps += n
    sim.chunks += 1
    rep = eng.chunk_report()
    status = rep["status"]
    if not status:
        return rep
    eng.rewind()
    sim.time_mech = t_good
    if retry and sim.scene.mesh.dt_factor <= 1.0 and sim.dt_scale > 0.2:
        # at or below the measured limit a blow-up means the state stiffened within the chunk:
        # retry it from the last good state with half the step
        sim.dt_scale *= 0.5
        sim.update_time_step()
        msg = (f"blow-up at t = {sim.time:.4g} s with mesh.dt_factor = "
               f"{sim.scene.mesh.dt_factor:g}: retried from the last good state with the "
               f"time step halved (x{sim.dt_scale:g})")
        sim.warnings.append(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
        return None
    if on_fail is not None:
        on_fail()
    raise RunError(diagnose(status, sim))


def stage_end(sim: Simulation, stage, driver, t0: float) -> float:
    """The mechanical time at which a stage that started at t0 ends: its duration, or for a
    "steady" stage the scene's max_steady_s or the driver's default cap."""
    if stage.duration is not None:
        return t0 + stage.duration * sim.mech_per_second
    scene = sim.scene
    cap = (scene.dynamics.max_steady * sim.mech_per_second if scene.dynamics.max_steady
           else driver.default_cap(DEFAULT_STEADY_RADIANS / sim.omega1))
    return t0 + cap


def stage_report(sim: Simulation, k: int, stage, reached: bool, wall0: float, steps0: int) -> dict:
    """What summary.json's "stages" says of stage k that has just ended."""
    x = sim.engine.positions()
    d = measure.midspan_deflection(sim.mesh, x)
    return {
        "index": k, "end_time_s": sim.time, "steady": reached if stage.duration is None else None,
        "mid_deflection_um": d * 1e6, "state": measure.classify_state(d, sim.mesh.thickness),
        "residual": sim.residual(),
        "wall_s": time.perf_counter() - wall0, "steps": sim.steps - steps0,
    }
