"""The ``analytic`` command line, driven through its own argparse parser."""

import argparse
import csv
import json

import numpy as np
import pytest

from lcetaichi.analytic.cli import register
from lcetaichi.analytic.fe_overlay import lit_stage_end, read_fe_final_shape, read_fe_shape, read_fe_sweep


def _run(*argv):
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(list(argv))
    return args.func(args)


def _csv(path):
    with open(path) as fh:
        return list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))


def test_energies_intensity_sweep(tmp_path):
    assert _run("analytic", "energies", "--mask", "aperture", "--width-um", "400",
                "--intensities", "0:60:3", "--elements", "40", "--out", str(tmp_path)) == 0
    rows = _csv(tmp_path / "energies_aperture_intensity.csv")
    assert len(rows) == 3
    assert float(rows[0]["energy_up"]) == pytest.approx(float(rows[0]["energy_down"]), rel=1e-8)
    assert float(rows[2]["energy_up"]) < float(rows[2]["energy_down"])
    meta = json.loads((tmp_path / "energies_aperture_intensity.json").read_text())
    assert meta["inputs"]["setup"]["width_um"] == 400.0
    assert meta["inputs"]["setup"]["prestrain"] == 0.3
    assert meta["inputs"]["free_strip_table_name"] == "fe"  # the shipped FE table by default
    assert meta["inputs"]["free_strip_table"].endswith("free_strip_fe_along.csv")
    assert (tmp_path / "energies_aperture_intensity.png").stat().st_size > 0


def test_energies_width_sweep(tmp_path):
    assert _run("analytic", "energies", "--mask", "screen", "--intensity", "60",
                "--widths", "200:400:2", "--elements", "40", "--table", "laminate",
                "--out", str(tmp_path)) == 0
    assert len(_csv(tmp_path / "energies_screen_width.csv")) == 2
    meta = json.loads((tmp_path / "energies_screen_width.json").read_text())
    assert meta["inputs"]["free_strip_table_name"] == "laminate"
    assert meta["inputs"]["free_strip_table"].endswith("free_strip_along.csv")
    assert meta["inputs"]["setup"]["table"] == "laminate"


