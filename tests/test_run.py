"""End-to-end runs: the CLI writes its files; blow-ups stop with a diagnosis and keep the last
good state; results of a different run are not overwritten."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lcetaichi.errors import RunError
from lcetaichi.sim.runner import run_scene
from lcetaichi.scene.schema import scene_from_dict

ROOT = Path(__file__).resolve().parents[1]


def small_clamped(**mesh):
    return {"name": "small", "strip": {"length_um": 300.0, "prestrain": 0.1},
            "mesh": {"rows": 1, **mesh}, "stages": [{"duration": 0.002}]}


def test_cli_run_writes_summary_and_trajectory(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "lcetaichi", "run", str(ROOT / "scenes" / "free-uniform-cis.toml"),
         "--out", str(out), "--set", "strip.length_um=120", "--set", "mesh.rows=1",
         "--set", "output.render=false"],  # frames: test_scenes_run.py::test_cli_run_with_rendering
        capture_output=True, text=True, cwd=tmp_path, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("initial_state", "final_state", "snapped", "snap_time_s", "snap_time_after_light_s", "light_on_s", "mid_deflection_um",
                "length_ratio", "thickness_ratio", "curvature_rad_per_um", "energies_J_per_m",
                "steps", "wall_s", "scene", "versions"):
        assert key in summary
    assert summary["status"] == "completed"
    assert summary["length_ratio"] == pytest.approx(0.75, rel=0.02)
    assert summary["scene"]["strip"]["length_um"] == 120
    traj = np.load(out / "trajectory.npz")
    for key in ("time", "mid_x", "mid_y", "energy_elastic", "energy_nematic", "energy_kinetic",
                "energy_dissipated", "stage", "snap_time", "snap_x", "snap_cis"):
        assert key in traj.files
    assert traj["snap_x"].shape[1:] == traj["node_X"].shape
    assert np.all(np.isfinite(traj["snap_x"]))


def test_time_step_above_the_limit_warns_then_stops_with_a_diagnosis(tmp_path):
    scene = scene_from_dict(small_clamped(dt_factor=3.0))
    with pytest.warns(RuntimeWarning, match="stability limit"):
        with pytest.raises(RunError, match=r"time step 3x the stability limit: lower mesh.dt_factor"):
            run_scene(scene, tmp_path, quiet=True)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and "mesh.dt_factor" in summary["message"]
    traj = np.load(tmp_path / "trajectory.npz")
    assert len(traj["snap_x"]) >= 1 and np.all(np.isfinite(traj["snap_x"]))
    assert np.all(np.isfinite(traj["mid_y"]))


def test_refuses_to_overwrite_a_different_run(tmp_path):
    run_scene(scene_from_dict(small_clamped()), tmp_path, quiet=True)
    other = small_clamped()
    other["strip"]["prestrain"] = 0.2
    with pytest.raises(RunError, match="--force"):
        run_scene(scene_from_dict(other), tmp_path, quiet=True)
    run_scene(scene_from_dict(other), tmp_path, quiet=True, force=True)
    assert json.loads((tmp_path / "summary.json").read_text())["scene"]["strip"]["prestrain"] == 0.2


def test_arch_gpu_without_a_gpu_is_a_clean_error(tmp_path):
    from lcetaichi.backend import gpu_arch

    if gpu_arch() is not None:
        pytest.skip("this machine has a GPU backend")
    proc = subprocess.run([sys.executable, "-m", "lcetaichi", "run",
                           str(ROOT / "scenes" / "free-uniform-cis.toml"), "--arch", "gpu",
                           "--out", str(tmp_path / "gpu")], capture_output=True, text=True)
    assert proc.returncode == 2 and "--arch cpu" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("preset", ["draft", "standard", "fine", "explicit-draft", "explicit-standard",
                                    "explicit-fine"])
def test_each_preset_runs_a_lit_scene(tmp_path, preset):
    """Every preset's knob values load and run a short lit clamped scene to the end."""
    from lcetaichi.scene.presets import apply_preset
    raw = {"name": "preset-" + preset, "strip": {"length_um": 300.0, "prestrain": 0.1},
           "output": {"render": False},
           "stages": [{"duration": 0.002},
                      {"mask": "aperture", "width_um": 100.0, "intensity_mW_cm2": 45.0, "duration": 0.004},
                      {"light": "off", "duration": 0.002}]}
    scene = scene_from_dict(raw, overrides=apply_preset(preset))
    summary = run_scene(scene, tmp_path / preset, quiet=True)
    assert summary["status"] == "completed"
    assert np.isfinite(summary["mid_deflection_um"])
    # explicit time steps, or equilibria and snap steps
    assert (summary["steps"] if scene.dynamics.solver == "explicit" else summary["newton_steps"]) > 0
    assert summary["scene"]["mesh"]["rows"] == scene.mesh.rows
