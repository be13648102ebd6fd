"""Path stepping: accepted steps of physical time from one stable equilibrium to the next.

A step: the stage's own cis driver moves the cis field from t to t + dt at the last
equilibrium's geometry (plus a Heun corrector through the predicted geometry); then Newton
(`fe.equilibrium`) finds the equilibrium at that frozen cis field, from a secant predictor.  It
is accepted when Newton converges to a stable state (no negative pivot of the tangent) near the
last one; its lowest eigenvalue lambda (omega^2 of the softest mode, 1/s^2) goes into the
trajectory.  The step grows while the cis field changes little and shrinks as lambda heads
for zero.
"""

from __future__ import annotations

import numpy as np

from lcetaichi.errors import RunError
from lcetaichi.fe import measure
from lcetaichi.fe.equilibrium import Equilibrium, SingularTangent
from lcetaichi.sim.quasistatic.fold import fold_time
from lcetaichi.sim.quasistatic.options import QuasiStaticOptions


class PathState:
    """What the stepping carries from one accepted step to the next (a checkpoint keeps the
    scalars and arrays of `keys`; the factorisation is rebuilt from where it was taken)."""

    keys = ("dt", "dt_prev", "x_prev", "omega2", "omega2_prev", "t_prev", "omega2_ref",
            "newton_steps", "newton_iterations", "tangents", "rejected", "dynamic_steps",
            "folds", "fold_stages", "mode", "window_off", "probes")

    def __init__(self, first_step: float):
        self.dt, self.dt_prev = first_step, 0.0
        self.x_prev = np.zeros(0)
        self.omega2 = self.omega2_prev = self.t_prev = self.omega2_ref = np.nan
        self.newton_steps = self.newton_iterations = self.tangents = self.rejected = 0
        self.dynamic_steps = 0
        self.folds: list = []  # fold times [s]
        self.fold_stages: list = []
        self.factor = None
        self.mode = None
        self.unstable = None  # the last step's unstable equilibrium nearby (its Factor), if any
        self.jumped = False  # the last step's Newton landed farther than jump_fraction h0
        self.window_off = False  # this stage had a snap that went nowhere: no lambda^2 window
        self.probes = 0  # dynamics runs after a Newton failure at a stable state, this stage
        self.reason: str | None = None  # why the last step was rejected (for a diagnosis)

    def get_state(self) -> dict:
        state = {k: np.asarray(getattr(self, k)) for k in self.keys if k != "mode"}
        state["mode"] = np.zeros(0) if self.mode is None else self.mode  # inverse iteration's start
        # where the kept tangent was taken (Newton's last iterate but one, or the equilibrium),
        # and at which cis field (a snap moves the field on while the tangent is kept)
        state["factor_x"] = np.zeros(0) if self.factor is None else self.factor.x
        state["factor_cis"] = np.zeros(0) if self.factor is None else self.factor.cis
        return state

    def set_state(self, state: dict) -> None:
        for k in self.keys:
            v = np.asarray(state[k])
            if k in ("folds", "fold_stages"):
                setattr(self, k, v.tolist())
            elif k in ("x_prev", "mode"):
                setattr(self, k, v.copy() if v.size or k == "x_prev" else None)
            else:
                setattr(self, k, v.item())

    def stats(self) -> dict:
        return {"newton_steps": int(self.newton_steps), "newton_iterations": int(self.newton_iterations),
                "tangents": int(self.tangents), "rejected_steps": int(self.rejected),
                "dynamic_steps": int(self.dynamic_steps), "fold_times_s": list(self.folds)}

    def stability(self) -> tuple:
        """The stability record of the last equilibrium (to put back when a candidate fails)."""
        return self.factor, self.mode, self.omega2, self.omega2_prev, self.t_prev

    def restore_stability(self, saved: tuple) -> None:
        self.factor, self.mode, self.omega2, self.omega2_prev, self.t_prev = saved


def accept(path: PathState, eq: Equilibrium, result, cis, t: float, first_of_stage=False) -> None:
    """Count Newton's work, factorise the tangent at the equilibrium, take its lowest mode."""
    path.newton_iterations += result.iterations
    path.tangents += result.tangents
    if result.near_factor is not None:
        path.factor = result.near_factor
    else:
        path.factor = eq.factor(result.x, cis)
        path.tangents += 1
    vals, vecs = eq.lowest_modes(path.factor, 1, v0=path.mode)
    if not first_of_stage:
        path.omega2_prev, path.t_prev = path.omega2, t
    path.omega2, path.mode = float(vals[0]), vecs[:, 0]


