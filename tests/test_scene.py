"""Scene loading: defaults, SI conversion, overrides, presets and the error messages."""

import json
import math

import pytest

from lcetaichi.errors import LceError
from lcetaichi.scene.model import Scene, SceneError, Stage
from lcetaichi.scene.presets import PRESETS, apply_preset
from lcetaichi.scene.schema import SCHEMA, STAGE_KEYS, load_scene, scene_from_dict

HEADLINE = """
name = "headline"
[strip]
thickness_um = 30
prestrain = 0.3
[light]
saturation_intensity_mW_cm2 = 16.0
[[stages]]
duration = "steady"
[[stages]]
intensity_mW_cm2 = 45.0
mask = "aperture"
width_um = 300.0
center_um = 503.0
[[stages]]
light = "off"
duration = 2.5
"""


def flat(pairs):
    return [x for pair in pairs for x in pair]


def write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------- defaults and SI


def test_defaults_in_si():
    s = scene_from_dict({})
    assert s.name == "scene" and s.path is None
    assert s.strip.length == pytest.approx(1e-3) and s.strip.thickness == pytest.approx(30e-6)
    assert (s.strip.director_deg, s.strip.boundary, s.strip.prestrain, s.strip.initial) == (0.0, "clamped", 0.3, "down")
    assert s.strip.imperfection is None
    assert s.material.shear_modulus == pytest.approx(570e3) and s.material.bulk_modulus == pytest.approx(28e6)
    assert (s.material.gent_jm, s.material.density, s.material.coupling, s.material.viscosity) == (30.0, 1100.0, 1.27, 0.0)
    assert (s.dynamics.mass_damping_ratio, s.dynamics.mass_scaling, s.dynamics.steady_tolerance) == (1.0, 1.0, 1e-6)
    assert s.dynamics.max_steady is None
    assert (s.mesh.rows, s.mesh.dt_factor, s.mesh.float_bits, s.mesh.aspect) == (4, 0.5, 64, 2.0)
    assert s.light.saturation_intensity == pytest.approx(164.0)  # 16.4 mW/cm^2 = 164 W/m^2
    assert s.light.penetration_depth == pytest.approx(4.56e-6)
    assert (s.light.time_scale, s.light.cis_lifetime, s.light.column_width) == (300.0, 1.0, None)
    assert (s.output.snapshots, s.output.frames, s.output.render) == (40, 40, True)
    # No stages: one dark stage that runs until steady.
    assert s.stages == (Stage(duration=None, light="off", intensity=0.0, mask="uniform", width=None, center=None,
                              intervals=None, ramp=0.0, start_width=None, cis_fraction=None),)
    assert s.stages[0].steady and not s.stages[0].lit


def test_file_stages_and_conversion(tmp_path):
    s = load_scene(write(tmp_path, HEADLINE))
    assert isinstance(s, Scene) and s.name == "headline" and s.path == tmp_path / "scene.toml"
    assert isinstance(s.strip.thickness, float)  # int accepted for a float key
    dark, lit, off = s.stages
    assert dark.steady and dark.light == "off"
    assert lit.light == "on" and lit.lit  # light defaults to on when an intensity is given
    assert lit.intensity == pytest.approx(450.0) and lit.mask == "aperture"
    assert lit.width == pytest.approx(300e-6) and lit.center == pytest.approx(503e-6)
    assert off.duration == 2.5 and not off.lit


def test_name_defaults_to_file_stem(tmp_path):
    assert load_scene(write(tmp_path, "", "aperture-300um.toml")).name == "aperture-300um"
    assert load_scene(write(tmp_path, "", "my scene.toml")).name == "my_scene"


def test_raw_is_defaulted_json_and_round_trips(tmp_path):
    s = load_scene(write(tmp_path, HEADLINE))
    raw = json.loads(json.dumps(s.raw))
    assert raw["strip"]["thickness_um"] == 30.0 and raw["strip"]["imperfection_um"] is None
    assert raw["stages"][1]["light"] == "on" and raw["stages"][0]["duration"] == "steady"
    assert set(raw) == {"name", "stages", *SCHEMA}
    assert set(raw["stages"][0]) == {k.name for k in STAGE_KEYS}
    assert scene_from_dict(raw, overrides=()).stages == s.stages
    assert scene_from_dict(raw).strip == s.strip


