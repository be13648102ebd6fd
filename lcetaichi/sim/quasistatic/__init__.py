"""The quasi-static solver: equilibrium between snaps, real-time dynamics at a fold (SPEC section 7).

Clock: physical throughout (`Simulation.mech_per_second` = 1, so R = omega_1 tau, no scaling).

A stage is followed in accepted steps of physical time (`path`).  A fold (`fold`): steps keep
failing as dt shrinks to the least step while the lowest eigenvalue lambda has fallen to a
small fraction of its value at the stage start, or the lambda^2 line of the last two
equilibria reaches zero within a radian of the first mode.  The fold time is where that line
reaches zero.  The snap (`snap`) then runs in real time until the strip settles close by, and
the stepping goes on from there.  A Newton failure with lambda far from zero is no proof of a
fold: the dynamics decides (the strip snaps, or settles back and the snap is struck off), and
after options.max_probes such failures in a stage the run stops with that diagnosis.

The tuning is `QuasiStaticOptions` (`options`), passed as a parameter.
"""

from __future__ import annotations

import numpy as np

from lcetaichi.errors import RunError
from lcetaichi.fe import measure
from lcetaichi.fe.equilibrium import Equilibrium
from lcetaichi.sim.chunks import compile_chunk
from lcetaichi.sim.quasistatic.fold import at_fold, fold_time, fold_within_window
from lcetaichi.sim.quasistatic.options import QuasiStaticOptions
from lcetaichi.sim.quasistatic.path import PathState, settle, try_step
from lcetaichi.sim.quasistatic.snap import Snap
from lcetaichi.sim.solver import Advance, Solver, StageRun

__all__ = ["QuasiStaticSolver", "QuasiStaticOptions", "PathState", "fold_time", "at_fold"]


