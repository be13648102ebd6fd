"""Batched and unbatched runs give the same results per strip: the engine's batched step (serial
and parallel paths, each strip with its own time step and step count) and whole batched runs
(light, stages, outputs) against the same strips run one at a time."""

import json

import numpy as np
import pytest

from lcetaichi import backend
from lcetaichi.sim.batch import batch_key, group_scenes, run_batch
from lcetaichi.fe.engine import Engine
from lcetaichi.fe.material import MaterialParams
from lcetaichi.fe.mesh import build_strip_mesh
from lcetaichi.sim.runner import run_scene
from lcetaichi.scene.schema import scene_from_dict
from lcetaichi.fe.shapes import buckled_positions


def _strip_state(mesh, b):
    """A different buckled, partly isomerized, moving state for each strip b."""
    x = buckled_positions(mesh, "clamped", 0.1 + 0.05 * b, "down" if b % 2 else "up")
    rng = np.random.default_rng(b)
    v = 1e-3 * rng.standard_normal(x.shape)
    cis = 0.1 * b + 0.2 * mesh.node_X[:, 0] / mesh.length
    return x, v, cis


@pytest.mark.parametrize("serial", [True, False], ids=["serial", "parallel"])
def test_batched_engine_steps_each_strip_as_it_would_alone(cpu64, serial):
    mesh = build_strip_mesh(400e-6, 30e-6, rows=1, aspect=2.0)
    mat = MaterialParams(viscosity=0.5)  # Kelvin-Voigt on: the dissipated sum is per strip too
    clamp = np.concatenate([mesh.left_face, mesh.right_face])
    S = 3
    work = {0: (40, 2e-9), 1: (25, 3e-9), 2: (0, 0.0)}  # strip 2 waits
    batch = Engine(mesh, mat, strips=S)
    for b in range(S):
        x, v, cis = _strip_state(mesh, b)
        view = batch.strip(b)
        view.set_positions(x, v)
        view.set_cis(cis)
        view.set_prescribed(clamp)
        view.compute_forces()
    batch.set_mass_damping(1e4)
    batch.advance_strips(work, serial=serial)
    # each strip alone, one after the other on one single-strip engine (a second Engine in a
    # runtime compiles its kernels afresh: one is enough)
    one = Engine(mesh, mat)
    one.set_mass_damping(1e4)
    for b in range(S):
        x, v, cis = _strip_state(mesh, b)
        one.set_positions(x, v)
        one.set_cis(cis)
        one.set_prescribed(clamp)
        one.compute_forces()
        one.dissipated = 0.0
        n, dt = work[b]
        if n:
            one.advance(n, dt, serial=serial)
        view = batch.strip(b)
        assert np.array_equal(view.positions(), one.positions()), b
        assert np.array_equal(view.velocities(), one.velocities()), b
        assert view.dissipated == one.dissipated, b
        assert view.chunk_report() == one.chunk_report(), b
    x2, v2, _ = _strip_state(mesh, 2)
    v2[clamp] = 0.0
    assert np.array_equal(batch.strip(2).velocities(), v2)  # not advanced


def _aperture(width_um, intensity, **extra):
    """The headline protocol, shortened: a dark relax, 60 ms of light, a short dark stage."""
    return scene_from_dict({
        "name": f"ap{width_um:g}", "strip": {"length_um": 400.0, "prestrain": 0.1, "initial": "down"},
        "mesh": {"rows": 1, "aspect": 2.0},
        "light": {"time_scale": 150, "pass_interval_rad": 0.2},
        "dynamics": {"max_steady_s": 0.05},
        "output": {"render": False, "snapshots": 8},
        "stages": [{"duration": 0.01},
                   {"duration": 0.06, "mask": "aperture", "width_um": width_um,
                    "intensity_mW_cm2": intensity},
                   {"light": "off", "duration": "steady"}],
        **extra})


def _same_run(a_dir, b_dir):
    ta, tb = np.load(a_dir / "trajectory.npz"), np.load(b_dir / "trajectory.npz")
    assert sorted(ta.files) == sorted(tb.files)
    for key in ta.files:
        assert np.array_equal(ta[key], tb[key]), key
    sa = json.loads((a_dir / "summary.json").read_text())
    sb = json.loads((b_dir / "summary.json").read_text())
    for s in (sa, sb):
        s.pop("wall_s"), s.pop("batch", None), s.pop("provenance", None)
        for st in s["stages"]:
            st.pop("wall_s")
    assert sa == sb


