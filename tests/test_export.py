"""ParaView export reads back with meshio (points, Q9 cells in VTK order, cis data, times in the
.pvd); the trajectory CSV holds every sample.  Synthetic run folder; no FE run."""

import csv
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from lcetaichi import cli
from lcetaichi.io import export
from lcetaichi.fe.mesh import build_strip_mesh
from lcetaichi.io.output import write_json, write_npz


def make_run(folder, snap_t=(0.0, 0.25, 0.5, 0.5)):
    """Snapshots of a sheared strip; the last time repeats (as a stage end does)."""
    mesh = build_strip_mesh(200e-6, 20e-6, rows=2)
    X = mesh.node_X
    snap_t = np.array(snap_t)
    bow = np.sin(np.pi * X[:, 0] / 200e-6)
    snap_x = np.stack([X + np.column_stack([t * X[:, 1], -t * 1e-5 * bow]) for t in snap_t])
    snap_cis = np.stack([np.full(mesh.node_count, t) + 0.1 * (X[:, 0] / 200e-6) for t in snap_t])
    snap_cis[-1] += 0.05  # the repeated time's later snapshot is the one to keep
    time = np.linspace(0.0, 0.5, 11)
    write_npz(folder / "trajectory.npz", time=time, mid_x=0 * time + 1e-4, mid_y=1e-5 - time * 1e-5,
              mid_deflection=-time * 1e-5, stage=np.zeros(11, np.int32),
              energy_elastic=time, energy_nematic=2 * time, energy_kinetic=3 * time,
              energy_dissipated=4 * time, residual=5 * time, snap_time=snap_t, snap_x=snap_x,
              snap_cis=snap_cis, snap_stage=np.zeros(len(snap_t), np.int32), node_X=X,
              elem_nodes=mesh.elem_nodes, grid_shape=np.array(mesh.grid_shape),
              mid_surface=mesh.mid_surface, midspan_node=np.array(mesh.midspan_node))
    write_json(folder / "summary.json", {"name": "synthetic"})
    return mesh, snap_x, snap_cis


def test_vtu_series_reads_back(tmp_path):
    mesh, snap_x, snap_cis = make_run(tmp_path)
    paths = export.write_vtu_series(tmp_path)
    pv = tmp_path / "paraview"
    assert [p.name for p in paths] == ["snap_0000.vtu", "snap_0001.vtu", "snap_0002.vtu", "run.pvd"]
    for n, i in enumerate([0, 1, 3]):  # the repeated time keeps its later snapshot
        m = meshio.read(pv / f"snap_{n:04d}.vtu")
        assert m.points.shape == (mesh.node_count, 3)
        assert np.allclose(m.points[:, :2], snap_x[i]) and np.all(m.points[:, 2] == 0)
        assert np.allclose(m.point_data["cis_fraction"], snap_cis[i])
        assert np.allclose(m.point_data["displacement"][:, :2], snap_x[i] - mesh.node_X)
        (block,) = m.cells
        assert block.type == "quad9" and len(block.data) == mesh.elem_count
    # VTK_BIQUADRATIC_QUAD order: corners counter-clockwise, edge midpoints, centre
    cell = m.cells[0].data[0]
    ref = mesh.node_X[cell]
    corners = ref[:4]
    nxt = np.roll(corners, -1, axis=0)
    area = 0.5 * np.sum(corners[:, 0] * nxt[:, 1] - nxt[:, 0] * corners[:, 1])  # shoelace
    ex, ey = mesh.elem_size
    assert area == pytest.approx(ex * ey)
    assert np.allclose(ref[4:8], 0.5 * (corners + np.roll(corners, -1, axis=0)))
    assert np.allclose(ref[8], corners.mean(axis=0))

    root = ET.parse(pv / "run.pvd").getroot()
    sets = root.find("Collection").findall("DataSet")
    assert [(float(d.get("timestep")), d.get("file")) for d in sets] == [
        (0.0, "snap_0000.vtu"), (0.25, "snap_0001.vtu"), (0.5, "snap_0002.vtu")]
    assert [p.name for p in pv.iterdir() if p.name.endswith(".tmp")] == []


def test_a_shorter_export_removes_the_stale_files(tmp_path):
    make_run(tmp_path, snap_t=(0.0, 0.1, 0.2, 0.3))
    export.write_vtu_series(tmp_path)
    make_run(tmp_path, snap_t=(0.0, 0.1))
    export.write_vtu_series(tmp_path)
    assert sorted(p.name for p in (tmp_path / "paraview").iterdir()) == [
        "run.pvd", "snap_0000.vtu", "snap_0001.vtu"]


def test_trajectory_csv_and_cli(tmp_path):
    make_run(tmp_path)
    assert cli.main(["extract", str(tmp_path), "--what", "csv"], commands=["lcetaichi.io.extract"]) == 0
    with open(tmp_path / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:3] == ["time_s", "stage", "mid_x_um"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (11, 10)
    kinetic = data[:, rows[0].index("energy_kinetic_J_per_m")]
    assert np.allclose(kinetic, 3 * np.linspace(0, 0.5, 11))
    assert np.allclose(data[:, rows[0].index("mid_deflection_um")], -np.linspace(0, 0.5, 11) * 10)
    out = tmp_path / "pv"
    assert cli.main(["extract", str(tmp_path), "--what", "vtu", "--out", str(out)]) == 0
    assert (out / "run.pvd").exists() and len(list(out.glob("snap_*.vtu"))) == 3
