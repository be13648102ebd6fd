"""The one stage loop: a scene's stages run by its solver, with resume, progress, checkpoints,
interrupts and the stage report; and the mechanics relaxed under a held cis field
(`relax_mechanics`, the steady solver's step, `sim.steady`).

`StageLoop.chunks` is a generator that yields (steps, dt) wherever the engine must advance this
strip: `run_stages` (and `chunks.drive`) advances a strip on its own engine, a batch
(`batch.run_batch`) advances many strips' requests in the same launches.  The solver
(`sim.solver.Solver`: `sim.explicit`, `sim.quasistatic`) is picked here, from dynamics.solver,
and nowhere else.
"""

from __future__ import annotations

import time
from pathlib import Path

from lcetaichi.sim import checkpoint
from lcetaichi.sim.chunks import DEFAULT_STEADY_RADIANS, chunk, drive, stage_end, stage_report
from lcetaichi.sim.drivers import CIS_RAMP_RADIANS, compile_light, make_driver, ramped_cis
from lcetaichi.sim.explicit import ExplicitSolver
from lcetaichi.sim.interrupts import Interrupted
from lcetaichi.sim.quasistatic import QuasiStaticSolver
from lcetaichi.sim.recorder import Recorder
from lcetaichi.sim.simulation import Simulation
from lcetaichi.sim.solver import Advance, Solver, StageRun

SOLVERS: dict[str, type[Solver]] = {"explicit": ExplicitSolver, "quasistatic": QuasiStaticSolver}


def make_solver(sim: Simulation, recorder: Recorder, options=None) -> Solver:
    """The scene's solver (dynamics.solver); `options`: its tuning (e.g. QuasiStaticOptions)."""
    return SOLVERS[sim.scene.dynamics.solver](sim, recorder, options)


# ---- the stages ---------------------------------------------------------------------------
def run_stages(sim: Simulation, recorder: Recorder, on_chunk=None, resume: dict | None = None,
               checkpoint_dir: Path | None = None, options=None) -> list[dict]:
    """Run every stage of the scene (from a checkpoint's state when `resume` is given);
    returns one report per stage.  Raises RunError on a blow-up, after restoring the last good
    state.  With `checkpoint_dir`, writes checkpoints there (output.checkpoint_steps)."""
    loop = StageLoop(sim, recorder, on_chunk, checkpoint_dir, options=options)
    return drive(sim, loop.chunks(resume))


