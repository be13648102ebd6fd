"""The Python API (docs/api.md): ``import lcetaichi`` is silent and Taichi-free; lcetaichi.run
then lcetaichi.load_run round trip; overrides as a dict or a list; one-line errors; the units
that trajectory.npz records."""

import json
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest

import lcetaichi
from lcetaichi import api
from lcetaichi.errors import LceError
from lcetaichi.io.output import write_npz
from lcetaichi.io.results import UNITS, UNITS_KEY, ResultsError, with_units
from lcetaichi.scene.model import SceneError
from lcetaichi.scene.overrides import toml_value
from lcetaichi.scene.schema import load_scene, scene_from_dict

# a 200 um clamped strip, one element through the thickness, 5 ms dark + 5 ms prescribed cis
SCENE = """
name = "api-tiny"
[strip]
length_um = 200.0
prestrain = 0.1
[mesh]
rows = 2
[output]
render = false
[[stages]]
duration = 0.005
[[stages]]
duration = 0.005
cis_fraction = {bottom = 0.05, top = 0.0}
"""
SETS = ["mesh.rows=1", "dynamics.max_steady_s=0.005"]


def python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


def test_import_is_silent_and_starts_neither_taichi_nor_matplotlib():
    proc = python("import lcetaichi")
    assert proc.returncode == 0 and proc.stdout == "" and proc.stderr == ""
    # touching the API names, and a scene error from run, still import neither
    proc = python("import sys, lcetaichi\n"
                  "lcetaichi.run, lcetaichi.load_run, lcetaichi.Run\n"
                  "try:\n    lcetaichi.run('no-such-scene.toml')\n"
                  "except lcetaichi.errors.LceError as e:\n    print('error:', e)\n"
                  "print(sorted(m for m in ('taichi', 'matplotlib') if m in sys.modules))")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert proc.stdout.splitlines() == ["error: no-such-scene.toml: scene file not found", "[]"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A TOML scene run with a preset and list overrides into the default (temporary) folder."""
    path = tmp_path_factory.mktemp("scene") / "api-tiny.toml"
    path.write_text(SCENE)
    run = lcetaichi.run(path, preset="draft", overrides=SETS, quiet=True)
    yield path, run
    shutil.rmtree(run.folder, ignore_errors=True)


def test_run_then_load_run_round_trips(tiny_run):
    path, run = tiny_run
    folder = run.folder
    assert folder.parent == Path(tempfile.gettempdir()) and folder.name.startswith("lcetaichi-api-tiny-")
    back = lcetaichi.load_run(folder)
    assert isinstance(back, lcetaichi.Run) and back.folder == folder
    assert back.summary == run.summary == json.loads((folder / "summary.json").read_text())
    assert back.summary["status"] == "completed"
    scene = back.summary["scene"]
    assert scene["mesh"]["rows"] == 1 and scene["dynamics"]["solver"] == "quasistatic"  # list sets after draft
    with np.load(folder / "trajectory.npz") as a:
        m = back.midspan()
        assert set(m) == {"time_s", "stage", "x_um", "y_um", "deflection_um"}
        assert np.array_equal(m["time_s"], a["time"]) and np.array_equal(m["stage"], a["stage"])
        for key, stored in (("x_um", "mid_x"), ("y_um", "mid_y"), ("deflection_um", "mid_deflection")):
            assert np.array_equal(m[key], a[stored] * 1e6), key
        s = back.snapshots()
        assert np.array_equal(s["x_um"], a["snap_x"][..., 0] * 1e6)
        assert np.array_equal(s["y_um"], a["snap_x"][..., 1] * 1e6)
        assert np.array_equal(s["cis_fraction"], a["snap_cis"]) and np.array_equal(s["time_s"], a["snap_time"])
        gx = int(a["grid_shape"][0])
        f = back.surface()
        assert f["cis_fraction"].shape == (len(a["snap_time"]), gx)
        assert np.array_equal(f["X_um"], a["node_X"][:gx, 0] * 1e6)
    e = back.energies()
    assert set(e) == {"time_s", "stage"} | {f"{k}_mJ_cm3" for k in back.summary["energy_density_mJ_cm3"]}
    for key, value in back.summary["energy_density_mJ_cm3"].items():
        assert e[f"{key}_mJ_cm3"][-1] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    shape = back.shape()
    assert shape["S0_um"][-1] == pytest.approx(200.0) and shape["index"] == len(s["time_s"]) - 1
    text = repr(back)
    assert text.startswith("Run('api-tiny', completed, down -> down") and str(folder) in text


def test_every_recorded_array_has_a_unit(tiny_run):
    _, run = tiny_run
    assert set(run.arrays) <= set(UNITS), "add the unit of a new trajectory.npz array to io/results.UNITS"
    assert UNITS_KEY not in run.arrays and run.units == {k: UNITS[k] for k in run.arrays}


def test_the_run_writes_its_units_into_trajectory_npz(tiny_run):
    _, run = tiny_run
    with np.load(run.folder / "trajectory.npz", allow_pickle=False) as a:
        assert json.loads(str(a[UNITS_KEY])) == {k: UNITS[k] for k in a.files if k != UNITS_KEY}


def test_a_dict_scene_with_dict_overrides_runs_into_out(tmp_path):
    data = tomllib.loads(SCENE)
    run = lcetaichi.run(data, out=tmp_path / "out", quiet=True,
                        overrides={"mesh.rows": 1, "dynamics.max_steady_s": 0.005, "name": "from-dict",
                                   "stages.1.cis_fraction": {"bottom": 0.04, "top": 0.0}})
    assert run.folder == tmp_path / "out" and run.name == "from-dict"
    assert run.summary["scene"]["stages"][1]["cis_fraction"] == {"bottom": 0.04, "top": 0.0}
    assert run.summary["scene"]["mesh"]["rows"] == 1


def test_dict_and_list_overrides_give_the_same_scene(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENE)
    as_dict = {"strip.prestrain": 0.12, "output.render": True, "name": "renamed",
               "stages.1.cis_fraction": {"bottom": 0.05, "top": 0.01}, "stages.0.duration": 1,
               "dynamics.max_steady_s": np.float64(0.25)}
    sets = api.override_list(as_dict)
    assert sets[0] == "strip.prestrain=0.12" and sets[1] == "output.render=true"
    by_dict = api._scene(path, sets)
    by_list = load_scene(path, ["strip.prestrain=0.12", "output.render=true",
                                "name='renamed'", "stages.1.cis_fraction={bottom=0.05, top=0.01}",
                                "stages.0.duration=1", "dynamics.max_steady_s=0.25"])
    assert by_dict.raw == by_list.raw and by_dict.name == "renamed"
    # a loaded Scene with overrides is rebuilt from its raw echo
    again = api._scene(load_scene(path), sets)
    assert again.raw == by_list.raw
    assert api._scene(by_list, []) is by_list
    for value in ([1.5, 2], {"a": [True, "x"]}, float("inf"), -3, "µm ü \n tab\t 'q' \"qq\" \\"):
        assert tomllib.loads("v = " + toml_value(value))["v"] == value


@pytest.mark.parametrize("call, words", [
    (lambda d: lcetaichi.run(d / "missing.toml"), ("missing.toml", "scene file not found")),
    (lambda d: lcetaichi.run(42), ("scene_or_path", "not int")),
    (lambda d: lcetaichi.run({"strip": {"length_um": -1}}), ("<dict>", "strip.length_um")),
    (lambda d: lcetaichi.run({}, overrides={"strip.lenght_um": 1}), ("lenght_um",)),
    (lambda d: lcetaichi.run({}, overrides=5), ("overrides", "not int")),
    (lambda d: lcetaichi.run({}, overrides={"strip.prestrain": object()}), ("not a scene value",)),
    (lambda d: lcetaichi.run({}, preset="quick"), ("quick", "draft")),
    (lambda d: lcetaichi.run({}, arch="tpu"), ("arch", "'cpu' or 'gpu'")),
    (lambda d: lcetaichi.load_run(d / "nope"), ("nope", "no such folder")),
    (lambda d: lcetaichi.load_run(d), ("no trajectory.npz",)),
])
def test_user_errors_are_one_line_lce_errors(tmp_path, call, words):
    with pytest.raises(LceError) as info:
        call(tmp_path)
    text = str(info.value)
    assert "\n" not in text and all(w in text for w in words), text


def test_units_are_stored_readable_without_pickle_and_read_back(tmp_path):
    arrays = {"time": np.linspace(0, 1, 5), "stage": np.zeros(5, np.int32), "mid_x": np.zeros(5),
              "mid_y": np.zeros(5), "mid_deflection": np.zeros(5), "node_X": np.zeros((3, 2)),
              "snap_time": np.zeros(0), "snap_x": np.zeros(0), "snap_stage": np.zeros(0, np.int32),
              "snap_cis": np.zeros(0), "mid_surface": np.arange(3), "elem_nodes": np.zeros((0, 9), int),
              "extra": np.ones(2)}
    write_npz(tmp_path / "trajectory.npz", **with_units(arrays))
    with np.load(tmp_path / "trajectory.npz", allow_pickle=False) as a:
        units = json.loads(str(a[UNITS_KEY]))
    assert units == {k: UNITS[k] for k in arrays if k != "extra"} and units["time"] == "s"
    run = lcetaichi.load_run(tmp_path)
    assert UNITS_KEY not in run.arrays and run.units == units and run.summary == {}
    assert run.snapshots()["x_um"].shape == (0, 3)
    assert repr(run).startswith(f"Run({tmp_path.name!r}, no summary, 5 samples over 0..1 s, 0 snapshots")
    # a file whose units the API cannot convert says so instead of mislabelling the numbers
    run.units["mid_y"] = "um"
    with pytest.raises(ResultsError, match="mid_y in 'um'"):
        run.midspan()
