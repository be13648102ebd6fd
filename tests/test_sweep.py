"""Sweeps: grid parsing, local workers against a Dask LocalCluster, kill + resume, failed points,
the phase-diagram plot and the shipped sweep definitions.

Every FE point is a short clamped strip with one element row (a couple of seconds each)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lcetaichi import backend
from lcetaichi.cli import main
from lcetaichi.sim.sweep.definition import load_definition, write_definition
from lcetaichi.sim.sweep.grid import SweepError, parse_axis, parse_values
from lcetaichi.sim.sweep.plot import plot_sweep
from lcetaichi.sim.sweep.points import run_point
from lcetaichi.sim.sweep.runner import run_sweep
from lcetaichi.sim.sweep.table import ResultsTable, read_results

ROOT = Path(__file__).resolve().parents[1]
SCENE = """
name = "tiny-sweep"
[strip]
length_um = 300.0
prestrain = 0.1
[mesh]
rows = 1
[output]
render = false
[[stages]]
duration = 0.02
[[stages]]
duration = 0.02
cis_fraction = 0.0
"""
GRID = ["strip.prestrain=0.1,0.2", "stages.1.cis_fraction=0.0,0.05"]


def _scene(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(SCENE)
    return path


def _outcomes(rows):
    """Rows without what depends on the machine (wall time)."""
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    defn = load_definition(_scene(tmp), GRID, preset="draft", sets=["mesh.rows=1"])
    summary = run_sweep(defn, tmp / "sweep", workers=2, progress=False)
    return defn, tmp / "sweep", summary


def test_grid_values():
    assert parse_values("10:160:6") == (10, 40, 70, 100, 130, 160)  # integers stay integers
    assert parse_values("100:700:7") == (100, 200, 300, 400, 500, 600, 700)
    assert parse_values("10:100:4") == (10.0, 40.0, 70.0, 100.0)
    assert parse_values("0:1:4")[1] == pytest.approx(1 / 3) and parse_values("0:1:4")[3] == 1.0
    assert parse_values("0.1:0.3:3") == (0.1, 0.2, 0.3)
    assert parse_values("0.1, 0.2,0.5") == (0.1, 0.2, 0.5)
    assert parse_values("up,down") == ("up", "down")
    assert parse_values("[1, 2]") == (1, 2) and parse_values([0.5, 1]) == (0.5, 1)
    assert parse_values(45.0) == (45.0,)
    axis = parse_axis(" stages.1.width_um = 100:300:3")
    assert axis.key == "stages.1.width_um" and axis.values == (100, 200, 300)
    for bad in ("stages.1.width_um", "=1,2", "a..b=1", "x=1:2:0", "x=1:2:1", "x=1:b:3", "x=1,1", "x=1,,2"):
        with pytest.raises(SweepError):
            parse_axis(bad)


def test_points_and_folders(tmp_path):
    defn = load_definition(_scene(tmp_path), ["strip.prestrain=0.1,0.2", "stages.1.cis_fraction=0:0.05:3"])
    points = defn.points()
    assert defn.size == len(points) == 6
    assert [p.values for p in points[:3]] == [
        {"strip.prestrain": 0.1, "stages.1.cis_fraction": v} for v in (0.0, 0.025, 0.05)]
    assert points[4].folder == "points/0004_strip.prestrain=0.2_stages.1.cis_fraction=0.025"
    assert defn.base_scene["strip"]["length_um"] == 300.0 and defn.base_error is None


def test_local_workers_and_dask_cluster_give_identical_results(local_sweep, tmp_path):
    from distributed import LocalCluster

    defn, out, summary = local_sweep
    assert summary["completed"] == 4 and summary["failed"] == 0, summary["rows"]
    rows = summary["rows"]
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    assert all(r["wall_s"] > 0 and r["final_state"] == "down" for r in rows)
    # the four points differ (the overrides reached the scenes)
    assert len({round(r["mid_deflection_um"], 6) for r in rows}) == 4
    for r in rows:
        s = json.loads((out / r["point"] / "summary.json").read_text())
        assert s["scene"]["strip"]["prestrain"] == r["strip.prestrain"]
        assert s["scene"]["stages"][1]["cis_fraction"] == r["stages.1.cis_fraction"]
        assert s["scene"]["output"]["render"] is False and s["scene"]["mesh"]["rows"] == 1
        assert s["steps"] + s.get("newton_steps", 0) + s.get("dynamic_steps", 0) > 0  # it ran
    try:
        with LocalCluster(processes=False, n_workers=1, threads_per_worker=1,
                          dashboard_address=None) as cluster:
            dask = run_sweep(defn, tmp_path / "dask", scheduler=cluster.scheduler_address,
                             progress=False)
    finally:
        backend.init("cpu", 64)  # Taichi ran on the Dask worker's thread: hand it back
    assert _outcomes(dask["rows"]) == _outcomes(rows)
    assert _outcomes(read_results(tmp_path / "dask")) == _outcomes(read_results(out))
    table = json.loads((tmp_path / "dask" / "results.json").read_text())
    assert table["finished"] == 4 and _outcomes(table["rows"]) == _outcomes(rows)


def test_kill_and_resume_redoes_nothing_finished(tmp_path):
    scene, out = _scene(tmp_path), tmp_path / "sweep"
    cmd = [sys.executable, "-m", "lcetaichi", "sweep", str(scene), *sum((["--grid", g] for g in GRID), []),
           "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    csv_path, deadline = out / "results.csv", time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if csv_path.exists() and len(csv_path.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be killed: " + proc.stderr.read()
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker process
    proc.wait()
    finished = read_results(out)
    assert 1 <= len(finished) < 4
    with open(csv_path, "a") as fh:
        fh.write("3,points/0003_strip.prestrain=0.2_st")  # a line cut short by the kill
    mtimes = {r["index"]: (out / r["point"] / "summary.json").stat().st_mtime_ns for r in finished}

    res = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"{len(finished)} from before, {4 - len(finished)} run now" in res.stderr
    rows = read_results(out)
    assert [r["index"] for r in rows] == [0, 1, 2, 3] and all(r["status"] == "completed" for r in rows)
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 5 and lines[0].startswith("index,point,strip.prestrain")  # no partial line
    for i, mtime in mtimes.items():
        assert (out / rows[i]["point"] / "summary.json").stat().st_mtime_ns == mtime  # not redone
    assert _outcomes([r for r in rows if r["index"] in mtimes]) == _outcomes(finished)
    # resuming a different sweep in the same folder is refused
    other = subprocess.run(cmd[:-4] + ["--grid", "strip.prestrain=0.1,0.3", "--out", str(out), "--resume"],
                           capture_output=True, text=True, timeout=120)
    assert other.returncode == 2 and "different sweep (grid differ)" in other.stderr


def test_invalid_point_is_recorded_as_failed_and_the_rest_complete(tmp_path, capsys):
    # Each value is valid on its own (the grid check passes); one combination is not: a ramp
    # longer than its stage.
    scene, out = _scene(tmp_path), tmp_path / "sweep"
    code = main(["sweep", str(scene), "--grid", "stages.1.duration=0.02,0.01",
                 "--grid", "stages.1.ramp_s=0.0,0.015", "--workers", "1", "--out", str(out), "--quiet"])
    assert code == 1  # finished, with a failed point
    *oks, bad = read_results(out)
    assert len(oks) == 3 and all(ok["status"] == "completed" and ok["error"] is None
                                 and ok["final_state"] == "down" for ok in oks)
    assert bad["status"] == "failed" and bad["snapped"] is None and bad["wall_s"] >= 0
    assert "stages.1.ramp_s = 0.015" in bad["error"] and "out of range" in bad["error"]
    assert "first failure: " in capsys.readouterr().err
    # the same row straight from the function, which never raises for a failed point
    values = {"stages.1.duration": 0.01, "stages.1.ramp_s": 0.015}
    row = run_point(scene, values, tmp_path / "direct")
    assert row["status"] == "failed" and row["error"] == bad["error"]
    assert row["stages.1.ramp_s"] == 0.015


@pytest.mark.parametrize("grid, words", [
    ("strip.prestrian=0.1:0.3:3", ["--grid strip.prestrian:", "unknown key", "did you mean strip.prestrain?"]),
    ("stages.1.cis_fraction=0.05,1.5", ["--grid stages.1.cis_fraction=1.5:", "out of range"]),
    ("stages.1.mask=uniform,aperturee", ["--grid stages.1.mask=aperturee:", 'did you mean "aperture"?']),
    ("stages.5.duration=1,2", ["--grid stages.5.duration=1:", "stages index 5 is not valid"]),
])
def test_a_bad_grid_is_refused_before_any_work(tmp_path, capsys, monkeypatch, grid, words):
    """Every value of every axis is loaded on the scene first: no folder, no worker, no Taichi."""
    import lcetaichi.sim.sweep.cli as sweep_cli

    def no_run(*args, **kwargs):
        raise AssertionError("the sweep started")

    monkeypatch.setattr(sweep_cli, "run_sweep", no_run)
    out = tmp_path / "sweep"
    assert main(["sweep", str(_scene(tmp_path)), "--grid", grid, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("lcetaichi: error: "), err
    for word in words:
        assert word in err[0], err[0]
    assert "(from --set" not in err[0] and not out.exists()


def test_a_base_scene_no_point_can_load_is_refused(tmp_path, capsys):
    assert main(["sweep", str(_scene(tmp_path)), "--grid", "strip.prestrain=0.1,0.2",
                 "--set", "strip.lenght_um=3", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "no point of the sweep can run" in err and "did you mean strip.length_um?" in err


def test_cli_errors_are_one_line(tmp_path, capsys):
    scene = _scene(tmp_path)
    assert main(["sweep", str(scene), "--grid", "strip.prestrain", "--out", str(tmp_path / "a")]) == 2
    assert main(["sweep", str(scene), "--out", str(tmp_path / "a")]) == 2
    assert main(["sweep", str(scene), "--grid", "strip.prestrain=0.1", "--preset", "drat"]) == 2
    assert main(["sweep", "plot", str(tmp_path)]) == 2
    assert main(["sweep", "plot", str(tmp_path), "--grid", "a=1"]) == 2
    assert main(["sweep", str(scene), "--grid", "strip.prestrain=0.1", "--out", str(tmp_path / "a"),
                        "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 6 and all(line.startswith("lcetaichi: error: ") for line in err), err
    assert "did you mean" in err[2] and "not a sweep folder" in err[3] and "nothing to resume" in err[5]


def test_plot_of_a_finished_sweep(local_sweep, tmp_path):
    _, out, _ = local_sweep
    res = plot_sweep(out, tmp_path / "plot")
    assert res["counts"] == {"stayed": 4}
    report = json.loads((tmp_path / "plot" / "phase.json").read_text())
    assert report["x"] == "strip.prestrain" and report["y"] == "stages.1.cis_fraction"
    assert (tmp_path / "plot" / "phase.png").stat().st_size > 1000
    assert len((tmp_path / "plot" / "phase.csv").read_text().splitlines()) == 5


@pytest.mark.parametrize("name, mask, initial", [("sweep-aperture", "aperture", "down"),
                                                 ("sweep-screen", "screen", "up")])
def test_shipped_definitions_and_the_analytic_overlay(tmp_path, name, mask, initial):
    from lcetaichi.analytic.fe_overlay import read_fe_sweep

    defn = load_definition(ROOT / "scenes" / f"{name}.toml")
    assert defn.preset == "explicit-draft" and defn.size == {"sweep-aperture": 56, "sweep-screen": 30}[name]
    assert defn.base_error is None
    assert defn.keys == ["stages.1.intensity_mW_cm2", "stages.1.width_um"]
    assert defn.base_scene["stages"][1]["mask"] == mask and defn.base_scene["strip"]["initial"] == initial
    # a finished table by hand (no FE): snapped in the middle of the grid, one failed point
    out = tmp_path / name
    write_definition(out, defn)
    table = ResultsTable(out / "results.csv", defn.columns())
    table.rewrite([])
    for p in defn.points()[:20]:
        w = p.values["stages.1.width_um"]
        row = {**p.values, "index": p.index, "point": p.folder, "mask": mask, "status": "completed",
               "intensity_mW_cm2": p.values["stages.1.intensity_mW_cm2"], "width_um": w,
               "snapped": 200 < w < 400, "wall_s": 1.0}
        if p.index == 5:
            row.update(status="failed", snapped=None, error="boom")
        table.append(row)
    res = plot_sweep(out, analytic=True, resolution=6)
    assert res["counts"]["pending"] == defn.size - 20 and res["counts"]["failed"] == 1
    analytic = res["report"]["analytic"]
    assert analytic["initial_state"] == initial and analytic["setup"]["mask"] == mask
    assert len(analytic["snap"]) == 6 and any(any(r) for r in analytic["snap"])  # an island
    assert (out / "phase.png").exists() and (out / "phase_analytic.csv").exists()
    fe = read_fe_sweep(out / "results.csv", mask)  # what `analytic phase --fe` reads
    assert fe["width_um"].size == 19 and fe["snapped"].sum() == sum(  # the failed point is dropped
        200 < p.values["stages.1.width_um"] < 400 for p in defn.points()[:20] if p.index != 5)
