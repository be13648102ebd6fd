"""The plain-numpy reference (lcetaichi.fe.reference) against the Taichi engine: forces, energies
and 100 leapfrog steps agree to round-off in float64.  The reference is an independent
implementation of SPEC section 2, so this is the engine's force oracle."""

import numpy as np
import pytest

from lcetaichi import backend
from lcetaichi.fe.engine import Engine
from lcetaichi.fe.material import MaterialParams
from lcetaichi.fe.mesh import build_strip_mesh
from lcetaichi.fe.reference import ReferenceStrip
from lcetaichi.fe.shapes import buckled_positions
from lcetaichi.fe.stability import stable_time_step


@pytest.fixture(autouse=True)
def cpu64():
    backend.ensure("cpu", 64)
    yield


def deformed_state(mesh, seed):
    """A random but valid (J > 0, far from Gent lock-up) deformed state and cis field."""
    rng = np.random.default_rng(seed)
    F = np.array([[1.06, 0.15], [-0.08, 0.94]])
    x = mesh.node_X @ F.T + rng.normal(scale=0.04 * mesh.node_spacing, size=mesh.node_X.shape)
    cis = rng.uniform(0.0, 1.0, mesh.node_count)
    v = rng.normal(scale=1e-2, size=mesh.node_X.shape)
    return x, v, cis


def rel_max(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize("director_deg", [0.0, 30.0])
def test_forces_and_energies_match_reference(director_deg):
    mat = MaterialParams(director_rad=np.deg2rad(director_deg))
    mesh = build_strip_mesh(90e-6, 30e-6, 3)
    eng, ref = Engine(mesh, mat), ReferenceStrip(mesh, mat)
    x, _, cis = deformed_state(mesh, seed=int(director_deg) + 1)
    eng.set_cis(cis)
    eng.set_positions(x)
    f_ref = ref.forces(x, cis)
    err = rel_max(eng.forces(), f_ref)
    assert err < 1e-10, f"engine forces differ from the reference by {err:.2e} (relative)"
    e = eng.energies()
    elastic, nematic = ref.energy(x, cis)
    assert e["energy_elastic"] == pytest.approx(elastic, rel=1e-10)
    assert e["energy_nematic"] == pytest.approx(nematic, rel=1e-10)
    assert abs(nematic) > 1e-3 * abs(elastic)  # the nematic term is really exercised


def test_kelvin_voigt_forces_match_reference():
    mat = MaterialParams(viscosity=0.05, director_rad=np.deg2rad(30.0))
    mesh = build_strip_mesh(60e-6, 30e-6, 2)
    eng, ref = Engine(mesh, mat), ReferenceStrip(mesh, mat)
    x, v, cis = deformed_state(mesh, seed=5)
    v = 100.0 * v  # ~1 m/s over a 15 um element: a viscous stress ~ 5 % of the elastic one
    eng.set_cis(cis)
    eng.set_positions(x, v)
    f_elastic = ref.forces(x, cis, np.zeros_like(v))
    f_ref = ref.forces(x, cis, v)
    assert rel_max(f_ref, f_elastic) > 1e-3  # the viscous force is not negligible here
    err = rel_max(eng.forces(), f_ref)
    assert err < 1e-10, f"engine Kelvin-Voigt forces differ by {err:.2e} (relative)"


@pytest.mark.parametrize("serial", [True, False])
def test_hundred_steps_match_reference(serial):
    """A clamped, buckled strip with random cis and a seeded velocity field, mass damping on:
    100 leapfrog steps of the engine equal 100 steps of the reference."""
    mat = MaterialParams(director_rad=np.deg2rad(30.0))
    mesh = build_strip_mesh(150e-6, 30e-6, 2)
    eng, ref = Engine(mesh, mat), ReferenceStrip(mesh, mat)
    rng = np.random.default_rng(11)
    x0 = buckled_positions(mesh, "clamped", 0.1, "down")
    cis = rng.uniform(0.0, 0.5, mesh.node_count)
    clamped = np.concatenate([mesh.left_face, mesh.right_face])
    v0 = rng.normal(scale=0.05, size=x0.shape)
    v0[clamped] = 0.0
    eng.set_cis(cis)
    eng.set_positions(x0, v0)
    eng.set_prescribed(clamped)
    eng.compute_forces()
    dt = 0.5 * stable_time_step(eng)["dt_limit"]
    gamma = 0.01 / dt  # velocities decay by 1 % a step: the damping clearly acts
    eng.set_mass_damping(gamma)

    eng.advance(100, dt, serial=serial)
    x_ref, v_ref, _ = ref.advance(x0, v0, cis, 100, dt, gamma, ref.inverse_mass(clamped))
    x_eng, v_eng = eng.positions(), eng.node_v.to_numpy()

    assert eng.take_status() == 0
    moved = np.abs(x_ref - x0).max()
    assert moved > 1e-3 * mesh.node_spacing  # the strip really moved
    np.testing.assert_array_equal(x_eng[clamped], x0[clamped])
    np.testing.assert_array_equal(x_ref[clamped], x0[clamped])
    err_x = np.abs(x_eng - x_ref).max() / np.abs(x_ref).max()
    err_u = np.abs(x_eng - x_ref).max() / moved
    err_v = rel_max(v_eng, v_ref)
    assert err_x < 1e-10, f"positions differ by {err_x:.2e} of their size"
    assert err_u < 1e-8, f"displacements differ by {err_u:.2e} of the largest one"
    assert err_v < 1e-8, f"velocities differ by {err_v:.2e} (relative)"


def test_reference_forces_are_minus_energy_gradient():
    """The oracle checks itself: its forces are -dE/dx of its own energy (central differences)."""
    mat = MaterialParams(director_rad=np.deg2rad(30.0))
    mesh = build_strip_mesh(60e-6, 30e-6, 2)
    ref = ReferenceStrip(mesh, mat)
    x, _, cis = deformed_state(mesh, seed=9)
    f = ref.forces(x, cis)
    h = 1e-6 * mesh.node_spacing
    rng = np.random.default_rng(2)
    for node in rng.choice(mesh.node_count, 6, replace=False):
        for comp in range(2):
            xp, xm = x.copy(), x.copy()
            xp[node, comp] += h
            xm[node, comp] -= h
            grad = (sum(ref.energy(xp, cis)) - sum(ref.energy(xm, cis))) / (2 * h)
            assert f[node, comp] == pytest.approx(-grad, rel=1e-5, abs=1e-7 * np.abs(f).max())


def test_bench_parser_registers_without_taichi():
    import argparse

    from lcetaichi.tools import bench

    parser = argparse.ArgumentParser()
    bench.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["bench", "--rows", "4,8", "--float", "64", "--threads", "1,2"])
    assert args.rows == [4, 8] and args.float_bits == [64] and args.threads == [1, 2]
    assert callable(args.func)