def settle(sim, eq: Equilibrium, path: PathState, recorder, k: int, first: bool,
           options: QuasiStaticOptions) -> np.ndarray:
    """Equilibrium at the current cis field before a stage (the dark relaxation of the laid
    shape for the first stage); records it."""
    eng = sim.engine
    cis = eng.cis()
    x0 = eng.positions()
    side = measure.classify_state(measure.midspan_deflection(sim.mesh, x0), sim.mesh.thickness)
    other = {"up": "down", "down": "up"}.get(side)

    def admissible(x):  # the scene chose the initial state: relax within its basin if it has one
        d = measure.midspan_deflection(sim.mesh, x)
        return other is None or measure.classify_state(d, sim.mesh.thickness) != other

    result, _ = eq.solve(x0, cis, max_iter=options.settle_iterations, admissible=admissible)
    if not result.converged:  # no equilibrium in that basin (a strip with one state): anywhere
        result, _ = eq.solve(x0, cis, max_iter=options.settle_iterations)
    if not result.converged:
        raise RunError(f"quasi-static: no equilibrium at the start of stage {k} "
                       f"(t = {sim.time:.6g} s): {result.reason}")
    accept(path, eq, result, cis, sim.time, first_of_stage=True)
    if path.factor.negative:
        raise RunError(f"quasi-static: the equilibrium at the start of stage {k} is unstable "
                       f"({path.factor.negative} negative eigenvalues)")
    if first:
        recorder.sample(k, eng.chunk_report())
        recorder.stability(k, path.omega2)
    return result.x


def try_step(sim, eq: Equilibrium, path: PathState, driver, t0: float, dt: float, x: np.ndarray,
             options: QuasiStaticOptions):
    """Advance the cis field by dt and find the equilibrium; the new positions, or None (the
    engine back at x and the old cis field, path.reason saying why)."""
    eng = sim.engine
    cis_old = eng.cis()
    t_old = sim.time_mech
    path.unstable, path.jumped = None, False
    driver.before_chunk(t_old - t0, dt, forces=False)
    cis = eng.cis()
    change = float(np.max(np.abs(cis - cis_old))) if cis.size else 0.0
    if change > 2.0 * sim.scene.dynamics.cis_step and dt > options.min_step_s:
        return _reject(eng, eq, path, x, cis_old, "the cis field changed too much in one step")
    guess = x
    if path.x_prev.size and path.dt_prev > 0:
        guess = x + (x - path.x_prev) * min(dt / path.dt_prev, 1.0)
    if hasattr(driver, "correct"):
        # Heun: redo the update with the mean of the step's start intensity and the end's, seen
        # through the predicted geometry (the secant: its O(dt^2) error keeps second order)
        eng.place(guess)
        if driver.correct(cis_old, t_old - t0, dt):
            cis = eng.cis()
    try:
        result, _ = eq.solve(guess, cis, path.factor)
    except SingularTangent:
        return _reject(eng, eq, path, x, cis_old, "the tangent is exactly singular")
    if not result.converged:
        return _reject(eng, eq, path, x, cis_old, result.reason)
    move = measure.largest_move(result.x - x)
    old = path.stability()
    try:
        accept(path, eq, result, cis, t_old)
    except SingularTangent:
        return _reject(eng, eq, path, x, cis_old, "the tangent is exactly singular")
    far = move > options.jump_fraction * sim.mesh.thickness
    if path.factor.negative or far:
        reason = (f"the equilibrium found is unstable ({path.factor.negative} negative "
                  f"eigenvalues)" if path.factor.negative else
                  f"the equilibrium found lies {move * 1e6:.3g} um away (another branch)")
        if path.factor.negative and not far:
            path.unstable = path.factor  # the branch goes on, unstable: stability is lost here
        path.jumped = far
        path.restore_stability(old)
        path.newton_iterations -= result.iterations
        return _reject(eng, eq, path, x, cis_old, reason)
    # the engine stands at result.x: Newton evaluated it last (the report recomputes its forces)
    sim.time_mech = t_old + dt
    path.x_prev, path.dt_prev = x, dt
    path.newton_steps += 1
    path.dt = next_step(sim, path, dt, change, options)
    return result.x


def _reject(eng, eq: Equilibrium, path: PathState, x: np.ndarray, cis_old: np.ndarray, reason: str):
    """A step that failed: its reason kept for the diagnosis, the engine back at x."""
    path.reason = reason
    eng.set_cis(cis_old)
    eq.evaluate(x)
    return None


def next_step(sim, path: PathState, dt: float, change: float, options: QuasiStaticOptions) -> float:
    """The next step: from the cis change of this one (at most doubling), capped by the cis
    lifetime and by half the predicted time to the fold."""
    grow = 2.0 if change <= 0 else min(2.0, max(0.5, sim.scene.dynamics.cis_step / change))
    nxt = min(dt * grow, options.max_step_tau * sim.scene.light.cis_lifetime)
    if np.isfinite(path.omega2_prev) and path.omega2 < path.omega2_prev and path.omega2 > 0:
        to_fold = fold_time(sim, path) - sim.time
        nxt = min(nxt, max(0.5 * to_fold, options.min_step_s))
    return max(nxt, options.min_step_s)