class StageLoop:
    """Every stage of one strip's scene, run by its solver.  on_chunk(sim, recorder): called
    after every trajectory sample (the live outputs; its `stage_start(sim, k, t0_s, end_s)`, if
    it has one, once a stage); checkpoint_dir: where checkpoints go (None: none); stop: a
    `interrupts.StopRequest` acted on between two units of the solver's work; options: the
    solver's tuning; solver: one built by the caller (default: `make_solver`)."""

    def __init__(self, sim: Simulation, recorder: Recorder, on_chunk=None,
                 checkpoint_dir: Path | None = None, stop=None, options=None,
                 solver: Solver | None = None):
        self.sim, self.recorder, self.on_chunk, self.stop = sim, recorder, on_chunk, stop
        self.solver = solver if solver is not None else make_solver(sim, recorder, options)
        self.checkpoints = Checkpoints(sim, recorder, checkpoint_dir)
        self.reports: list[dict] = []

    def chunks(self, resume: dict | None = None):
        """The stages as a generator (yields (steps, dt), returns the stage reports)."""
        sim = self.sim
        compile_light(sim)  # the kernels before the stages: a stop never waits for a compile
        self.solver.compile()
        if resume is None:
            first = 0
            self.solver.start_run(self.recorder)
        else:
            first, self.reports = int(resume["stage_index"]), list(resume["meta"]["reports"])
        if self.stop is not None:
            self.stop.armed = True
        try:
            for k in range(first, len(sim.scene.stages)):
                if not (resume is not None and k == first):  # between two stages: a safe point
                    self._safe_point(StageRun(k, sim.scene.stages[k], None, sim.time_mech,
                                              float("nan"), steps0=sim.steps, started=False))
                self.reports.append((yield from self._stage(k, resume if k == first else None)))
        finally:
            if self.stop is not None:
                self.stop.armed = False
        return self.reports

    def _stage(self, k: int, resume: dict | None):
        """Stage k, unit by unit of the solver's work; returns its report."""
        sim, solver = self.sim, self.solver
        stage = sim.scene.stages[k]
        driver = make_driver(sim, stage)
        run = StageRun(k, stage, driver, sim.time_mech, float("nan"), self.on_chunk, sim.steps)
        if resume is not None:
            checkpoint.restore(sim, self.recorder, resume)
            solver.set_state(checkpoint.solver_state(resume), run)
        if resume is not None and bool(resume["stage_started"]):
            driver.set_state(checkpoint.driver_state(resume))
            run.t0, run.steps0 = float(resume["stage_t0"]), int(resume["stage_steps0"])
        else:  # a fresh stage (or one the checkpoint was taken just before)
            run.t0, run.steps0 = sim.time_mech, sim.steps
            solver.start_stage(run)
        run.end = stage_end(sim, stage, driver, run.t0)
        if hasattr(self.on_chunk, "stage_start"):  # a progress display: the stage's clock
            self.on_chunk.stage_start(sim, k, run.t0 / sim.mech_per_second, run.end / sim.mech_per_second)
        wall0 = time.perf_counter()  # (a resumed stage's wall time counts from the resume)
        while (outcome := (yield from solver.advance(run))) is Advance.GOING:
            self._safe_point(run)
        self.recorder.snapshot(k)
        return {**stage_report(sim, k, stage, outcome is Advance.STEADY, wall0, run.steps0),
                **solver.stage_fields()}

    def _safe_point(self, run: StageRun) -> None:
        """Between two units of work: stop here if a signal came (a checkpoint of this very
        state first), or write the checkpoint that is due."""
        if self.stop is not None and self.stop.requested:
            saved = self.checkpoints.save(run, self.reports, self.solver)
            raise Interrupted(self.stop.signum, time_s=self.sim.time,
                              checkpoint_s=self.sim.time if saved else None)
        if self.checkpoints.due(self.solver):
            self.checkpoints.save(run, self.reports, self.solver)


class Checkpoints:
    """When a checkpoint is written (the one rule for every solver): every
    output.checkpoint_steps of the solver's steps or output.checkpoint_wall_s of wall time,
    whichever comes first, and at an interrupt; never with checkpoint_steps = 0 or no folder."""

    def __init__(self, sim: Simulation, recorder: Recorder, out_dir: Path | None):
        self.sim, self.recorder, self.out_dir = sim, recorder, out_dir
        output = sim.scene.output
        self.every, self.wall_s = output.checkpoint_steps, output.checkpoint_wall_s
        self.steps_at = None  # the solver's steps at the last checkpoint (None: not yet counted)
        self.wall_at = time.perf_counter()

    @property
    def enabled(self) -> bool:
        return self.out_dir is not None and self.every > 0

    def due(self, solver: Solver) -> bool:
        if not self.enabled:
            return False
        steps = solver.steps()
        if self.steps_at is None:
            self.steps_at = steps
        return (steps - self.steps_at >= self.every
                or (self.wall_s > 0 and time.perf_counter() - self.wall_at >= self.wall_s))

    def save(self, run: StageRun, reports: list, solver: Solver) -> bool:
        """Write one now (if checkpoints are on); whether one was written."""
        if not self.enabled:
            return False
        checkpoint.save(self.out_dir, self.sim, self.recorder, run, reports, solver)
        self.steps_at, self.wall_at = solver.steps(), time.perf_counter()
        return True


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