def test_batched_runs_equal_the_runs_one_at_a_time(cpu64, tmp_path):
    scenes = [_aperture(200, 150.0), _aperture(300, 60.0), _aperture(600, 20.0)]
    assert len({batch_key(s) for s in scenes}) == 1
    summaries = run_batch(scenes, [tmp_path / f"batch{b}" for b in range(3)], quiet=True)
    assert [s["batch"]["index"] for s in summaries] == [0, 1, 2]
    assert all(s["status"] == "completed" and s["batch"]["strips"] == 3 for s in summaries)
    for b, scene in enumerate(scenes):
        backend.fresh("cpu", 64)  # each run's kernels from the offline cache, as a sweep point's
        run_scene(scene, tmp_path / f"alone{b}", quiet=True)
        _same_run(tmp_path / f"batch{b}", tmp_path / f"alone{b}")
    # the strips did different things (the test compares something)
    assert len({round(s["mid_deflection_um"], 3) for s in summaries}) == 3


def test_a_strip_that_blows_up_fails_alone(cpu64, tmp_path):
    good = _aperture(300, 60.0)
    bad = scene_from_dict({**good.raw, "name": "bad", "mesh": {**good.raw["mesh"], "dt_factor": 3.0}})
    with pytest.warns(RuntimeWarning, match="stability limit"):
        summaries = run_batch([bad, good], [tmp_path / "bad", tmp_path / "good"], quiet=True)
    assert summaries[0]["status"] == "failed" and "mesh.dt_factor" in summaries[0]["message"]
    assert summaries[1]["status"] == "completed"
    backend.fresh("cpu", 64)
    run_scene(good, tmp_path / "alone", quiet=True)
    _same_run(tmp_path / "good", tmp_path / "alone")
    traj = np.load(tmp_path / "bad" / "trajectory.npz")
    assert np.all(np.isfinite(traj["snap_x"])) and np.all(np.isfinite(traj["mid_y"]))


def test_only_scenes_that_share_an_engine_batch_together(cpu64, tmp_path):
    a, b = _aperture(300, 60.0), _aperture(300, 90.0)
    other = scene_from_dict({**a.raw, "mesh": {**a.raw["mesh"], "rows": 2}})
    soft = scene_from_dict({**a.raw, "material": {"shear_modulus_kPa": 400.0}})
    assert group_scenes([a, other, b, soft, a], 2) == [[0, 2], [1], [3], [4]]
    with pytest.raises(ValueError, match="cannot share an Engine"):
        run_batch([a, other], [tmp_path / "a", tmp_path / "b"])


def test_a_batched_sweep_gives_the_rows_of_an_unbatched_one(cpu64, tmp_path):
    from lcetaichi.sim.sweep.definition import load_definition
    from lcetaichi.sim.sweep.runner import run_sweep

    scene = tmp_path / "row.toml"  # the protocol of _aperture, as a file
    scene.write_text(
        'name = "row"\n[strip]\nlength_um = 400.0\nprestrain = 0.1\ninitial = "down"\n'
        '[mesh]\nrows = 1\naspect = 2.0\n[light]\ntime_scale = 150\npass_interval_rad = 0.2\n'
        '[dynamics]\nmax_steady_s = 0.05\n[output]\nrender = false\n'
        '[[stages]]\nduration = 0.01\n'
        '[[stages]]\nduration = 0.06\nmask = "aperture"\nwidth_um = 300.0\nintensity_mW_cm2 = 60.0\n'
        '[[stages]]\nlight = "off"\nduration = "steady"\n')
    grid = ["stages.1.width_um=100,500", "stages.1.intensity_mW_cm2=40,150"]
    rows = {}
    for batch in (1, 3):
        defn = load_definition(scene, grid)
        summary = run_sweep(defn, tmp_path / f"sweep{batch}", workers=1, batch=batch, progress=False)
        assert summary["completed"] == 4 and summary["failed"] == 0, summary["rows"]
        rows[batch] = [{k: v for k, v in r.items() if k != "wall_s"} for r in summary["rows"]]
    assert rows[3] == rows[1]
    strips = [json.loads((tmp_path / "sweep3" / r["point"] / "summary.json").read_text())
              .get("batch", {"strips": 1})["strips"] for r in summary["rows"]]
    assert sorted(strips) == [1, 3, 3, 3]  # 4 points in batches of 3: 3 + 1 (run alone)
