"""The chunk loop of the explicit solver: a scene's stages run chunk by chunk (`chunks.chunk`),
and the mechanics relaxed under a held cis field (`relax_mechanics`, the steady solver's step,
`sim.steady`).  A scene with dynamics.solver = "quasistatic" runs `sim.quasistatic` instead.

The loops are generators that yield (steps, dt) where the engine must advance this strip:
`drive` advances a strip on its own engine, a batch (`batch.run_batch`) advances many strips'
requests in the same launches.
"""

from __future__ import annotations

import time
from pathlib import Path

from lcetaichi.sim import checkpoint, quasistatic
from lcetaichi.sim.chunks import DEFAULT_STEADY_RADIANS, chunk, drive, stage_end, stage_report
from lcetaichi.sim.drivers import CIS_RAMP_RADIANS, make_driver, ramped_cis
from lcetaichi.sim.recorder import Recorder
from lcetaichi.sim.simulation import Simulation

# The stability limit is measured again whenever the shortest node spacing has shrunk by this
# since the last measurement (and every simulation.RESTEP_RADIANS of the first mode).
RESTEP_SHRINK = 0.03


# ---- the stages ---------------------------------------------------------------------------
def run_stages(sim: Simulation, recorder: Recorder, on_chunk=None, resume: dict | None = None,
               checkpoint_dir: Path | None = None) -> list[dict]:
    """Run every stage of the scene (from a checkpoint's state when `resume` is given);
    returns one report per stage.  Raises RunError on a blow-up, after restoring the last good
    state.  With `checkpoint_dir`, writes a checkpoint every output.checkpoint_steps steps."""
    return drive(sim, stage_chunks(sim, recorder, on_chunk, resume, checkpoint_dir))


def stage_chunks(sim: Simulation, recorder: Recorder, on_chunk=None, resume: dict | None = None,
                 checkpoint_dir: Path | None = None):
    """`run_stages` as a generator: it yields (steps, dt) where the engine must advance this
    strip, and returns the stage reports."""
    if sim.quasistatic:
        return (yield from quasistatic.stage_chunks(sim, recorder, on_chunk, resume, checkpoint_dir))
    eng = sim.engine
    if resume is None:
        first, reports = 0, []
        initial = eng.chunk_report()
        eng.raise_status(initial["status"])  # a flag raised while laying the state: the first chunk acts on it
        recorder.sample(0, initial, force_snapshot=True)
    else:
        first, reports = int(resume["stage_index"]), list(resume["meta"]["reports"])
    saver = _Checkpoints(sim, checkpoint_dir)
    for k in range(first, len(sim.scene.stages)):
        state = resume if k == first else None
        reports.append((yield from _stage_chunks(sim, recorder, k, reports, on_chunk, state, saver)))
    return reports


class _Checkpoints:
    """Writes a checkpoint into `out_dir` (if any) every output.checkpoint_steps steps."""

    def __init__(self, sim: Simulation, out_dir: Path | None):
        self.out_dir, self.every = out_dir, sim.scene.output.checkpoint_steps
        self.next = (sim.steps // self.every + 1) * self.every if self.every else None

    def after_chunk(self, sim, recorder, stage: int, t0: float, reports: list, driver) -> None:
        if self.out_dir is not None and self.next is not None and sim.steps >= self.next:
            checkpoint.save(self.out_dir, sim, recorder, stage, t0, reports, driver)
            self.next = (sim.steps // self.every + 1) * self.every


def _stage_chunks(sim: Simulation, recorder: Recorder, k: int, reports: list, on_chunk,
                  resume: dict | None, saver: _Checkpoints):
    """Stage k, chunk by chunk (a generator, as stage_chunks); returns its report."""
    stage = sim.scene.stages[k]
    driver = make_driver(sim, stage)
    t0 = sim.time_mech
    if resume is not None:
        checkpoint.restore(sim, recorder, resume)
        driver.set_state(checkpoint.driver_state(resume))
        t0 = float(resume["stage_t0"])
    elif k > 0:
        sim.update_time_step()
    end = stage_end(sim, stage, driver, t0)
    if hasattr(on_chunk, "stage_start"):  # a progress display: the stage's clock, once a stage
        on_chunk.stage_start(sim, k, t0 / sim.mech_per_second, end / sim.mech_per_second)
    wall_stage, steps_stage = time.perf_counter(), sim.steps
    reached = False
    while sim.time_mech < end - 0.5 * sim.dt:
        n = min(sim.record_steps, max(1, int(round((end - sim.time_mech) / sim.dt))))
        rep = yield from chunk(sim, n, lambda: driver.before_chunk(sim.time_mech - t0, n * sim.dt),
                               retry=True, on_fail=lambda: recorder.snapshot(k))
        if rep is None:  # blew up, retried with a smaller step
            continue
        recorder.sample(k, rep)
        if on_chunk is not None:
            on_chunk(sim, recorder)
        if (stage.duration is None and driver.steady()
                and sim.mechanically_steady(rep["energy_kinetic"], rep["max_free_force"] / sim.stress_scale)):
            reached = True
            break
        if (sim.chunks % sim.restep_chunks == 0
                or rep["min_spacing"] < (1.0 - RESTEP_SHRINK) * sim.spacing_at_measure):
            sim.update_time_step()
        saver.after_chunk(sim, recorder, k, t0, reports, driver)
    recorder.snapshot(k)
    return stage_report(sim, k, stage, reached, wall_stage, steps_stage)


# ---- the held-cis relaxation ----------------------------------------------------------------
def relax_mechanics(sim: Simulation, cap: float | None = None, cis_from=None, cis_to=None,
                    ramp: float | None = None) -> tuple[int, bool]:
    """Advance the mechanics with the cis field held until mechanically steady (the stages'
    criterion) or `cap` mechanical seconds.  With cis_from/cis_to (numpy, per node) the field
    goes linearly from one to the other over the first `ramp` mechanical seconds (default
    CIS_RAMP_RADIANS / omega_1).  Returns (steps, steady).  Raises RunError on a blow-up."""
    return drive(sim, relax_chunks(sim, cap, cis_from, cis_to, ramp))


def relax_chunks(sim: Simulation, cap: float | None = None, cis_from=None, cis_to=None,
                 ramp: float | None = None):
    """`relax_mechanics` as a generator (yields (steps, dt), returns (steps, steady))."""
    eng = sim.engine
    cap = DEFAULT_STEADY_RADIANS / sim.omega1 if cap is None else cap
    ramping = cis_from is not None and cis_to is not None
    ramp = CIS_RAMP_RADIANS / sim.omega1 if ramp is None else ramp
    t, steps = 0.0, 0
    if ramping:
        eng.set_cis(cis_from)
    eng.compute_forces()
    while t < cap:
        n = sim.record_steps
        if ramping:  # the chunk holds the ramp's field at its middle
            cis, f = ramped_cis(cis_from, cis_to, t + 0.5 * n * sim.dt, ramp)
            eng.set_cis(cis)
            eng.compute_forces()
            ramping = f < 1.0
        rep = yield from chunk(sim, n)
        steps += n
        t += n * sim.dt
        if not ramping and sim.mechanically_steady(rep["energy_kinetic"], rep["max_free_force"] / sim.stress_scale):
            return steps, True
    return steps, False