def test_director_angles_and_cis_fraction():
    s = scene_from_dict({"strip": {"director": "across"}})
    assert s.strip.director_deg == 90.0
    assert scene_from_dict({"strip": {"director": -45}}).strip.director_deg == -45.0
    s = scene_from_dict({"strip": {"boundary": "free"},
                         "stages": [{"cis_fraction": 0.5}, {"cis_fraction": {"bottom": 1, "top": 0.25}}]})
    assert s.stages[0].cis_fraction == 0.5 and s.stages[1].cis_fraction == (1.0, 0.25)
    assert s.raw["stages"][1]["cis_fraction"] == {"bottom": 1.0, "top": 0.25}


def test_masks_intervals_and_ramps():
    s = scene_from_dict({"stages": [
        {"mask": "intervals", "intensity_mW_cm2": 40, "intervals_um": [[0, 100], [300, 400.5]]},
        {"mask": "material", "intervals_um": [[0, 100]], "intensity_mW_cm2": 40},
        {"mask": "material", "width_um": 200, "intensity_mW_cm2": 40},
        {"mask": "screen", "width_um": 500, "start_width_um": 100, "ramp_s": 1.0, "duration": 2.0,
         "intensity_mW_cm2": 40},
    ]})
    assert flat(s.stages[0].intervals) == pytest.approx([0.0, 1e-4, 3e-4, 4.005e-4])
    assert s.raw["stages"][0]["intervals_um"] == [[0.0, 100.0], [300.0, 400.5]]
    assert s.stages[2].width == pytest.approx(2e-4)
    assert (s.stages[3].ramp, s.stages[3].start_width) == (1.0, pytest.approx(1e-4))


# ---------------------------------------------------------------------------- overrides, presets


def test_overrides_dotted_lists_and_append(tmp_path):
    path = write(tmp_path, HEADLINE)
    s = load_scene(path, ["strip.prestrain=0.1", "stages.0.duration=2.0", "mesh.rows=8", "name=foo",
                          "stages.1.mask=intervals", "stages.1.intervals_um=[[0,100],[300,400]]",
                          "stages.3.duration=1.5", "strip.boundary=pinned", "output.render=false"])
    assert s.strip.prestrain == 0.1 and s.mesh.rows == 8 and s.name == "foo"
    assert s.stages[0].duration == 2.0 and s.strip.boundary == "pinned" and s.output.render is False
    assert s.stages[1].mask == "intervals" and flat(s.stages[1].intervals) == pytest.approx([0, 1e-4, 3e-4, 4e-4])
    assert len(s.stages) == 4 and s.stages[3].duration == 1.5
    # The file itself is untouched by overrides.
    assert load_scene(path).strip.prestrain == 0.3


def test_override_on_a_scene_without_stages():
    s = scene_from_dict({}, overrides=["stages.0.intensity_mW_cm2=20", "stages.0.duration=1"])
    assert len(s.stages) == 1 and s.stages[0].lit and s.stages[0].intensity == pytest.approx(200.0)


def test_override_data_is_not_mutated():
    data = {"strip": {"prestrain": 0.2}}
    scene_from_dict(data, overrides=["strip.prestrain=0.1"])
    assert data == {"strip": {"prestrain": 0.2}}


@pytest.mark.parametrize("override, words", [
    ("strip.prestrainn=0.1", ["--set strip.prestrainn", "did you mean strip.prestrain?"]),
    ("strip.prestrain=1.5", ["--set strip.prestrain", "strip.prestrain = 1.5", ">= 0 and < 1"]),
    ("stages.7.duration=1", ["--set stages.7.duration=1", "from 0 to 3"]),
    ("stages.x.duration=1", ["--set stages.x.duration=1", "from 0 to 3"]),
    ("strip.thickness_um.x=1", ["--set strip.thickness_um.x=1", "strip.thickness_um is not a table"]),
    ("strip.length_um.x=1", ["(from --set strip.length_um.x)", "strip.length_um = {x = 1}", "wrong type (table)"]),
    ("mesh.rows", ["--set mesh.rows", "KEY=VALUE"]),
    ("mesh.rows=eight", ["--set mesh.rows", 'mesh.rows = "eight"', "an integer >= 1 and <= 64"]),
])
def test_bad_overrides(tmp_path, override, words):
    path = write(tmp_path, HEADLINE)
    with pytest.raises(SceneError) as info:
        load_scene(path, [override])
    message = str(info.value)
    assert message.startswith(str(path) + ":")
    for word in words:
        assert word in message


