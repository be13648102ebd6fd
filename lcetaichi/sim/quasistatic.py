"""The quasi-static solver: equilibrium between snaps, real-time dynamics at a fold (SPEC section 7).

Clock: physical throughout (`Simulation.mech_per_second` = 1, so R = omega_1 tau, no scaling).

A stage is followed in accepted steps of physical time.  A step: the stage's own cis driver
(`drivers.make_driver`: one Beer pass through the current geometry and the exact exponential
isomerization update, or a step of a prescribed ramp) moves the cis field from t to t + dt at
the last equilibrium's geometry; then Newton (`fe.equilibrium`) finds the equilibrium at that
frozen cis field, from a secant predictor.  A step is accepted when Newton converges to a
stable state (no negative pivot of the tangent) near the last one; its lowest eigenvalue
lambda (omega^2 of the softest mode, 1/s^2) goes into the trajectory.  The step grows while the
cis field changes little and shrinks as lambda heads for zero (lambda^2 is linear in time near
a fold).

A fold: steps keep failing as dt shrinks to MIN_STEP_S while lambda has fallen to a small
fraction of its value at the stage start.  The fold time is where the lambda^2 line of the last
two equilibria reaches zero.  The snap then runs as explicit dynamics (`chunks.chunk`) at the
physical clock, with the scene's mass-proportional damping, from the last stable state nudged
along the critical mode (in the direction the path was drifting), the light still acting in
real time.  Once the strip has slowed down, Newton from where it is must land on a stable
equilibrium close by; the quasi-static stepping goes on from there.  A Newton failure with lambda
far from zero is not a fold: the run stops with that diagnosis.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from lcetaichi.errors import RunError
from lcetaichi.fe import measure
from lcetaichi.fe.equilibrium import Equilibrium, SingularTangent
from lcetaichi.fe.implicit import GeneralizedAlpha
from lcetaichi.sim import checkpoint
from lcetaichi.sim.chunks import chunk, stage_end, stage_report
from lcetaichi.sim.drivers import make_driver

# The step's bounds [s] (its size follows dynamics.cis_step, the largest change of any node's
# cis fraction in one step).
MAX_STEP_TAU = 0.1  # of the cis lifetime (0.05: 8 % more steps, the same fold and snap)
FIRST_STEP_TAU = 1e-3
MIN_STEP_S = 1e-7
# A step whose equilibrium lies farther than this (fraction of h0, any node) from the last one
# jumped to another branch: rejected.
JUMP_FRACTION = 0.25
# A fold needs lambda below this fraction of the stage's first lambda when the steps fail,
# or the lambda^2 line reaching zero within this many MIN_STEP_S of the last equilibrium.
FOLD_FRACTION = 0.1
FOLD_NEAR_STEPS = 10
# ... or the lambda^2 line reaching zero within this many radians of the first mode of the
# last equilibrium: the snap's dynamics starts there (well inside SNAP_MIN_RADIANS, so the
# strip cannot be taken for settled before the fold has passed).
FOLD_WINDOW_RADIANS = 1.0
# The nudge along the critical mode at the fold (largest nodal move, fraction of h0).
NUDGE_FRACTION = 1e-3
# During a snap: try Newton every this many radians of the first mode once the kinetic energy
# has fallen below SETTLE_KINETIC of its peak (and at least SNAP_MIN_RADIANS after the fold).
SETTLE_CHECK_RADIANS = 5.0
SETTLE_KINETIC = 1e-4
SNAP_MIN_RADIANS = 10.0
# The longest a snap may run before the run stops [rad of the first mode]: near a threshold
# the strip leaves a weak fold slowly (screen 425 um / 85 mW/cm^2 at rows 3 was still
# accelerating after 400 rad), so ten times the explicit steady stages' limit.
SNAP_MAX_RADIANS = 4000.0
# A generalized-alpha step of the snap moves no node by much more than this fraction of h0.
SNAP_MOVE_FRACTION = 0.25
# Newton failures at a stable state that the dynamics may settle back from in one stage before
# the run stops (each probe runs the dynamics for at least SNAP_MIN_RADIANS).
MAX_PROBES = 20
# Accepted steps between checkpoints (when output.checkpoint_steps > 0), and the least wall
# time between two [s]: a checkpoint holds the whole record so far (a compressed write of
# ~0.1 s at rows 4), which a run of a few seconds should not pay ten times.
CHECKPOINT_EVERY = 25
CHECKPOINT_WALL_S = 5.0
NEWTON_TOL = 1e-6  # x mu h: the explicit solver's steady test (1e-8 moves the fold by 5e-6 s)
# Newton iterations allowed for a stage's first equilibrium (from the laid shape, far from it)
SETTLE_ITERATIONS = 200


class PathState:
    """What the stepping carries from one accepted step to the next (a checkpoint keeps the
    scalars and arrays of `keys`; the factorisation is rebuilt from x)."""

    keys = ("dt", "dt_prev", "x_prev", "lam", "lam_prev", "t_prev", "lam_ref", "newton_steps",
            "newton_iterations", "tangents", "rejected", "dynamic_steps", "folds", "fold_stages",
            "mode", "window_off")

    def __init__(self, first_step: float):
        self.dt, self.dt_prev = first_step, 0.0
        self.x_prev = np.zeros(0)
        self.lam = self.lam_prev = self.t_prev = self.lam_ref = np.nan
        self.newton_steps = self.newton_iterations = self.tangents = self.rejected = 0
        self.dynamic_steps = 0
        self.folds: list = []  # fold times [s]
        self.fold_stages: list = []
        self.factor = None
        self.mode = None
        self.saved_wall = -np.inf  # perf_counter of the last checkpoint (not itself saved)
        self.unstable = None  # the last step's unstable equilibrium nearby (its Factor), if any
        self.jumped = False  # the last step's Newton landed farther than JUMP_FRACTION h0
        self.window_off = False  # this stage had a snap that went nowhere: no lambda^2 window
        self.probes = 0  # dynamics runs after a Newton failure at a stable state, this stage

    def get_state(self) -> dict:
        state = {k: np.asarray(getattr(self, k)) for k in self.keys if k != "mode"}
        state["mode"] = np.zeros(0) if self.mode is None else self.mode  # inverse iteration's start
        # where the kept tangent was taken (Newton's last iterate but one, or the equilibrium)
        state["factor_x"] = np.zeros(0) if self.factor is None else self.factor.x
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


class _Saved:
    """The cis driver and the path state as one `driver` for checkpoint.save."""

    def __init__(self, driver, path: PathState):
        self.driver, self.path = driver, path

    def get_state(self) -> dict:
        return {**self.driver.get_state(), **{"qs_" + k: v for k, v in self.path.get_state().items()}}


def stage_chunks(sim, recorder, on_chunk=None, resume: dict | None = None,
                 checkpoint_dir: Path | None = None):
    """Every stage of the scene, quasi-statically (a generator like stages.stage_chunks: it
    yields (steps, dt) where a snap needs the engine advanced, and returns the stage reports)."""
    eq = Equilibrium(sim.engine, sim.scene.strip.boundary, sim.stress_scale, tol=NEWTON_TOL)
    path = PathState(FIRST_STEP_TAU * sim.scene.light.cis_lifetime)
    sim.path = path  # the summary reads its counts
    if resume is None:
        first, reports = 0, []
        recorder.sample(0, sim.engine.chunk_report(), force_snapshot=True)  # the laid shape
    else:
        first, reports = int(resume["stage_index"]), list(resume["meta"]["reports"])
    for k in range(first, len(sim.scene.stages)):
        state = resume if k == first else None
        reports.append((yield from _stage(sim, eq, path, recorder, k, reports, on_chunk, state,
                                          checkpoint_dir)))
    return reports


def _stage(sim, eq: Equilibrium, path: PathState, recorder, k: int, reports: list, on_chunk,
           resume, checkpoint_dir):
    scene, stage, eng = sim.scene, sim.scene.stages[k], sim.engine
    driver = make_driver(sim, stage)
    t0 = sim.time_mech
    if resume is not None:
        checkpoint.restore(sim, recorder, resume)
        driver.set_state(checkpoint.driver_state(resume))
        path.set_state({key[3:]: v for key, v in checkpoint.driver_state(resume).items()
                        if key.startswith("qs_")})
        t0 = float(resume["stage_t0"])
        x = eng.positions()
        kept = checkpoint.driver_state(resume)["qs_factor_x"]
        path.factor = eq.factor(kept if kept.size else x, eng.cis())
    else:
        x = _settle(sim, eq, path, recorder, k, first=(k == 0))
        path.window_off, path.probes = False, 0
        path.dt = min(path.dt, FIRST_STEP_TAU * scene.light.cis_lifetime) if stage.cis_fraction is None \
            else getattr(driver, "ramp", path.dt) / 20.0
        path.lam_ref = path.lam
    end = stage_end(sim, stage, driver, t0)
    if hasattr(on_chunk, "stage_start"):
        on_chunk.stage_start(sim, k, t0 / sim.mech_per_second, end / sim.mech_per_second)
    wall0, steps0, accepted = time.perf_counter(), sim.steps, 0
    reached = False
    while sim.time_mech < end * (1 - 1e-12):
        if stage.duration is None and driver.steady():
            reached = True
            break
        dt = min(path.dt, end - sim.time_mech)
        step = _try_step(sim, eq, path, driver, t0, dt, x)
        if step is None:
            path.rejected += 1
            if dt > MIN_STEP_S:
                path.dt = 0.25 * dt
                continue
            if not _at_fold(sim, path):
                if path.unstable is not None or path.jumped:
                    # within MIN_STEP_S the branch turns unstable although the tracked lowest
                    # mode is far from zero (another mode has crossed: a bifurcation, e.g. the
                    # loss of the mirror symmetry; the snap starts along that mode), or Newton
                    # lands on an equilibrium far away (the basin has shrunk to nothing: at wide
                    # apertures and high intensity the lowest mode's energy turns cubic within
                    # ~40 nm).  Either way the branch ends here: the dynamics takes over (and
                    # hands back if the strip settles close by)
                    if path.unstable is not None:
                        path.mode = eq.lowest_modes(path.unstable, 1)[1][:, 0]
                    path.lam_prev, path.unstable, path.jumped = np.nan, None, False
                else:
                    # no equilibrium within MIN_STEP_S although the strip is stable (no mode
                    # near zero): Newton's failure is no proof of a fold, so the dynamics
                    # decides - the strip snaps, or settles close by and the steps go on (a
                    # snap that went nowhere is struck off).  Aperture 542 um / 96.8 mW/cm^2
                    # at rows 3 ends so.
                    path.probes += 1
                    if path.probes > MAX_PROBES:
                        raise RunError(
                            f"quasi-static: no equilibrium at t = {sim.time + dt:.6g} s although "
                            f"the strip is still stable (lowest eigenvalue {path.lam:.4g} 1/s^2, "
                            f"{path.lam / path.lam_ref:.3g} of the stage's first), and the "
                            f"dynamics settled back {MAX_PROBES} times: {eq.last_reason}; try "
                            f"dynamics.solver = \"explicit\"")
            x = yield from _fold(sim, eq, path, recorder, driver, k, t0, x, on_chunk)
            continue
        x = step
        accepted += 1
        recorder.sample(k, eng.chunk_report())
        recorder.stability(k, path.lam)
        if on_chunk is not None:
            on_chunk(sim, recorder)
        if (checkpoint_dir is not None and scene.output.checkpoint_steps and accepted % CHECKPOINT_EVERY == 0
                and time.perf_counter() - path.saved_wall >= CHECKPOINT_WALL_S):
            checkpoint.save(checkpoint_dir, sim, recorder, k, t0, reports, _Saved(driver, path))
            path.saved_wall = time.perf_counter()
        if (not path.window_off and _at_fold(sim, path)
                and _fold_time(sim, path) - sim.time < FOLD_WINDOW_RADIANS / sim.omega1):
            # the lambda^2 line has the fold within the window: the dynamics takes it from here
            x = yield from _fold(sim, eq, path, recorder, driver, k, t0, x, on_chunk)
    recorder.snapshot(k)
    report = stage_report(sim, k, stage, reached, wall0, steps0)
    report["lowest_eigenvalue_per_s2"] = float(path.lam)
    return report


def _settle(sim, eq: Equilibrium, path: PathState, recorder, k: int, first: bool) -> np.ndarray:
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

    result, _ = eq.solve(x0, cis, max_iter=SETTLE_ITERATIONS, admissible=admissible)
    if not result.converged:  # no equilibrium in that basin (a strip with one state): anywhere
        result, _ = eq.solve(x0, cis, max_iter=SETTLE_ITERATIONS)
    if not result.converged:
        raise RunError(f"quasi-static: no equilibrium at the start of stage {k + 1} "
                       f"(t = {sim.time:.6g} s): {result.reason}")
    _accept(path, eq, result, cis, sim.time, first_of_stage=True)
    if path.factor.negative:
        raise RunError(f"quasi-static: the equilibrium at the start of stage {k + 1} is unstable "
                       f"({path.factor.negative} negative eigenvalues)")
    if first:
        recorder.sample(k, eng.chunk_report())
        recorder.stability(k, path.lam)
    return result.x


def _accept(path: PathState, eq: Equilibrium, result, cis, t: float, first_of_stage=False) -> None:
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
        path.lam_prev, path.t_prev = path.lam, t
    path.lam, path.mode = float(vals[0]), vecs[:, 0]


def _try_step(sim, eq: Equilibrium, path: PathState, driver, t0: float, dt: float, x: np.ndarray):
    """Advance the cis field by dt and find the equilibrium; the new positions, or None (the
    engine back at x and the old cis field)."""
    eng = sim.engine
    cis_old = eng.cis()
    t_old = sim.time_mech
    path.unstable, path.jumped = None, False
    driver.before_chunk(t_old - t0, dt, forces=False)
    cis = eng.cis()
    change = float(np.max(np.abs(cis - cis_old))) if cis.size else 0.0
    if change > 2.0 * sim.scene.dynamics.cis_step and dt > MIN_STEP_S:
        return _reject(eng, eq, x, cis_old, "the cis field changed too much in one step")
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
        return _reject(eng, eq, x, cis_old, "the tangent is exactly singular")
    if not result.converged:
        return _reject(eng, eq, x, cis_old, result.reason)
    move = measure.largest_move(result.x - x)
    old = (path.factor, path.mode, path.lam, path.lam_prev, path.t_prev)
    try:
        _accept(path, eq, result, cis, t_old)
    except SingularTangent:
        return _reject(eng, eq, x, cis_old, "the tangent is exactly singular")
    far = move > JUMP_FRACTION * sim.mesh.thickness
    if path.factor.negative or far:
        reason = (f"the equilibrium found is unstable ({path.factor.negative} negative "
                  f"eigenvalues)" if path.factor.negative else
                  f"the equilibrium found lies {move * 1e6:.3g} um away (another branch)")
        if path.factor.negative and not far:
            path.unstable = path.factor  # the branch goes on, unstable: stability is lost here
        path.jumped = far
        path.factor, path.mode, path.lam, path.lam_prev, path.t_prev = old
        path.newton_iterations -= result.iterations
        return _reject(eng, eq, x, cis_old, reason)
    # the engine stands at result.x: Newton evaluated it last (the report recomputes its forces)
    sim.time_mech = t_old + dt
    path.x_prev, path.dt_prev = x, dt
    path.newton_steps += 1
    path.dt = _next_step(sim, path, dt, change)
    return result.x


def _reject(eng, eq: Equilibrium, x: np.ndarray, cis_old: np.ndarray, reason: str):
    """A step that failed: its reason kept for the diagnosis, the engine back at x."""
    eq.last_reason = reason
    eng.set_cis(cis_old)
    eq.evaluate(x)
    return None


def _next_step(sim, path: PathState, dt: float, change: float) -> float:
    """The next step: from the cis change of this one (at most doubling), capped by the cis
    lifetime and by half the predicted time to the fold."""
    grow = 2.0 if change <= 0 else min(2.0, max(0.5, sim.scene.dynamics.cis_step / change))
    nxt = min(dt * grow, MAX_STEP_TAU * sim.scene.light.cis_lifetime)
    if np.isfinite(path.lam_prev) and path.lam < path.lam_prev and path.lam > 0:
        to_fold = _fold_time(sim, path) - sim.time
        nxt = min(nxt, max(0.5 * to_fold, MIN_STEP_S))
    return max(nxt, MIN_STEP_S)


def _fold_time(sim, path: PathState) -> float:
    """Where the lambda^2 line through the last two equilibria reaches zero [s] (at least the
    last equilibrium's time)."""
    t, lam = sim.time, path.lam
    if not (np.isfinite(path.lam_prev) and path.lam_prev > lam > 0):
        return t
    slope = (lam ** 2 - path.lam_prev ** 2) / (t - path.t_prev) if t > path.t_prev else 0.0
    return t - lam ** 2 / slope if slope < 0 else t


def _fold(sim, eq: Equilibrium, path: PathState, recorder, driver, k: int, t0: float, x, on_chunk):
    """Record the fold and run the snap from x; the quasi-static steps restart after it.  A
    snap that settles within JUMP_FRACTION h0 of where it started was no fold (lambda fell
    towards zero and levelled off): its time is struck off, and for the rest of the stage only
    failing steps, not the lambda^2 window, hand over to the dynamics."""
    path.folds.append(_fold_time(sim, path))
    path.fold_stages.append(k)
    start = x
    x = yield from _snap(sim, eq, path, recorder, driver, k, t0, x, on_chunk)
    if measure.largest_move(x - start) < JUMP_FRACTION * sim.mesh.thickness:
        path.folds.pop()
        path.fold_stages.pop()
        path.window_off = True
    path.dt = FIRST_STEP_TAU * sim.scene.light.cis_lifetime
    return x


def _at_fold(sim, path: PathState) -> bool:
    """lambda has fallen below FOLD_FRACTION of the stage's first, or the lambda^2 line of a
    falling lambda reaches zero within FOLD_NEAR_STEPS minimum steps (a fold approached fast:
    lambda can fall from 0.7 of the first to zero within microseconds)."""
    if not np.isfinite(path.lam_ref) or path.lam < FOLD_FRACTION * path.lam_ref:
        return True
    falling = np.isfinite(path.lam_prev) and path.lam < path.lam_prev
    return bool(falling and _fold_time(sim, path) - sim.time < FOLD_NEAR_STEPS * MIN_STEP_S)


def _snap(sim, eq: Equilibrium, path: PathState, recorder, driver, k: int, t0: float, x, on_chunk):
    """The snap at the physical clock, from x nudged along the critical mode (the way the path
    was drifting), until a stable equilibrium close to the moving strip is found; returns it.
    dynamics.snap_integrator picks generalized-alpha on the tangent or the explicit engine."""
    eng = sim.engine
    full = np.zeros(2 * eng.node_count)
    full[eq.free] = path.mode
    drift = (x - path.x_prev).reshape(-1) if path.x_prev.size else full
    sign = 1.0 if float(full @ drift) >= 0 else -1.0
    nudge = sign * full.reshape(-1, 2)
    nudge *= NUDGE_FRACTION * sim.mesh.thickness / measure.largest_move(nudge)
    eng.set_positions(x + nudge)
    watch = _SettleWatch(sim, eq, path, recorder, k)
    if sim.scene.dynamics.snap_integrator == "explicit":
        found = yield from _explicit_snap(sim, path, recorder, driver, k, t0, on_chunk, watch)
    else:
        found = _implicit_snap(sim, eq, path, recorder, driver, k, t0, on_chunk, watch)
    if found is None:
        raise RunError(f"quasi-static: after the fold at t = {path.folds[-1]:.6g} s the strip found "
                       f"no stable equilibrium within {SNAP_MAX_RADIANS:g} radians of the "
                       f"first mode")
    return found


class _SettleWatch:
    """Ends a snap: once the kinetic energy has fallen below SETTLE_KINETIC of its peak, or below
    the steady test's (and at least SNAP_MIN_RADIANS after the fold), every
    SETTLE_CHECK_RADIANS, Newton from where the strip is must land on a stable equilibrium
    close by."""

    def __init__(self, sim, eq, path, recorder, k):
        self.sim, self.eq, self.path, self.recorder, self.k = sim, eq, path, recorder, k
        self.t_start, self.peak = sim.time_mech, 0.0
        self.cap = sim.time_mech + SNAP_MAX_RADIANS / sim.omega1
        self.next_check = sim.time_mech + SNAP_MIN_RADIANS / sim.omega1

    def __call__(self, kinetic: float):
        """The equilibrium (positions) when settled, else None (the engine left as it was)."""
        sim, eq, path, eng = self.sim, self.eq, self.path, self.sim.engine
        self.peak = max(self.peak, kinetic)
        # slow: as still as the explicit solver's steady test asks (a strip that only creeps
        # after a weak fold never falls to SETTLE_KINETIC of its small peak)
        slow = sim.kinetic_ratio(kinetic) < sim.scene.dynamics.steady_tolerance ** 2
        if sim.time_mech < self.next_check or (kinetic > SETTLE_KINETIC * self.peak and not slow):
            return None
        self.next_check = sim.time_mech + SETTLE_CHECK_RADIANS / sim.omega1
        here, moving, cis = eng.positions(), eng.velocities(), eng.cis()
        result, _ = eq.solve(here, cis)
        if result.converged and measure.largest_move(result.x - here) < JUMP_FRACTION * sim.mesh.thickness:
            saved = (path.factor, path.mode, path.lam, path.lam_prev, path.t_prev)
            _accept(path, eq, result, cis, sim.time, first_of_stage=True)
            if not path.factor.negative:
                eng.set_positions(result.x)  # at rest: statics again
                path.x_prev, path.dt_prev, path.lam_prev = np.zeros(0), 0.0, np.nan
                path.lam_ref = max(path.lam_ref, path.lam) if np.isfinite(path.lam_ref) else path.lam
                self.recorder.sample(self.k, eng.chunk_report())
                self.recorder.stability(self.k, path.lam)
                return result.x
            path.factor, path.mode, path.lam, path.lam_prev, path.t_prev = saved
        eng.set_positions(here, moving)  # not settled yet: back to the dynamics as it was
        return None

    def running(self) -> bool:
        return self.sim.time_mech < self.cap


def _sample_snap(sim, recorder, k: int, rep: dict, on_chunk, watch):
    """Record one snap step and ask the watch whether the strip has settled (its equilibrium)."""
    recorder.sample(k, rep)
    if on_chunk is not None:
        on_chunk(sim, recorder)
    return watch(rep["energy_kinetic"])


def _explicit_snap(sim, path, recorder, driver, k, t0, on_chunk, watch):
    """The snap on the explicit engine (leapfrog chunks, `chunks.chunk`)."""
    sim.update_time_step()
    while watch.running():
        n = sim.record_steps
        rep = yield from chunk(sim, n, lambda: driver.before_chunk(sim.time_mech - t0, n * sim.dt),
                               retry=True, on_fail=lambda: recorder.snapshot(k))
        if rep is None:
            continue
        path.dynamic_steps += n
        found = _sample_snap(sim, recorder, k, rep, on_chunk, watch)
        if found is not None:
            return found
    return None


def _implicit_snap(sim, eq, path, recorder, driver, k, t0, on_chunk, watch):
    """The snap by generalized-alpha steps of dynamics.snap_step_rad radians of the first mode
    (halved where Newton fails), the light updated at each step's start."""
    eng = sim.engine
    gamma = eng.pool.damping_rate
    alpha = GeneralizedAlpha(eq, gamma)
    dt_full = sim.scene.dynamics.snap_step_rad / sim.omega1
    dt = dt_full
    state = alpha.start(eng.positions(), np.zeros(int(eq.free.sum())), eng.cis())
    while watch.running():
        cis_old = eng.cis()
        eng.place(state.x)  # the light sees the step's start (Newton may have left it elsewhere)
        driver.before_chunk(sim.time_mech - t0, dt, forces=False)
        new = alpha.step(state, dt, eng.cis())
        if new is None:
            eng.set_cis(cis_old)
            dt *= 0.5
            if dt < 1e-3 * dt_full:
                raise RunError(f"quasi-static snap at t = {sim.time:.6g} s: {alpha.reason}")
            continue
        v_mid = 0.5 * (state.v + new.v)
        previous, state = state.x, new
        sim.time_mech += dt
        path.dynamic_steps += 1
        v_full = np.zeros(eq.free.size)
        v_full[eq.free] = state.v
        eng.set_positions(state.x, v_full.reshape(-1, 2))
        # the mass damping's work over the step: gamma m v^2 dt, v at the step's middle
        eng.dissipated = eng.dissipated + dt * gamma * float(eq.mass @ (v_mid * v_mid))
        # the next step: a nodal move of about SNAP_MOVE_FRACTION h0 (Newton covers a straight
        # move of a rotating element in a few iterations only while it is small), at most
        # dt_full, growing at most twofold
        moved = measure.largest_move(state.x - previous)
        grow = min(2.0, SNAP_MOVE_FRACTION * sim.mesh.thickness / moved) if moved > 0 else 2.0
        dt = min(dt_full, max(0.5, grow) * dt)
        rep = eng.chunk_report()
        found = _sample_snap(sim, recorder, k, rep, on_chunk, watch)
        if found is not None:
            return found
    return None
