"""The quasi-static solver end to end (sim/quasistatic/): its outputs, a fold and its snap,
an interrupted run resumed bit for bit (on the path and inside the snap), and a failure that
stops with its cause.  The solver's tuning is set through QuasiStaticOptions, never by patching
its modules."""

import json
import signal

import numpy as np
import pytest

from lcetaichi.errors import RunError
from lcetaichi.fe import measure
from lcetaichi.fe.equilibrium import Equilibrium
from lcetaichi.scene.schema import scene_from_dict
from lcetaichi.sim import runner
from lcetaichi.sim.chunks import drive
from lcetaichi.sim.quasistatic import PathState, QuasiStaticOptions, QuasiStaticSolver, at_fold, fold_time
from lcetaichi.sim.recorder import Recorder
from lcetaichi.sim.simulation import Simulation
from lcetaichi.sim.stages import StageLoop

DEFAULTS = QuasiStaticOptions()


def lit_scene(lit_s=1.1, **extra):
    """The headline strip at one row: it folds and snaps up about 0.97 s after light-on."""
    data = {"name": "qs", "mesh": {"rows": 1}, "dynamics": {"solver": "quasistatic"},
            "output": {"render": False},
            "stages": [{"duration": "steady"},
                       {"mask": "aperture", "width_um": 300.0, "intensity_mW_cm2": 45.0,
                        "duration": lit_s},
                       {"light": "off", "duration": 0.2}]}
    for key, value in extra.items():
        section, name = key.split("__")
        data.setdefault(section, {})[name] = value
    return scene_from_dict(data)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("qs") / "full"
    summary = runner.run_scene(lit_scene(), out, quiet=True)
    with np.load(out / "trajectory.npz") as tr:
        arrays = {k: tr[k] for k in tr.files if k != "units"}
    return summary, arrays


def test_outputs_of_a_quasistatic_run(reference):
    summary, tr = reference
    assert summary["status"] == "completed" and summary["solver"] == "quasistatic"
    assert summary["snapped"] and summary["initial_state"] == "down" and summary["final_state"] == "up"
    # the snap time is the clamp-line crossing: the fold plus the transit (a few milliseconds)
    fold, snap = summary["fold_time_after_light_s"], summary["snap_time_after_light_s"]
    assert 0 < fold < snap < fold + 0.02
    assert summary["newton_steps"] > 10 and summary["dynamic_steps"] > 10
    lam = tr["lowest_eigenvalue"]
    assert len(lam) == len(tr["stability_time"]) > 10 and np.all(lam > 0)  # every state kept is stable
    assert np.all(np.diff(tr["stability_time"]) >= 0)
    # lambda heads for zero before the fold: the last equilibrium before it is far softer than the first
    t_fold = summary["light_on_s"] + fold
    before = tr["stability_time"] <= t_fold
    assert lam[before][-1] < 0.1 * lam[before][0]
    # the dense record of the snap: samples every implicit step between the fold and the crossing
    assert np.count_nonzero((tr["time"] > t_fold) & (tr["time"] < summary["light_on_s"] + snap)) >= 10
    for v in json.loads(json.dumps(summary)).values():
        assert not (isinstance(v, float) and not np.isfinite(v))


def test_the_snap_swings_sideways_before_it_jumps(reference):
    summary, tr = reference
    t_cross = summary["snap_time_s"]
    t_fold = summary["light_on_s"] + summary["fold_time_after_light_s"]
    window = (tr["time"] >= t_fold) & (tr["time"] <= t_cross)
    x0 = tr["mid_x"][window][0]
    # the mid-span moves along the strip by more than a micrometre on its way through the flat state
    assert np.max(np.abs(tr["mid_x"][window] - x0)) > 1e-6


def _interrupt_when(when):
    """An on_sample hook that sends this process SIGINT once `when(sim)` first holds (the
    run's own handler turns it into a stop at the next safe point)."""
    sent = []

    def call(sim, recorder):
        if not sent and when(sim):
            sent.append(sim.time)
            signal.raise_signal(signal.SIGINT)
    return call