def test_presets():
    assert set(PRESETS) == {"draft", "standard", "fine", "explicit-draft", "explicit-standard", "explicit-fine"}
    default = scene_from_dict({})
    # quasi-static at the full bulk modulus, the light at the physical clock; standard and
    # fine with long elements (the energies converge with the rows, not the element length)
    for name, rows, aspect, explicit_rows in (("draft", 2, 2.0, 2), ("standard", 4, 4.0, 3),
                                              ("fine", 6, 4.0, 4)):
        scene = scene_from_dict({}, overrides=apply_preset(name))
        assert (scene.mesh.rows, scene.mesh.aspect) == (rows, aspect)
        assert scene.dynamics.solver == "quasistatic" and scene.dynamics.bulk_scaling == 1.0
        assert scene.dynamics.cis_step == default.dynamics.cis_step
        explicit = scene_from_dict({}, overrides=apply_preset("explicit-" + name))
        assert explicit.mesh.rows == explicit_rows and explicit.dynamics.solver == "explicit"
    fine = scene_from_dict({}, overrides=apply_preset("explicit-fine"))
    # explicit-fine is the explicit speed-accuracy table's reference: every knob at its accurate default
    assert (fine.mesh, fine.light, fine.dynamics) == (default.mesh, default.light, default.dynamics)
    draft = scene_from_dict({}, overrides=apply_preset("explicit-draft"))
    assert draft.dynamics.bulk_scaling == 0.2 and draft.light.time_scale == 150.0
    # The user's --set comes after the preset and wins.
    assert scene_from_dict({}, overrides=apply_preset("fine") + ["mesh.rows=3"]).mesh.rows == 3
    with pytest.raises(SceneError, match=r'"drft".*did you mean "draft".*"standard"'):
        apply_preset("drft")


# ---------------------------------------------------------------------------- bad scenes

