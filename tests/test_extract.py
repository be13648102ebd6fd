"""Extraction reproduces what a run folder holds; the CLI writes CSV, plots (+ JSON) and tables.
A synthetic run folder with known arrays in the layout of recorder.Recorder.arrays; no FE run."""

import csv
import json

import numpy as np
import pytest

from lcetaichi import cli
from lcetaichi.io import extract
from lcetaichi.fe.mesh import build_strip_mesh
from lcetaichi.io.output import write_json, write_npz

L, H = 400e-6, 20e-6


def make_run(folder):
    """Known arrays: 5 snapshots of a strip bowing down, lit-face cis rising along X and time."""
    mesh = build_strip_mesh(L, H, rows=1)
    X = mesh.node_X
    snap_t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    bow = np.sin(np.pi * X[:, 0] / L)
    snap_x = np.stack([X + np.column_stack([0 * bow, -30e-6 * t * bow]) for t in snap_t])
    snap_cis = np.stack([np.clip(0.5 * t * X[:, 0] / L * (1 - X[:, 1] / H), 0, 1) for t in snap_t])
    time = np.linspace(0.0, 2.0, 21)
    arrays = dict(
        time=time, mid_x=200e-6 + 1e-6 * np.sin(time), mid_y=10e-6 - 30e-6 * time,
        mid_deflection=-30e-6 * time, stage=(time > 1.0).astype(np.int32),
        energy_elastic=1e-6 * time, energy_nematic=-2e-7 * time, energy_kinetic=1e-9 * time,
        energy_dissipated=3e-8 * time, residual=np.exp(-time),
        snap_time=snap_t, snap_x=snap_x, snap_cis=snap_cis,
        snap_stage=(snap_t > 1.0).astype(np.int32), node_X=X, elem_nodes=mesh.elem_nodes,
        grid_shape=np.array(mesh.grid_shape), mid_surface=mesh.mid_surface,
        midspan_node=np.array(mesh.midspan_node))
    write_npz(folder / "trajectory.npz", **arrays)
    write_json(folder / "summary.json", {"name": "synthetic", "snap_time_s": None,
                                         "scene": {"name": "synthetic"}})
    return mesh, arrays


@pytest.fixture
def run(tmp_path):
    mesh, arrays = make_run(tmp_path)
    return tmp_path, mesh, arrays


def test_midspan_energies_reproduce_the_stored_arrays(run):
    folder, _, a = run
    m = extract.midspan(folder)
    for key, stored in (("time", "time"), ("x", "mid_x"), ("y", "mid_y"),
                        ("deflection", "mid_deflection"), ("stage", "stage")):
        assert np.array_equal(m[key], a[stored])
    e = extract.energies(folder)
    assert np.array_equal(e["time"], a["time"])
    for key in extract.ENERGY_KEYS:
        assert np.array_equal(e[key], a[key])


def test_surface_is_the_lit_face_space_time_image(run):
    folder, mesh, a = run
    s = extract.surface(folder)
    assert np.array_equal(s["t"], a["snap_time"])
    assert np.array_equal(s["X"], mesh.node_X[mesh.bottom_face, 0])
    assert s["cis"].shape == (5, mesh.grid_shape[0])
    assert np.array_equal(s["cis"], a["snap_cis"][:, mesh.bottom_face])
    assert s["cis"][-1, -1] == pytest.approx(1.0)  # t = 2, X = L, bottom face


def test_shape_at_the_nearest_snapshot(run):
    folder, mesh, a = run
    last = extract.shape(folder)
    assert last["index"] == 4 and last["time"] == 2.0
    near = extract.shape(folder, time=0.6)
    assert near["index"] == 1
    ids = mesh.mid_surface
    assert np.array_equal(near["x"], a["snap_x"][1][ids, 0])
    assert np.array_equal(near["y"], a["snap_x"][1][ids, 1])
    assert np.array_equal(near["S0"], mesh.node_X[ids, 0])
    # theta of y = -A sin(pi S0 / L) with x = S0: atan(-A pi / L cos(pi S0 / L))
    A = 30e-6 * 0.5
    expected = np.arctan(-A * np.pi / L * np.cos(np.pi * near["S0"] / L))
    assert np.allclose(near["theta"], expected, atol=2e-3)


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture
def cli_commands():
    """`lcetaichi ARGV...` with the extract command registered."""
    return lambda argv: cli.main(argv, commands=["lcetaichi.io.extract"])


