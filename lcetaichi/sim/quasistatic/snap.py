"""The snap: real-time dynamics from the fold until the strip settles on a stable equilibrium.

It starts from the last stable state nudged along the critical mode (in the direction the path
was drifting), at the physical clock, with the scene's mass-proportional damping and the light
still acting in real time.  dynamics.snap_integrator picks generalized-alpha on the tangent
(`fe.implicit`) or the explicit engine (`chunks.chunk`).  Once the strip has slowed down,
Newton from where it is must land on a stable equilibrium close by: the quasi-static stepping
goes on from there.

A `Snap` advances one step at a time (`step`), and all it carries between steps is in
`get_state`: a run interrupted mid-snap resumes bit for bit.
"""

from __future__ import annotations

import numpy as np

from lcetaichi.errors import RunError
from lcetaichi.fe import measure
from lcetaichi.fe.implicit import AlphaState, GeneralizedAlpha
from lcetaichi.sim.chunks import chunk
from lcetaichi.sim.quasistatic.path import accept
from lcetaichi.sim.quasistatic.options import QuasiStaticOptions


class SettleWatch:
    """Ends a snap: once the kinetic energy has fallen below settle_kinetic of its peak, or
    below the steady test's (and at least snap_min_radians after the fold), every
    settle_check_radians, Newton from where the strip is must land on a stable equilibrium
    close by."""

    keys = ("t_start", "peak", "cap", "next_check")

    def __init__(self, sim, eq, path, recorder, options: QuasiStaticOptions):
        self.sim, self.eq, self.path, self.recorder, self.options = sim, eq, path, recorder, options
        self.t_start, self.peak = sim.time_mech, 0.0
        self.cap = sim.time_mech + options.snap_max_radians / sim.omega1
        self.next_check = sim.time_mech + options.snap_min_radians / sim.omega1

    def __call__(self, kinetic: float, k: int):
        """The equilibrium (positions) when settled, else None (the engine left as it was)."""
        sim, eq, path, eng, opts = self.sim, self.eq, self.path, self.sim.engine, self.options
        self.peak = max(self.peak, kinetic)
        # slow: as still as the explicit solver's steady test asks (a strip that only creeps
        # after a weak fold never falls to settle_kinetic of its small peak)
        slow = sim.kinetic_ratio(kinetic) < sim.scene.dynamics.steady_tolerance ** 2
        if sim.time_mech < self.next_check or (kinetic > opts.settle_kinetic * self.peak and not slow):
            return None
        self.next_check = sim.time_mech + opts.settle_check_radians / sim.omega1
        here, moving, cis = eng.positions(), eng.velocities(), eng.cis()
        result, _ = eq.solve(here, cis)
        if result.converged and measure.largest_move(result.x - here) < opts.jump_fraction * sim.mesh.thickness:
            saved = path.stability()
            accept(path, eq, result, cis, sim.time, first_of_stage=True)
            if not path.factor.negative:
                eng.set_positions(result.x)  # at rest: statics again
                path.x_prev, path.dt_prev, path.omega2_prev = np.zeros(0), 0.0, np.nan
                path.omega2_ref = (max(path.omega2_ref, path.omega2) if np.isfinite(path.omega2_ref)
                                   else path.omega2)
                self.recorder.sample(k, eng.chunk_report())
                self.recorder.stability(k, path.omega2)
                return result.x
            path.restore_stability(saved)
        eng.set_positions(here, moving)  # not settled yet: back to the dynamics as it was
        return None

    def running(self) -> bool:
        return self.sim.time_mech < self.cap