@pytest.mark.parametrize("where", ["path", "snap"])
def test_an_interrupted_run_resumes_bit_for_bit(reference, tmp_path, where):
    """SIGINT on the lit path, or inside the snap (after the fold, before the crossing): the
    run stops at the next safe point with a checkpoint of that state, and the resume repeats
    the uninterrupted run bit for bit."""
    summary_ref, full = reference
    out = tmp_path / "cut"
    t_fold = summary_ref["light_on_s"] + summary_ref["fold_time_after_light_s"]
    t_stop = summary_ref["light_on_s"] + 0.5 if where == "path" else t_fold + 1e-4
    with pytest.raises(runner.RunInterrupted) as stop:
        runner.run_scene(lit_scene(), out, quiet=True,
                         on_sample=_interrupt_when(lambda sim: sim.time > t_stop))
    assert stop.value.signum == signal.SIGINT and stop.value.exit_code == 130
    assert stop.value.checkpoint_s == pytest.approx(stop.value.time_s)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["interrupted_at_s"] == summary["checkpoint_time_s"] == stop.value.time_s
    with np.load(out / "checkpoint.npz") as ck:
        assert int(ck["stage_index"]) == 1
        assert any(k.startswith("solver_snap_") for k in ck.files) == (where == "snap")
    summary = runner.run_scene(lit_scene(), out, quiet=True, resume=True)
    assert summary["status"] == "completed" and summary["interrupted_at_s"] is None
    with np.load(out / "trajectory.npz") as tr:
        for key, value in full.items():
            assert np.array_equal(tr[key], value), key


def test_periodic_checkpoints_follow_the_steps_of_either_solver(tmp_path):
    """output.checkpoint_steps counts the solver's steps (equilibria and snap steps here): a
    run killed after its last checkpoint resumes from it to the same end."""
    scene = lit_scene(output__checkpoint_steps=10, output__checkpoint_wall_s=0.0)
    sim = Simulation(scene)
    recorder = Recorder(sim, scene.output.snapshots)
    loop = StageLoop(sim, recorder, checkpoint_dir=tmp_path)
    saved = []
    original = loop.checkpoints.save
    loop.checkpoints.save = lambda run, reports, solver: saved.append(solver.steps()) or original(run, reports, solver)
    drive(sim, loop.chunks())
    assert len(saved) > 3 and all(b - a >= 10 for a, b in zip(saved, saved[1:]))


def test_no_equilibrium_stops_with_the_cause_and_no_nan(tmp_path):
    never = QuasiStaticOptions(newton_tol=1e-30, settle_iterations=6)  # Newton can never converge
    out = tmp_path / "bad"
    with pytest.raises(RunError, match="no equilibrium at the start of stage 0"):
        runner.run_scene(lit_scene(), out, quiet=True, solver_options=never)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "Newton" in summary["message"]
    with np.load(out / "trajectory.npz") as tr:
        for key in tr.files:
            if tr[key].dtype.kind == "f":
                assert np.all(np.isfinite(tr[key])), key


class FlakyEquilibrium(Equilibrium):
    """Newton on the path (a solve from the last tangent) fails at the first equilibrium past
    t = 0.5 s, however small the step, until the strip has moved on from there."""

    def __init__(self, sim, options):
        super().__init__(sim.engine, sim.scene.strip.boundary, sim.stress_scale, tol=options.newton_tol)
        self.sim, self.failing_at = sim, None

    def solve(self, x0, cis, factor=None, **kwargs):
        result, kept = super().solve(x0, cis, factor, **kwargs)
        t = self.sim.time
        if factor is not None and t >= 0.5 and self.failing_at in (None, t):
            self.failing_at = t
            result.converged, result.reason = False, "Newton did not converge (test)"
        return result, kept


def _run_with_flaky_newton(options, flaky=True):
    # an 8 um offset: the imperfection then dominates the small kick the probe's settling
    # leaves (at 2 um with node edges the fold moves by ~10 % with it: the drift amplifies it)
    scene = lit_scene(light__mask_offset_um=8.0)
    sim = Simulation(scene)
    recorder = Recorder(sim, scene.output.snapshots)
    eq = FlakyEquilibrium(sim, options) if flaky else None
    solver = QuasiStaticSolver(sim, recorder, options, equilibrium=eq)
    reports = drive(sim, StageLoop(sim, recorder, solver=solver).chunks())
    return runner.summarize(sim, recorder, reports, 0.0, solver=solver)


def test_a_newton_failure_at_a_stable_state_is_left_to_the_dynamics():
    """Newton finds no equilibrium past t = 0.5 s, far from the fold (the strip stable): the dynamics
    runs from there, the strip settles back, that 'snap' is struck off and the path goes on to
    the same fold; with no probe allowed the run stops and says why."""
    summary_ref = _run_with_flaky_newton(DEFAULTS, flaky=False)
    summary = _run_with_flaky_newton(DEFAULTS)
    assert summary["final_state"] == "up"
    assert summary["dynamic_steps"] > summary_ref["dynamic_steps"]  # the probe's dynamics
    assert summary["fold_time_after_light_s"] == pytest.approx(summary_ref["fold_time_after_light_s"],
                                                               rel=3e-3)
    with pytest.raises(RunError, match="although the strip is still stable.*settled back 0 times"):
        _run_with_flaky_newton(QuasiStaticOptions(max_probes=0))