class QuasiStaticSolver(Solver):
    """The quasi-static path of one strip, one accepted step or one snap step per `advance`."""

    name = "quasistatic"

    def __init__(self, sim, recorder, options: QuasiStaticOptions | None = None,
                 equilibrium: Equilibrium | None = None):
        """equilibrium: the strip's Newton solver (default: `fe.equilibrium.Equilibrium` at
        options.newton_tol; a study may pass its own)."""
        self.sim, self.recorder = sim, recorder
        self.options = options = options if options is not None else QuasiStaticOptions()
        self.eq = equilibrium if equilibrium is not None else Equilibrium(
            sim.engine, sim.scene.strip.boundary, sim.stress_scale, tol=options.newton_tol)
        self.path = PathState(options.first_step_tau * sim.scene.light.cis_lifetime)
        self.x = None  # the last equilibrium (positions)
        self.snap: Snap | None = None  # the snap in progress, if any

    def compile(self) -> None:
        if self.sim.scene.dynamics.snap_integrator == "explicit":  # its snaps are leapfrog chunks
            compile_chunk(self.sim)

    def start_run(self, recorder) -> None:
        recorder.sample(0, self.sim.engine.chunk_report(), force_snapshot=True)  # the laid shape

    def start_stage(self, run: StageRun) -> None:
        sim, path, opts = self.sim, self.path, self.options
        self.x = settle(sim, self.eq, path, self.recorder, run.index, run.index == 0, opts)
        path.window_off, path.probes = False, 0
        path.dt = (min(path.dt, opts.first_step_tau * sim.scene.light.cis_lifetime)
                   if run.stage.cis_fraction is None else getattr(run.driver, "ramp", path.dt) / 20.0)
        path.omega2_ref = path.omega2

    def advance(self, run: StageRun):
        if self.snap is not None:
            found = yield from self.snap.step(run)
            if found is not None:
                self._end_snap(found)
            return Advance.GOING
        sim, path, opts = self.sim, self.path, self.options
        if not sim.time_mech < run.end * (1 - 1e-12):
            return Advance.END
        if run.stage.duration is None and run.driver.steady():
            return Advance.STEADY
        dt = min(path.dt, run.end - sim.time_mech)
        step = try_step(sim, self.eq, path, run.driver, run.t0, dt, self.x, opts)
        if step is None:
            path.rejected += 1
            if dt > opts.min_step_s:
                path.dt = 0.25 * dt
                return Advance.GOING
            if not at_fold(sim, path, opts):
                self._branch_ends(dt)
            self._begin_snap(run)
            return Advance.GOING
        self.x = step
        self.recorder.sample(run.index, sim.engine.chunk_report())
        self.recorder.stability(run.index, path.omega2)
        run.after_sample(sim, self.recorder)
        if fold_within_window(sim, path, opts):
            self._begin_snap(run)  # the fold is within the window: the dynamics takes it from here
        return Advance.GOING

    def _branch_ends(self, dt: float) -> None:
        """No equilibrium within the least step, away from a fold of the tracked mode."""
        sim, path = self.sim, self.path
        if path.unstable is not None or path.jumped:
            # the branch turns unstable although the tracked lowest mode is far from zero
            # (another mode has crossed: a bifurcation, e.g. the loss of the mirror symmetry;
            # the snap starts along that mode), or Newton lands on an equilibrium far away (the
            # basin has shrunk to nothing: at wide apertures and high intensity the lowest
            # mode's energy turns cubic within ~40 nm).  Either way the dynamics takes over
            # (and hands back if the strip settles close by)
            if path.unstable is not None:
                path.mode = self.eq.lowest_modes(path.unstable, 1)[1][:, 0]
            path.omega2_prev, path.unstable, path.jumped = np.nan, None, False
            return
        # the strip is stable (no mode near zero): Newton's failure is no proof of a fold, so
        # the dynamics decides - the strip snaps, or settles close by and the steps go on (a
        # snap that went nowhere is struck off).  Aperture 542 um / 96.8 mW/cm^2 at rows 3
        # ends so.
        path.probes += 1
        if path.probes > self.options.max_probes:
            raise RunError(
                f"quasi-static: no equilibrium at t = {sim.time + dt:.6g} s although the strip is "
                f"still stable (lowest eigenvalue {path.omega2:.4g} 1/s^2, "
                f"{path.omega2 / path.omega2_ref:.3g} of the stage's first), and the dynamics "
                f"settled back {self.options.max_probes} times: {path.reason}; try "
                f"dynamics.solver = \"explicit\"")

    def _begin_snap(self, run: StageRun) -> None:
        """Record the fold and start the snap from the last equilibrium."""
        self.path.folds.append(fold_time(self.sim, self.path))
        self.path.fold_stages.append(run.index)
        self.snap = Snap.begin(self.sim, self.eq, self.path, self.recorder, self.options, self.x)

    def _end_snap(self, found: np.ndarray) -> None:
        """The strip has settled at `found`: the steps restart from it.  A snap that settled
        within jump_fraction h0 of where it started was no fold (lambda fell towards zero and
        levelled off): its time is struck off, and for the rest of the stage only failing
        steps, not the lambda^2 window, hand over to the dynamics."""
        path, opts = self.path, self.options
        if measure.largest_move(found - self.snap.start) < opts.jump_fraction * self.sim.mesh.thickness:
            path.folds.pop()
            path.fold_stages.pop()
            path.window_off = True
        path.dt = opts.first_step_tau * self.sim.scene.light.cis_lifetime
        self.x, self.snap = found, None

    # ---- what the loop reports ---------------------------------------------------------------
    def stage_fields(self) -> dict:
        return {"lowest_eigenvalue_per_s2": float(self.path.omega2)}

    def summary_fields(self, light_on_s: float) -> dict:
        stats = self.path.stats()
        folds = [t for t in stats["fold_times_s"] if t >= light_on_s]
        return {
            # the first fold after light-on (the snap time is the fold plus the transit)
            "fold_time_after_light_s": folds[0] - light_on_s if folds else None,
            "newton_steps": stats["newton_steps"], "newton_iterations": stats["newton_iterations"],
            "dynamic_steps": stats["dynamic_steps"], "quasistatic": stats,
        }

    def work_text(self, summary: dict) -> str:
        return (f"{summary['newton_steps']} quasi-static steps ({summary['newton_iterations']} "
                f"Newton iterations) and {summary['dynamic_steps']} snap steps")

    def steps(self) -> int:
        return int(self.path.newton_steps + self.path.dynamic_steps)

    # ---- checkpoints --------------------------------------------------------------------------
    def get_state(self) -> dict:
        state = {"path_" + k: v for k, v in self.path.get_state().items()}
        if self.snap is not None:
            state.update({"snap_" + k: v for k, v in self.snap.get_state().items()})
        return state

    def set_state(self, state: dict, run: StageRun) -> None:
        eng = self.sim.engine
        self.path.set_state({k[5:]: v for k, v in state.items() if k.startswith("path_")})
        snap = {k[5:]: v for k, v in state.items() if k.startswith("snap_")}
        self.snap = (Snap.from_state(self.sim, self.eq, self.path, self.recorder, self.options, snap)
                     if snap else None)
        self.x = self.snap.start if self.snap is not None else eng.positions()
        kept, cis = state["path_factor_x"], state["path_factor_cis"]
        self.path.factor = self.eq.factor(kept if kept.size else self.x, cis if cis.size else eng.cis())
