"""The quasi-static solver end to end (sim/quasistatic.py): its outputs, a fold and its snap,
an interrupted run resumed bit for bit, and a failure that stops with its cause."""

import json

import numpy as np
import pytest

from lcetaichi.errors import RunError
from lcetaichi.fe import measure
from lcetaichi.scene.schema import scene_from_dict
from lcetaichi.sim import quasistatic, runner


def lit_scene(lit_s=1.1, **extra):
    """The headline strip at one row: it folds and snaps up about 0.97 s after light-on."""
    data = {"name": "qs", "mesh": {"rows": 1}, "dynamics": {"solver": "quasistatic"},
            "output": {"render": False, "checkpoint_steps": 1},  # QS: every 25 equilibria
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


def test_an_interrupted_run_resumes_bit_for_bit(reference, tmp_path, monkeypatch):
    _, full = reference
    out = tmp_path / "cut"
    calls = {"n": 0}
    original = runner.LiveOutput.__call__

    def stop_in_stage_2(self, sim, recorder):
        original(self, sim, recorder)
        calls["n"] += 1
        if calls["n"] == 60:  # well into the lit stage, after a checkpoint
            raise KeyboardInterrupt("test")

    monkeypatch.setattr(runner.LiveOutput, "__call__", stop_in_stage_2)
    monkeypatch.setattr(quasistatic, "CHECKPOINT_EVERY", 10)
    monkeypatch.setattr(quasistatic, "CHECKPOINT_WALL_S", 0.0)
    with pytest.raises(runner.RunInterrupted):
        runner.run_scene(lit_scene(), out, quiet=True)
    with np.load(out / "checkpoint.npz") as ck:
        assert int(ck["stage_index"]) == 1
    monkeypatch.setattr(runner.LiveOutput, "__call__", original)
    summary = runner.run_scene(lit_scene(), out, quiet=True, resume=True)
    assert summary["status"] == "completed"
    with np.load(out / "trajectory.npz") as tr:
        for key, value in full.items():
            assert np.array_equal(tr[key], value), key


def test_no_equilibrium_stops_with_the_cause_and_no_nan(tmp_path, monkeypatch):
    monkeypatch.setattr(quasistatic, "NEWTON_TOL", 1e-30)  # Newton can never converge
    monkeypatch.setattr(quasistatic, "SETTLE_ITERATIONS", 6)
    out = tmp_path / "bad"
    with pytest.raises(RunError, match="no equilibrium at the start of stage 1"):
        runner.run_scene(lit_scene(), out, quiet=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "Newton" in summary["message"]
    with np.load(out / "trajectory.npz") as tr:
        for key in tr.files:
            if tr[key].dtype.kind == "f":
                assert np.all(np.isfinite(tr[key])), key


def test_a_newton_failure_at_a_stable_state_is_left_to_the_dynamics(reference, tmp_path, monkeypatch):
    """Newton finds no equilibrium past t = 0.5 s, far from the fold (the strip stable): the dynamics
    runs from there, the strip settles back, that 'snap' is struck off and the path goes on to
    the same fold; with no probe allowed the run stops and says why."""
    summary_ref, _ = reference
    original = quasistatic._try_step

    def fails_for_a_while(sim, eq, path, driver, t0, dt, x):
        if sim.time + dt / sim.mech_per_second > 0.5 and sim.time < 0.5005:
            path.unstable, path.jumped = None, False
            eq.last_reason = "Newton did not converge (test)"
            return None  # as a rejected step leaves it: nothing changed
        return original(sim, eq, path, driver, t0, dt, x)

    monkeypatch.setattr(quasistatic, "_try_step", fails_for_a_while)
    summary = runner.run_scene(lit_scene(), tmp_path / "probe", quiet=True)
    assert summary["status"] == "completed" and summary["final_state"] == "up"
    assert summary["dynamic_steps"] > summary_ref["dynamic_steps"]  # the probe's dynamics
    assert summary["fold_time_after_light_s"] == pytest.approx(summary_ref["fold_time_after_light_s"],
                                                               rel=2e-3)
    monkeypatch.setattr(quasistatic, "MAX_PROBES", 0)
    with pytest.raises(RunError, match="although the strip is still stable.*settled back 0 times"):
        runner.run_scene(lit_scene(), tmp_path / "stop", quiet=True)


def test_dark_clamped_strip_matches_the_explicit_steady_state(tmp_path):
    """The dark equilibrium is a single Newton solve; the explicit relaxation reaches the same
    state (tests/test_scenes_run checks the explicit one against the elastica)."""
    base = {"name": "dark", "strip": {"length_um": 500.0, "prestrain": 0.2},
            "mesh": {"rows": 1}, "output": {"render": False}, "stages": [{"duration": "steady"}]}
    qs = runner.run_scene(scene_from_dict({**base, "dynamics": {"solver": "quasistatic"}}),
                          tmp_path / "qs", quiet=True)
    ex = runner.run_scene(scene_from_dict(base), tmp_path / "ex", quiet=True)
    assert qs["mid_deflection_um"] == pytest.approx(ex["mid_deflection_um"], rel=1e-3)
    assert qs["stages"][0]["residual"] < quasistatic.NEWTON_TOL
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


def _path_near_a_fold(t_fold, c, t1, t2, lam_ref):
    """A PathState whose last two equilibria (t1 < t2) lie on the exact fold law
    lambda^2 = c (t_fold - t), and a stand-in for the Simulation at t2."""
    path = quasistatic.PathState(1e-3)
    path.lam_prev, path.t_prev = np.sqrt(c * (t_fold - t1)), t1
    path.lam, path.lam_ref = np.sqrt(c * (t_fold - t2)), lam_ref

    class At:
        time = t2
    return At(), path


def test_the_fold_is_where_the_lambda_squared_line_reaches_zero():
    # a saddle-node: lambda (omega^2 of the softest mode) ~ sqrt(t_fold - t), so lambda^2 is
    # linear in time and two equilibria on it give the fold exactly
    sim, path = _path_near_a_fold(1.25, 4e17, 1.2, 1.24, lam_ref=2e9)
    assert quasistatic._fold_time(sim, path) == pytest.approx(1.25, rel=1e-12)
    # lambda at 0.03 of the stage's first: a fold
    assert quasistatic._at_fold(sim, path)


def test_a_fold_approached_within_microseconds_is_a_fold_though_lambda_is_not_small():
    # lambda still 0.3 of the stage's first, but the line reaches zero 2 minimum steps ahead
    dt = quasistatic.MIN_STEP_S
    sim, path = _path_near_a_fold(1.0 + 2 * dt, 0.09 * 4e16 / (2 * dt), 1.0 - 4 * dt, 1.0, lam_ref=2e8)
    assert path.lam == pytest.approx(0.3 * path.lam_ref)
    assert quasistatic._at_fold(sim, path)
    # the same lambda with the fold far ahead, or a rising lambda: no fold
    far, path_far = _path_near_a_fold(1.1, 0.09 * 4e16 / 0.1, 0.99, 1.0, lam_ref=2e8)
    assert not quasistatic._at_fold(far, path_far)
    path_far.lam_prev = 0.5 * path_far.lam
    assert not quasistatic._at_fold(far, path_far)
