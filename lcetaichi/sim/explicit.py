"""The explicit solver: leapfrog dynamics on the compressed clock, one chunk per `advance`.

A chunk (`chunks.chunk`): the driver's light pass and isomerization, `record_steps` mechanical
steps in one launch, the clocks bumped, one chunk report (trajectory sample, steady test,
blow-up check).  After a blow-up the chunk is retried from the last good state with half the
step, or the run stops with the diagnosis.  The stability limit is measured again as the strip
deforms.
"""

from __future__ import annotations

from lcetaichi.sim.chunks import chunk, compile_chunk
from lcetaichi.sim.solver import Advance, Solver, StageRun

# The stability limit is measured again whenever the shortest node spacing has shrunk by this
# since the last measurement (and every simulation.RESTEP_RADIANS of the first mode).
RESTEP_SHRINK = 0.03


class ExplicitSolver(Solver):
    """The explicit leapfrog of one strip (its Engine, or its strip of a batched Engine)."""

    name = "explicit"

    def __init__(self, sim, recorder, options=None):
        if options is not None:
            raise ValueError("the explicit solver takes no options (its knobs are scene keys)")
        self.sim, self.recorder = sim, recorder

    def compile(self) -> None:
        compile_chunk(self.sim)

    def start_run(self, recorder) -> None:
        eng = self.sim.engine
        initial = eng.chunk_report()
        eng.raise_status(initial["status"])  # a flag raised while laying the state: the first chunk acts on it
        recorder.sample(0, initial, force_snapshot=True)

    def start_stage(self, run: StageRun) -> None:
        if run.index > 0:
            self.sim.update_time_step()

    def advance(self, run: StageRun):
        sim, recorder, k = self.sim, self.recorder, run.index
        if not sim.time_mech < run.end - 0.5 * sim.dt:
            return Advance.END
        n = min(sim.record_steps, max(1, int(round((run.end - sim.time_mech) / sim.dt))))
        rep = yield from chunk(sim, n, lambda: run.driver.before_chunk(sim.time_mech - run.t0, n * sim.dt),
                               retry=True, on_fail=lambda: recorder.snapshot(k))
        if rep is None:  # blew up, retried with a smaller step
            return Advance.GOING
        recorder.sample(k, rep)
        run.after_sample(sim, recorder)
        if (run.stage.duration is None and run.driver.steady()
                and sim.mechanically_steady(rep["energy_kinetic"], rep["max_free_force"] / sim.stress_scale)):
            return Advance.STEADY
        if (sim.chunks % sim.restep_chunks == 0
                or rep["min_spacing"] < (1.0 - RESTEP_SHRINK) * sim.spacing_at_measure):
            sim.update_time_step()
        return Advance.GOING

    def summary_fields(self, light_on_s: float) -> dict:
        return {"fold_time_after_light_s": None, "newton_steps": 0, "newton_iterations": 0,
                "dynamic_steps": self.sim.steps, "quasistatic": None}

    def work_text(self, summary: dict) -> str:
        return f"{self.sim.steps} steps"

    def steps(self) -> int:
        return int(self.sim.steps)