def test_dark_clamped_strip_matches_the_explicit_steady_state(tmp_path):
    """The dark equilibrium is a single Newton solve; the explicit relaxation reaches the same
    state (tests/test_scenes_run checks the explicit one against the elastica)."""
    base = {"name": "dark", "strip": {"length_um": 500.0, "prestrain": 0.2},
            "mesh": {"rows": 1}, "output": {"render": False}, "stages": [{"duration": "steady"}]}
    qs = runner.run_scene(scene_from_dict({**base, "dynamics": {"solver": "quasistatic"}}),
                          tmp_path / "qs", quiet=True)
    ex = runner.run_scene(scene_from_dict(base), tmp_path / "ex", quiet=True)
    assert qs["mid_deflection_um"] == pytest.approx(ex["mid_deflection_um"], rel=1e-3)
    assert qs["stages"][0]["residual"] < DEFAULTS.newton_tol
    assert measure.classify_state(qs["mid_deflection_um"] * 1e-6, 30e-6) == "down"


@pytest.mark.slow
def test_the_explicit_snap_closes_in_on_the_quasistatic_fold_as_R_grows(reference, tmp_path):
    """The fold of a slowly lit strip, found by both modes: the explicit snap lags the light by
    roughly 1/R (SPEC section 7), so doubling R must bring it towards the quasi-static answer,
    halving the gap.  (At rows 1 and R = 100, 200: 1.2965 s, 1.1587 s; quasi-static 0.9753 s,
    gap ratio 0.57.)"""
    summary, _ = reference
    qs = summary["snap_time_after_light_s"]
    times = []
    for R in (100, 200):
        scene = lit_scene(1.4, light__time_scale=R, dynamics__solver="explicit",
                          output__checkpoint_steps=0,
                          dynamics__bulk_scaling=1.0, mesh__dt_factor=0.8,
                          light__pass_interval_rad=0.2)
        out = runner.run_scene(scene, tmp_path / f"R{R}", quiet=True)
        assert out["snapped"] and out["final_state"] == "up"
        times.append(out["snap_time_after_light_s"])
    assert qs < times[1] < times[0]  # later than the quasi-static snap, less so at larger R
    assert 0.4 < (times[1] - qs) / (times[0] - qs) < 0.7  # the gap about halves (1/R)


def _path_near_a_fold(t_fold, c, t1, t2, omega2_ref):
    """A PathState whose last two equilibria (t1 < t2) lie on the exact fold law
    lambda^2 = c (t_fold - t), and a stand-in for the Simulation at t2."""
    path = PathState(1e-3)
    path.omega2_prev, path.t_prev = np.sqrt(c * (t_fold - t1)), t1
    path.omega2, path.omega2_ref = np.sqrt(c * (t_fold - t2)), omega2_ref

    class At:
        time = t2
    return At(), path


def test_the_fold_is_where_the_lambda_squared_line_reaches_zero():
    # a saddle-node: lambda (omega^2 of the softest mode) ~ sqrt(t_fold - t), so lambda^2 is
    # linear in time and two equilibria on it give the fold exactly
    sim, path = _path_near_a_fold(1.25, 4e17, 1.2, 1.24, omega2_ref=2e9)
    assert fold_time(sim, path) == pytest.approx(1.25, rel=1e-12)
    # lambda at 0.03 of the stage's first: a fold
    assert at_fold(sim, path, DEFAULTS)


def test_a_fold_approached_within_microseconds_is_a_fold_though_lambda_is_not_small():
    # lambda still 0.3 of the stage's first, but the line reaches zero 2 minimum steps ahead
    dt = DEFAULTS.min_step_s
    sim, path = _path_near_a_fold(1.0 + 2 * dt, 0.09 * 4e16 / (2 * dt), 1.0 - 4 * dt, 1.0, omega2_ref=2e8)
    assert path.omega2 == pytest.approx(0.3 * path.omega2_ref)
    assert at_fold(sim, path, DEFAULTS)
    # the same lambda with the fold far ahead, or a rising lambda: no fold
    far, path_far = _path_near_a_fold(1.1, 0.09 * 4e16 / 0.1, 0.99, 1.0, omega2_ref=2e8)
    assert not at_fold(far, path_far, DEFAULTS)
    path_far.omega2_prev = 0.5 * path_far.omega2
    assert not at_fold(far, path_far, DEFAULTS)
    # a stricter option moves the verdict: the same path, a fold only within one minimum step
    assert not at_fold(sim, path, QuasiStaticOptions(fold_near_steps=1))