class Snap:
    """One snap in progress: `begin` it at the fold, then `step` until it returns the
    equilibrium the strip settled on."""

    def __init__(self, sim, eq, path, recorder, options: QuasiStaticOptions, start: np.ndarray):
        self.sim, self.eq, self.path, self.recorder, self.options = sim, eq, path, recorder, options
        self.start = start  # the last stable state before the fold (positions)
        self.explicit = sim.scene.dynamics.snap_integrator == "explicit"
        self.watch = SettleWatch(sim, eq, path, recorder, options)
        self.alpha = self.state = None
        self.dt = self.dt_full = 0.0

    @classmethod
    def begin(cls, sim, eq, path, recorder, options: QuasiStaticOptions, x: np.ndarray) -> "Snap":
        """The fold recorded, x nudged along the critical mode, the integrator ready."""
        eng = sim.engine
        full = np.zeros(2 * eng.node_count)
        full[eq.free] = path.mode
        drift = (x - path.x_prev).reshape(-1) if path.x_prev.size else full
        sign = 1.0 if float(full @ drift) >= 0 else -1.0
        nudge = sign * full.reshape(-1, 2)
        nudge *= options.nudge_fraction * sim.mesh.thickness / measure.largest_move(nudge)
        eng.set_positions(x + nudge)
        snap = cls(sim, eq, path, recorder, options, x)
        if snap.explicit:
            sim.update_time_step()
        else:
            snap.alpha = GeneralizedAlpha(eq, eng.pool.damping_rate)
            snap.dt_full = sim.scene.dynamics.snap_step_rad / sim.omega1
            snap.dt = snap.dt_full
            snap.state = snap.alpha.start(eng.positions(), np.zeros(int(eq.free.sum())), eng.cis())
        return snap

    def step(self, run):
        """One step of the snap (a generator: an explicit chunk yields where the engine must
        advance); the equilibrium the strip settled on, or None (not yet)."""
        if not self.watch.running():
            raise RunError(f"quasi-static: after the fold at t = {self.path.folds[-1]:.6g} s the "
                           f"strip found no stable equilibrium within "
                           f"{self.options.snap_max_radians:g} radians of the first mode")
        if self.explicit:
            return (yield from self._explicit_step(run))
        return self._implicit_step(run)

    def _sampled(self, run, rep: dict):
        """Record one snap step and ask the watch whether the strip has settled."""
        self.recorder.sample(run.index, rep)
        run.after_sample(self.sim, self.recorder)
        return self.watch(rep["energy_kinetic"], run.index)

    def _explicit_step(self, run):
        sim, driver = self.sim, run.driver
        n = sim.record_steps
        rep = yield from chunk(sim, n, lambda: driver.before_chunk(sim.time_mech - run.t0, n * sim.dt),
                               retry=True, on_fail=lambda: self.recorder.snapshot(run.index))
        if rep is None:
            return None
        self.path.dynamic_steps += n
        return self._sampled(run, rep)

    def _implicit_step(self, run):
        """A generalized-alpha step of dynamics.snap_step_rad radians of the first mode (halved
        where Newton fails), the light updated at the step's start."""
        sim, eq, eng, alpha, state = self.sim, self.eq, self.sim.engine, self.alpha, self.state
        gamma = eng.pool.damping_rate
        cis_old = eng.cis()
        eng.place(state.x)  # the light sees the step's start (Newton may have left it elsewhere)
        run.driver.before_chunk(sim.time_mech - run.t0, self.dt, forces=False)
        step = alpha.solve_step(state, self.dt, eng.cis())
        new = step.state
        if new is None:
            eng.set_cis(cis_old)
            self.dt *= 0.5
            if self.dt < 1e-3 * self.dt_full:
                raise RunError(f"quasi-static snap at t = {sim.time:.6g} s: {step.reason}")
            return None
        dt = self.dt
        v_mid = 0.5 * (state.v + new.v)
        previous, self.state = state.x, new
        sim.time_mech += dt
        self.path.dynamic_steps += 1
        v_full = np.zeros(eq.free.size)
        v_full[eq.free] = new.v
        eng.set_positions(new.x, v_full.reshape(-1, 2))
        # the mass damping's work over the step: gamma m v^2 dt, v at the step's middle
        eng.dissipated = eng.dissipated + dt * gamma * float(eq.mass @ (v_mid * v_mid))
        # the next step: a nodal move of about snap_move_fraction h0 (Newton covers a straight
        # move of a rotating element in a few iterations only while it is small), at most
        # dt_full, growing at most twofold
        moved = measure.largest_move(new.x - previous)
        grow = (min(2.0, self.options.snap_move_fraction * sim.mesh.thickness / moved)
                if moved > 0 else 2.0)
        self.dt = min(self.dt_full, max(0.5, grow) * dt)
        return self._sampled(run, eng.chunk_report())

    # ---- checkpoints ------------------------------------------------------------------------
    def get_state(self) -> dict:
        out = {"start": self.start, "dt": np.array(self.dt), "dt_full": np.array(self.dt_full),
               **{"watch_" + k: np.array(getattr(self.watch, k)) for k in SettleWatch.keys}}
        if not self.explicit:
            out.update(alpha_x=self.state.x, alpha_v=self.state.v, alpha_a=self.state.a,
                       **{"alpha_" + k: v for k, v in self.alpha.get_state().items()})
        return out

    @classmethod
    def from_state(cls, sim, eq, path, recorder, options, state: dict) -> "Snap":
        snap = cls(sim, eq, path, recorder, options, np.array(state["start"]))
        for k in SettleWatch.keys:
            setattr(snap.watch, k, float(state["watch_" + k]))
        snap.dt, snap.dt_full = float(state["dt"]), float(state["dt_full"])
        if not snap.explicit:
            snap.alpha = GeneralizedAlpha(eq, sim.engine.pool.damping_rate)
            snap.alpha.set_state({k[len("alpha_"):]: v for k, v in state.items()
                                  if k.startswith("alpha_") and k not in ("alpha_x", "alpha_v", "alpha_a")})
            snap.state = AlphaState(np.array(state["alpha_x"]), np.array(state["alpha_v"]),
                                    np.array(state["alpha_a"]))
        return snap