BAD_SCENES = {
    # id: (file text, words every message must contain besides the file name)
    "unknown_key": ("[strip]\nthicknes_um = 30.0\n", ["strip.thicknes_um", "did you mean strip.thickness_um?"]),
    "unknown_section": ("[strp]\nthickness_um = 30.0\n", ["[strp]", "did you mean [strip]?"]),
    "negative_thickness": ("[strip]\nthickness_um = -3.0\n",
                           ["strip.thickness_um = -3.0", "out of range", "> 0", "micrometres"]),
    "thickness_above_length": ("[strip]\nthickness_um = 2000.0\nlength_um = 1000.0\n",
                               ["strip.thickness_um = 2000.0", "< strip.length_um = 1000"]),
    "prestrain_one": ("[strip]\nprestrain = 1.0\n", ["strip.prestrain = 1.0", ">= 0 and < 1"]),
    "rows_zero": ("[mesh]\nrows = 0\n", ["mesh.rows = 0", ">= 1 and <= 64"]),
    "rows_float": ("[mesh]\nrows = 4.0\n", ["mesh.rows = 4.0", "wrong type (float)", "an integer >= 1 and <= 64"]),
    "bool_as_number": ("[strip]\nprestrain = true\n", ["strip.prestrain = true", "wrong type (boolean)", ">= 0 and < 1"]),
    "wrong_choice": ('[strip]\nboundary = "pined"\n',
                     ['strip.boundary = "pined"', 'did you mean "pinned"?', '"clamped", "pinned" or "free"']),
    "nan": ("[mesh]\ndt_factor = nan\n", ["mesh.dt_factor = nan", "not a finite number", "> 0 and <= 10"]),
    "inf_intensity": ("[[stages]]\nintensity_mW_cm2 = inf\n",
                      ["stages.0.intensity_mW_cm2 = inf", "not a finite number", "<= 1e+07 (mW/cm^2)"]),
    "bulk_below_shear": ("[material]\nbulk_modulus_MPa = 0.5\n",
                         ["material.bulk_modulus_MPa = 0.5", "> material.shear_modulus_kPa = 570"]),
    "director_angle": ("[strip]\ndirector = 270\n", ["strip.director = 270.0", '"along", "across" or a number >= -180']),
    "float_bits": ("[mesh]\nfloat_bits = 16\n", ["mesh.float_bits = 16", "one of 32 or 64"]),
    "missing_width": ('[[stages]]\nmask = "aperture"\nintensity_mW_cm2 = 45.0\n',
                      ["stages.0.width_um is missing", '"aperture"', "> 0 (micrometres)"]),
    "width_without_mask": ("[[stages]]\nwidth_um = 300.0\nintensity_mW_cm2 = 45.0\n",
                           ["stages.0.width_um = 300.0", "mask is not", '"aperture"']),
    "missing_intervals": ('[[stages]]\nmask = "intervals"\n', ["stages.0.intervals_um is missing", "a < b"]),
    "interval_reversed": ('[[stages]]\nmask = "intervals"\nintervals_um = [[0, 100], [400, 300]]\n',
                          ["stages.0.intervals_um.1 = [400, 300]", "a >= b", "a < b (micrometres)"]),
    "unknown_stage_key": ('[[stages]]\nduration = 1.0\n[[stages]]\nwidht_um = 3\n',
                          ["stages.1.widht_um", "did you mean stages.1.width_um?"]),
    "stage_not_table": ("stages = [1, 2]\n", ["stages.0 = 1", "a table, written [[stages]]"]),
    "stages_single_table": ("[stages]\nduration = 1.0\n", ["stages = {duration = 1.0}", "[[stages]] (not [stages])"]),
    "bad_duration": ('[[stages]]\nduration = "forever"\n', ['stages.0.duration = "forever"', '"steady" or a number > 0']),
    "ramp_longer_than_stage": ("[[stages]]\nduration = 1.0\nramp_s = 2.0\n",
                               ["stages.0.ramp_s = 2.0", "<= stages.0.duration = 1"]),
    "cis_fraction_table": ("[[stages]]\ncis_fraction = {bottom = 0.5, top = 1.5}\n",
                           ["stages.0.cis_fraction.top = 1.5", ">= 0 and <= 1"]),
    "frames_negative": ("[output]\nframes = -1\n", ["output.frames = -1", ">= 0 and <= 10000"]),
    "render_int": ("[output]\nrender = 1\n", ["output.render = 1", "true or false"]),
    "section_not_table": ("strip = 3\n", ["strip = 3", "a table, written [strip]"]),
    "name_dotdot": ('name = "../escape"\n', ['name = "../escape"', 'no "/", no ".."']),
    "name_absolute": ('name = "/tmp/x"\n', ['name = "/tmp/x"', "letters, digits"]),
    "name_space": ('name = "a b"\n', ['name = "a b"', "letters, digits"]),
    "malformed": ("[strip]\nthickness_um = \n", ["malformed TOML", "line 2, column"]),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_messages(tmp_path, case):
    text, words = BAD_SCENES[case]
    path = write(tmp_path, text, f"{case}.toml")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(SceneError, match="nothere.toml: scene file not found"):
        load_scene(tmp_path / "nothere.toml")
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path)
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SceneError, match="binary.toml: not a UTF-8"):
        load_scene(path)


def test_scene_error_is_a_value_error_and_lce_error():
    with pytest.raises(ValueError):
        scene_from_dict({"mesh": {"rows": 0}})
    with pytest.raises(LceError, match=r"^<dict>: mesh.rows = 0"):
        scene_from_dict({"mesh": {"rows": 0}})


def test_every_schema_key_default_is_valid():
    # The defaults go through the same validation; this pins the table of defaults.
    s = scene_from_dict({})
    for section, keys in SCHEMA.items():
        for key in keys:
            assert s.raw[section][key.name] == key.default
    assert math.isfinite(s.dynamics.steady_tolerance)


def test_a_scene_with_several_errors_reports_them_all_at_once():
    bad = {"strip": {"length_um": -5}, "light": {"mask_edge": "soft"},
           "stages": [{"duration": 1.0}, {"mask": "aperture"}]}
    with pytest.raises(SceneError) as caught:
        scene_from_dict(bad, source="bad.toml")
    text = str(caught.value)
    assert text.startswith("bad.toml: 3 errors: ") and "\n" not in text
    for key in ("strip.length_um = -5", 'light.mask_edge = "soft"', "stages.1.width_um is missing"):
        assert key in text
    assert len(caught.value.errors) == 3
    with pytest.raises(SceneError) as one:  # a single error reads as before
        scene_from_dict({"strip": {"length_um": -5}}, source="bad.toml")
    assert str(one.value).startswith("bad.toml: strip.length_um = -5")