def test_shapes_with_fe_overlay(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    # an FE-style trajectory: 3 rows of 51 nodes, mid-surface at reference height 15 um
    X = np.linspace(0, 1000e-6, 51)
    node_X = np.concatenate([np.stack([X, np.full_like(X, y)], 1) for y in (0, 15e-6, 30e-6)])
    x = 0.7 * node_X[:, 0]
    last = np.stack([x, node_X[:, 1] + 200e-6 * np.sin(np.pi * x / 700e-6) ** 2], 1)
    np.savez_compressed(run / "trajectory.npz", snap_x=np.stack([node_X, last]),
                        node_X=node_X, mid_surface=np.arange(51, 102))
    fx, fy = read_fe_final_shape(run)
    assert fy.max() == pytest.approx(200.0, rel=1e-3)
    assert fx.max() == pytest.approx(700.0)
    out = tmp_path / "out"
    assert _run("analytic", "shapes", "--mask", "aperture", "--width-um", "400", "--intensity",
                "60", "--run", str(run), "--elements", "40", "--out", str(out)) == 0
    meta = json.loads((out / "shapes_aperture_400um_60mWcm2.json").read_text())
    for br in ("up", "down"):
        st = meta["states"][br]
        regions = st["small_angle"]["regions"]
        assert [r["lit"] for r in regions] == [False, True, False]
        assert all(r["wavelength_material_um"] > 0 for r in regions)
        assert isinstance(st["large_angle"]["stable"], bool)
    assert meta["fe_run"] == str(run)


def test_shapes_compares_with_the_fe_state_at_the_end_of_the_lit_stage(tmp_path, capsys):
    """The beam model's light is steady: the FE shape to set beside it is the one at the end of
    the lit stage (summary.json), not the last snapshot after a dark stage."""
    run = tmp_path / "run"
    run.mkdir()
    X = np.linspace(0, 1000e-6, 51)
    node_X = np.concatenate([np.stack([X, np.full_like(X, y)], 1) for y in (0, 15e-6, 30e-6)])
    x = 0.7 * node_X[:, 0]
    bump = np.sin(np.pi * x / 700e-6) ** 2
    shapes = [node_X] + [np.stack([x, node_X[:, 1] + a * bump], 1) for a in (100e-6, 200e-6, 300e-6)]
    np.savez_compressed(run / "trajectory.npz", snap_x=np.stack(shapes), node_X=node_X,
                        mid_surface=np.arange(51, 102), snap_time=np.array([0.0, 1.0, 3.0, 5.0]))
    (run / "summary.json").write_text(json.dumps({
        "light_on_s": 0.0, "stages": [{"end_time_s": 0.0}, {"end_time_s": 3.0}, {"end_time_s": 5.0}]}))
    assert lit_stage_end(run) == 3.0
    fx, fy, t = read_fe_shape(run)
    assert t == 3.0 and fy.max() == pytest.approx(200.0, rel=1e-3)  # lit end, not the dark end
    assert read_fe_shape(run, at_s=1.5)[2] == 1.0  # the last at or before the time asked
    assert read_fe_final_shape(run)[1].max() == pytest.approx(300.0, rel=1e-3)
    out = tmp_path / "out"
    assert _run("analytic", "shapes", "--mask", "aperture", "--width-um", "400", "--intensity",
                "60", "--run", str(run), "--elements", "40", "--out", str(out)) == 0
    assert "FE shape: " + str(run) + " at t = 3 s (the end of its lit stage" in capsys.readouterr().out
    assert json.loads((out / "shapes_aperture_400um_60mWcm2.json").read_text())["fe_time_s"] == 3.0
    assert (out / "shapes_aperture_400um_60mWcm2.png").stat().st_size > 0


def test_phase_with_fe_overlay(tmp_path):
    fe = tmp_path / "fe.csv"
    fe.write_text("mask,intensity_mW_cm2,width_um,snapped\naperture,45,300,1\naperture,45,500,0\n"
                  "screen,45,300,1\n")
    assert read_fe_sweep(fe, "aperture")["snapped"].tolist() == [True, False]
    assert _run("analytic", "phase", "--mask", "aperture", "--intensities", "0:60:4",
                "--widths", "200:500:4", "--elements", "30", "--fe", str(fe),
                "--out", str(tmp_path)) == 0
    rows = _csv(tmp_path / "phase_aperture.csv")
    assert len(rows) == 16
    assert {"width_um", "intensity_mW_cm2", "snap", "lowest_eigenvalue"} <= set(rows[0])
    dark = [r for r in rows if float(r["intensity_mW_cm2"]) == 0.0]
    assert all(r["snap"] == "0" for r in dark)
    meta = json.loads((tmp_path / "phase_aperture.json").read_text())
    assert meta["inputs"]["initial_state"] == "down"
    assert meta["island"]["width_min"] is not None
    assert (tmp_path / "phase_aperture.png").stat().st_size > 0


def test_threshold(tmp_path, capsys):
    assert _run("analytic", "threshold", "--mask", "screen", "--width-um", "300",
                "--offset-um", "2", "--end", "60", "--elements", "40", "--out", str(tmp_path)) == 0
    meta = json.loads((tmp_path / "threshold_screen_intensity.json").read_text())
    assert meta["fold"] == pytest.approx(30.3, abs=1.0)
    # printed to 4 significant figures with the unit (the JSON keeps every digit)
    said, second = capsys.readouterr().out.splitlines()[:2]
    assert second.startswith(f"fold: {meta['fold']:.4g} mW/cm²  eigenvalue crossing: "), second
    assert str(meta["fold"]) not in second
    # the threshold is the first of the two the continuation met, and it says which
    first = min(v for v in (meta["fold"], meta["instability"]) if v is not None)
    assert meta["threshold"] == first
    assert said == f"threshold: {first:.4g} mW/cm²: {meta['criterion']}"
    assert ("eigenvalue" in meta["criterion"]) == (first == meta["instability"])
    assert meta["inputs"]["setup"]["offset_um"] == 2.0
    assert meta["inputs"]["free_strip_table_name"] == "fe"


def test_laminate_command(tmp_path):
    table = tmp_path / "free_strip_test.csv"
    assert _run("analytic", "laminate", "--max", "50", "--step", "5", "--write-table", str(table),
                "--out", str(tmp_path)) == 0
    meta = json.loads((tmp_path / "laminate.json").read_text())
    assert 25 <= meta["peak_intensity_mW_cm2"] <= 50
    assert table.exists()


def test_threshold_says_when_the_end_is_beyond_the_table(tmp_path, capsys):
    assert _run("analytic", "threshold", "--end", "300", "--elements", "20", "--out", str(tmp_path)) == 0
    err = capsys.readouterr().err
    assert err.startswith("note: --end 300 mW/cm² is outside the free-strip table's intensities "
                          "(0 to 200 mW/cm²)"), err


def test_values_are_checked_before_any_work(tmp_path):
    """An intensity beyond the free-strip table is refused up front, naming the option."""
    from lcetaichi.args import ArgumentError

    with pytest.raises(ArgumentError, match=r"^--intensities: 300 mW/cm² is outside the free-strip table"):
        _run("analytic", "phase", "--intensities", "0:300:3", "--out", str(tmp_path))
    with pytest.raises(ArgumentError, match=r"^--thickness-um 30 is out of range: must be < --length-um 20 µm"):
        _run("analytic", "shapes", "--width-um", "10", "--intensity", "5", "--length-um", "20",
             "--out", str(tmp_path))
    assert not any(tmp_path.iterdir())
