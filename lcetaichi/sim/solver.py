"""The seam between the one stage loop (`sim.stages`) and a solver: what a solver is asked to do.

The stage loop owns everything that is the same for every solver: the cis driver of each
stage, a resumed stage, the progress display, the checkpoint cadence, interrupts and the stage
report.  A solver only advances the strip: `advance` takes it from one safe point to the next
(an explicit chunk, a quasi-static step, one step of a snap), and says when the stage has ended.
Between two calls the loop may write a checkpoint or stop the run: everything the solver needs
to go on from there is in `get_state`, so a run resumed from any safe point continues bit for bit.

A new solver: a class with this interface in its own module (as `sim.explicit`,
`sim.quasistatic`), its name in `stages.SOLVERS`, and its clock in `clock_of`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

# What `Solver.advance` says of the stage after a unit of work.
class Advance(Enum):
    GOING = "going"  # a safe point: call advance again
    STEADY = "steady"  # a "steady" stage met its steady test
    END = "end"  # the stage's end time is reached


@dataclass
class StageRun:
    """One stage as a solver sees it: its index, the scene's stage, its cis driver, its start
    and end on the mechanical clock, and `sampled`, which the solver calls after each
    trajectory sample it records (the live display and outputs)."""

    index: int
    stage: object
    driver: object
    t0: float
    end: float
    sampled: object = None
    steps0: int = 0  # Simulation.steps at the stage start (the stage report counts from there)
    started: bool = True  # False: the loop stands just before the stage (no driver yet)

    def after_sample(self, sim, recorder) -> None:
        if self.sampled is not None:
            self.sampled(sim, recorder)


class Solver:
    """The interface of a solver (a base class: the defaults do nothing).

    `compile()`: launch, once and changing nothing, the kernels its steps use that the
        Simulation's build has not (before the stages, fresh or resumed: a kernel's first
        launch is Taichi translating it, one call no signal can cut short).
    `start_run(recorder)`: a fresh run's first record (the laid state).
    `start_stage(run)`: a fresh stage (not resumed), before its end is computed.
    `advance(run)`: a generator that yields (steps, dt) wherever the engine must advance this
        strip (a batch advances many strips' requests in one launch) and returns an `Advance`.
    `stage_fields()`: what the stage report adds for this solver.
    `summary_fields(light_on_s)`: the solver's counts for summary.json.
    `work_text(summary)`: the result line's account of the work done.
    `steps()`: a count of the solver's work, for the checkpoint cadence (output.checkpoint_steps).
    `get_state()` / `set_state(state, run)`: arrays and scalars a checkpoint keeps."""

    name = "solver"

    def compile(self) -> None:
        pass

    def start_run(self, recorder) -> None:
        pass

    def start_stage(self, run: StageRun) -> None:
        pass

    def advance(self, run: StageRun):
        raise NotImplementedError
        yield  # a generator  # noqa: unreachable

    def stage_fields(self) -> dict:
        return {}

    def summary_fields(self, light_on_s: float) -> dict:
        return {}

    def work_text(self, summary: dict) -> str:
        return ""

    def steps(self) -> int:
        return 0

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict, run: StageRun) -> None:
        pass


@dataclass(frozen=True)
class Clock:
    """What a solver asks of the Simulation's clocks.  physical: the mechanics runs on the
    physical clock (no time scaling; else one physical second is R / (omega_1 tau) mechanical
    seconds); explicit_steps: it takes explicit time steps (the stability limit is measured)."""

    physical: bool
    explicit_steps: bool


def clock_of(dynamics) -> Clock:
    """The clock of a scene's solver (dynamics.solver, and the quasi-static snap integrator)."""
    if dynamics.solver == "quasistatic":
        return Clock(physical=True, explicit_steps=dynamics.snap_integrator == "explicit")
    return Clock(physical=False, explicit_steps=True)
