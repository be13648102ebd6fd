"""The free-strip command: argument handling, table format, and the calibrated FE curve."""

import argparse
import json

import numpy as np
import pytest

from lcetaichi.sim import freestrip
from lcetaichi.analytic.free_strip import load_free_strip_table


def parser():
    p = argparse.ArgumentParser(prog="lcetaichi")
    freestrip.register(p.add_subparsers(dest="command"))
    return p


def test_register_defaults_and_options():
    args = parser().parse_args(["free-strip"])
    assert args.func is freestrip._cmd_free_strip
    assert args.director == "along" and args.rows == freestrip.DEFAULT_ROWS
    assert args.intensities == list(freestrip.DEFAULT_INTENSITIES)
    assert args.incidence == "normal"
    args = parser().parse_args(["free-strip", "--director", "across", "--intensities", "0,12.5, 40",
                                "--rows", "2", "--out", "x", "--set", "light.penetration_depth_um=5"])
    assert (args.director, args.intensities, args.rows, args.out) == ("across", [0.0, 12.5, 40.0], 2, "x")
    assert args.set == ["light.penetration_depth_um=5"]


def test_cli_registration():
    from lcetaichi import cli

    args = cli.build_parser(commands=["lcetaichi.sim.freestrip"]).parse_args(["free-strip", "--rows", "3"])
    assert args.rows == 3 and callable(args.func)


@pytest.mark.parametrize("bad", ["a,b", "-1,2", "", "nan"])
def test_bad_intensity_list_is_a_usage_error(bad, capsys):
    with pytest.raises(SystemExit):
        parser().parse_args(["free-strip", "--intensities", bad])
    assert "intensities" in capsys.readouterr().err


def test_scene_records_parameters():
    scene = freestrip.free_strip_scene("across", 3, 250.0, ["light.saturation_intensity_mW_cm2=20"])
    assert scene.strip.boundary == "free" and scene.strip.director_deg == 90.0
    assert scene.mesh.rows == 3 and scene.strip.length == pytest.approx(250e-6)
    par = freestrip.parameters(scene, "normal", 1e-3)
    assert par["saturation_intensity_mW_cm2"] == 20.0 and par["mesh_rows"] == 3
    for key in ("coupling", "penetration_depth_um", "time_scale", "incidence", "mesh_rows"):
        assert key in par


def test_table_is_what_the_beam_model_reads(tmp_path):
    rows = [{"intensity_mW_cm2": i, "length_ratio": 1 - 0.001 * i, "thickness_ratio": 1 + 0.001 * i,
             "curvature_rad_per_um": 1e-4 * i * np.exp(-i / 40), "curvature_per_current_rad_per_um": 1e-4 * i}
            for i in (0.0, 20.0, 40.0, 80.0)]
    result = {"rows": rows, "profiles": [], "parameters": {"coupling": 1.27, "incidence": "normal"}}
    path = tmp_path / "t.csv"
    path.write_text(freestrip.table_text(result))
    table = load_free_strip_table(path)
    assert table.props(40.0).curvature_rad_per_um == pytest.approx(rows[2]["curvature_rad_per_um"])
    assert any("coupling = 1.27" in h for h in table.header)


@pytest.mark.slow
def test_calibrated_free_strip_curve(tmp_path):
    """Rows 4 at the scene defaults: small curvature in the dark and when saturated, a peak in
    between at the calibration target, and the saturated ratios approached at 150 mW/cm^2."""
    scene = freestrip.free_strip_scene("along", 4, 300.0)
    result = freestrip.free_strip_curve(scene, [0.0, 20.0, 40.0, 80.0, 150.0])
    by = {r["intensity_mW_cm2"]: r for r in result["rows"]}
    k = {i: r["curvature_rad_per_um"] for i, r in by.items()}
    assert all(r["converged"] for r in result["rows"])
    assert abs(k[0.0]) < 1e-6
    assert k[40.0] > k[20.0] and k[40.0] > k[80.0] and k[80.0] > k[150.0]
    assert k[40.0] == pytest.approx(6.4e-3, rel=0.1)
    assert k[150.0] < 0.5 * k[40.0]
    assert by[150.0]["length_ratio"] == pytest.approx(0.75, rel=0.1)
    assert by[150.0]["thickness_ratio"] == pytest.approx(1.33, rel=0.1)
    paths = freestrip.write_outputs(result, tmp_path, "fs")
    assert [p.name for p in paths] == ["fs.csv", "fs.json", "fs.png"]
    data = json.loads(paths[1].read_text())
    assert data["parameters"]["mesh_rows"] == 4
    prof = data["profiles"][2]
    assert prof["cis_fraction"][0] > prof["cis_fraction"][-1]  # lit face isomerized most
    assert load_free_strip_table(paths[0]).props(40.0).curvature_rad_per_um == pytest.approx(k[40.0])