def test_bench_writes_named_fields(tmp_path):
    """The benchmark end to end on one tiny configuration, in its worker subprocess."""
    import json
    import subprocess
    import sys

    out = tmp_path / "bench"
    proc = subprocess.run(
        [sys.executable, "-m", "lcetaichi.tools.bench", "--rows", "1", "--float", "64", "--threads", "1",
         "--repeats", "1", "--steps", "3", "--out", str(out)],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "engine" in proc.stdout and "numpy" in proc.stdout
    data = json.loads((out / "bench.json").read_text())
    assert data["machine"]["cores"] >= 1 and data["machine"]["taichi"]
    (row,) = data["results"]
    assert row["rows"] == 1 and row["float_bits"] == 64 and row["threads"] == 1
    for key in ("engine_elem_steps_per_s", "reference_elem_steps_per_s", "ratio"):
        assert row[key] > 0, key
    assert row["ratio"] == pytest.approx(row["engine_elem_steps_per_s"] / row["reference_elem_steps_per_s"])


def test_reference_float32_keeps_its_precision():
    """The benchmark times the reference in the engine's precision: float32 stays float32 and
    agrees with float64 to float32 round-off (amplified by K/mu ~ 49)."""
    mat = MaterialParams(director_rad=np.deg2rad(30.0))
    mesh = build_strip_mesh(60e-6, 30e-6, 2)
    x, v, cis = deformed_state(mesh, seed=4)
    f64 = ReferenceStrip(mesh, mat).forces(x, cis)
    ref32 = ReferenceStrip(mesh, mat, dtype=np.float32)
    f32 = ref32.forces(x, cis)
    assert f32.dtype == np.float32
    assert rel_max(f32.astype(np.float64), f64) < 1e-3
    x1, v1, f1 = ref32.step(x, v, cis, 1e-9, 1e3, ref32.inverse_mass())
    assert x1.dtype == v1.dtype == f1.dtype == np.float32