def test_cli_writes_the_csv(run, cli_commands, tmp_path_factory):
    folder, mesh, a = run
    out = tmp_path_factory.mktemp("out")
    assert cli_commands(["extract", str(folder), "--what", "midspan", "--csv", str(out / "m.csv")]) == 0
    header, rows = read_csv(out / "m.csv")
    assert header == ["time_s", "stage", "mid_x_um", "mid_y_um", "deflection_um"]
    assert np.allclose(rows[:, 0], a["time"])
    assert np.array_equal(rows[:, 1], a["stage"])
    assert np.allclose(rows[:, 2], a["mid_x"] * 1e6, rtol=1e-9)
    assert np.allclose(rows[:, 4], a["mid_deflection"] * 1e6, rtol=1e-9)

    assert cli_commands(["extract", str(folder), "--what", "surface", "--csv", str(out / "s.csv")]) == 0
    header, rows = read_csv(out / "s.csv")
    assert header == ["time_s", "stage", "X_um", "cis_fraction"]
    gx = mesh.grid_shape[0]
    assert rows.shape == (5 * gx, 4)
    assert np.allclose(rows[:, 3].reshape(5, gx), a["snap_cis"][:, :gx])
    assert [p.name for p in out.iterdir() if p.name.endswith(".tmp")] == []


def test_cli_out_dir_writes_csv_plot_and_json(run, cli_commands, tmp_path_factory):
    folder, _, a = run
    out = tmp_path_factory.mktemp("out")
    for what in ("midspan", "surface", "energies", "shape"):
        assert cli_commands(["extract", str(folder), "--what", what, "--out", str(out)]) == 0
        assert (out / f"{what}.csv").exists() and (out / f"{what}.png").stat().st_size > 1000
        data = json.loads((out / f"{what}.json").read_text())
        assert data["what"] == what
    energies = json.loads((out / "energies.json").read_text())
    assert np.allclose(energies["energy_elastic"], a["energy_elastic"])
    header, rows = read_csv(out / "shape.csv")
    assert header == ["S0_um", "x_um", "y_um", "theta_rad", "stretch"]


def test_cli_prints_a_short_table(run, cli_commands, capsys):
    folder, _, _ = run
    assert cli_commands(["extract", str(folder), "--what", "energies"]) == 0
    out = capsys.readouterr().out
    assert "energy_elastic_J_per_m" in out and "of 21 rows" in out
    assert cli_commands(["extract", str(folder), "--what", "shape", "--time", "1.0"]) == 0
    assert "snapshot 2" in capsys.readouterr().out


def test_cli_reports_a_missing_run_folder_as_one_line(tmp_path, cli_commands, capsys):
    assert cli_commands(["extract", str(tmp_path / "nope")]) == cli.EXIT_ERROR
    err = capsys.readouterr().err
    assert "no trajectory.npz" in err and "Traceback" not in err


@pytest.mark.parametrize("time, note", [
    ("99", "note: --time 99 s is after the last snapshot (t = 2 s); using it"),
    ("-1", "note: --time -1 s is before the first snapshot (t = 0 s); using it"),
    ("1.2", None),  # within the snapshots: the nearest, no note
])
def test_cli_says_when_the_time_was_clamped(run, cli_commands, capsys, time, note):
    folder, _, _ = run
    assert cli_commands(["extract", str(folder), "--what", "shape", "--time", time]) == 0
    captured = capsys.readouterr()
    assert captured.err.splitlines() == ([note] if note else [])
    assert ("snapshot 4" if time == "99" else "snapshot 0" if time == "-1" else "snapshot 2") in captured.out


@pytest.mark.parametrize("time", ["nan", "inf"])
def test_cli_refuses_a_time_that_is_not_finite(run, cli_commands, capsys, time):
    folder, _, _ = run
    assert cli_commands(["extract", str(folder), "--what", "shape", "--time", time]) == cli.EXIT_ERROR
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("lcetaichi: error: --time ") and "finite" in err[0]
