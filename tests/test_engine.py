"""Kernel-level checks of the engine on small meshes: equilibrium of the reference state,
objectivity, the patch test, forces against the energy's finite-difference gradient, and the
integrator's energy behaviour."""

import numpy as np
import pytest

from lcetaichi.fe.engine import Engine
from lcetaichi.fe.material import MaterialParams
from lcetaichi.fe.mesh import build_strip_mesh
from lcetaichi.fe.stability import max_frequency, stable_time_step

MAT = MaterialParams()


def small_engine(length=60e-6, thickness=30e-6, rows=2, material=MAT):
    return Engine(build_strip_mesh(length, thickness, rows), material)


def force_scale(eng):
    return MAT.shear_modulus * eng.mesh.node_spacing


def rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def gent_piola(F, c=0.0, a=MAT.coupling, n=(1.0, 0.0), mat=MAT):
    """First Piola stress of a homogeneous deformation, by central differences of the energy
    density written straight from SPEC section 2 (independent of the kernels)."""
    n = np.asarray(n)

    def W(F):
        J = np.linalg.det(F)
        C = F.T @ F
        I1 = np.trace(C) + 1.0
        I1b = J ** (-2.0 / 3.0) * I1
        w = -0.5 * mat.shear_modulus * mat.gent_jm * np.log(1.0 - (I1b - 3.0) / mat.gent_jm)
        w += 0.5 * mat.bulk_modulus * np.log(J) ** 2
        E = 0.5 * (C - np.eye(2))
        w += a * mat.shear_modulus * c * (n @ E @ n - np.trace(E) / 3.0)
        return w

    P = np.zeros((2, 2))
    h = 1e-7
    for i in range(2):
        for j in range(2):
            d = np.zeros((2, 2))
            d[i, j] = h
            P[i, j] = (W(F + d) - W(F - d)) / (2 * h)
    return P


def test_reference_state_has_zero_force():
    eng = small_engine()
    assert np.abs(eng.forces()).max() < 1e-9 * force_scale(eng)


def test_rigid_motion_has_zero_force_and_energy():
    eng = small_engine()
    X = eng.mesh.node_X
    eng.set_positions(X @ rotation(1.1).T + np.array([3e-6, -7e-6]))
    assert np.abs(eng.forces()).max() < 1e-9 * force_scale(eng)
    assert abs(eng.energies()["energy_elastic"]) < 1e-20


def test_patch_test_uniform_deformation():
    """A homogeneous F gives zero residual at interior nodes and boundary forces equal to the
    traction of the analytic Piola stress."""
    eng = small_engine(length=90e-6, rows=3)
    mesh = eng.mesh
    F = np.array([[1.08, 0.12], [-0.05, 0.93]])
    eng.set_cis(0.4)
    eng.set_positions(mesh.node_X @ F.T)
    f = eng.forces()
    gx, gy = mesh.grid_shape
    interior = [mesh.node(i, j) for i in range(1, gx - 1) for j in range(1, gy - 1)]
    assert np.abs(f[interior]).max() < 1e-9 * force_scale(eng)
    P = gent_piola(F, c=0.4)
    # internal force on a face = -(P N) x face length; here the right face, N = +x
    total_right = f[mesh.right_face].sum(axis=0)
    np.testing.assert_allclose(total_right, -P[:, 0] * mesh.thickness, rtol=1e-6)
    total_top = f[mesh.row(gy - 1)].sum(axis=0)
    np.testing.assert_allclose(total_top, -P[:, 1] * mesh.length, rtol=1e-6, atol=1e-9)


def test_forces_are_minus_energy_gradient():
    rng = np.random.default_rng(3)
    eng = small_engine(rows=2)
    mesh = eng.mesh
    x0 = mesh.node_X + rng.normal(scale=0.04 * mesh.node_spacing, size=mesh.node_X.shape)
    x0 = x0 @ rotation(0.3).T
    eng.set_cis(rng.uniform(0.0, 1.0, mesh.node_count))
    eng.set_positions(x0)
    f = eng.forces()
    h = 1e-5 * mesh.node_spacing
    for node in rng.choice(mesh.node_count, 8, replace=False):
        for comp in range(2):
            def energy(delta):
                x = x0.copy()
                x[node, comp] += delta
                eng.set_positions(x)
                e = eng.energies()
                return e["energy_elastic"] + e["energy_nematic"]
            grad = (energy(h) - energy(-h)) / (2 * h)
            assert f[node, comp] == pytest.approx(-grad, rel=1e-5, abs=1e-7 * force_scale(eng))


def test_measured_stability_limit_matches_dense_eigenvalues():
    eng = small_engine(length=60e-6, rows=1)
    x0 = eng.mesh.node_X.copy()
    n = 2 * eng.node_count
    K = np.zeros((n, n))
    eps = 1e-12
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps
        eng.set_positions(x0 + d.reshape(-1, 2))
        fp = eng.forces().ravel()
        eng.set_positions(x0 - d.reshape(-1, 2))
        fm = eng.forces().ravel()
        K[:, j] = -(fp - fm) / (2 * eps)
    eng.set_positions(x0)
    m = np.repeat(eng.mass, 2)
    w_dense = np.sqrt(np.linalg.eigvalsh(K / np.sqrt(np.outer(m, m))).max())
    assert max_frequency(eng) == pytest.approx(w_dense, rel=1e-3)


def perturbed_engine(material=MAT, damping=0.0):
    """A cantilever (left face held) released from a smooth bent shape plus a little noise."""
    rng = np.random.default_rng(7)
    eng = small_engine(material=material)
    mesh = eng.mesh
    X = mesh.node_X
    bend = np.stack([np.zeros(len(X)), 0.05 * mesh.thickness * (X[:, 0] / mesh.length) ** 2], axis=1)
    noise = rng.normal(scale=0.002 * mesh.node_spacing, size=X.shape)
    eng.set_positions(X + bend + noise)
    eng.set_prescribed(mesh.left_face)
    eng.set_mass_damping(damping)
    eng.compute_forces()
    return eng


def total_energy(eng):
    e = eng.energies()
    return e["energy_elastic"] + e["energy_nematic"] + e["energy_kinetic"]


def test_leapfrog_energy_bounded_without_damping():
    eng = perturbed_engine()
    dt = 0.5 * stable_time_step(eng)["dt_limit"]
    e0 = total_energy(eng)
    samples = []
    for _ in range(200):  # 200 x 100 steps: thousands of periods of the fastest modes
        eng.advance(100, dt)
        samples.append(total_energy(eng))
    assert eng.take_status() == 0
    dev = np.abs(np.array(samples) - e0) / e0
    # leapfrog conserves a shadow energy: the measured one oscillates by O((omega dt)^2) but
    # must not grow
    assert dev.max() < 0.05, f"energy wandered by {dev.max():.2%}"
    assert dev[100:].max() < 1.5 * dev[:100].max() + 1e-3, "energy error grows"


@pytest.mark.parametrize("kind", ["mass", "kelvin-voigt"])
def test_damping_dissipates_monotonically(kind):
    material = MaterialParams(viscosity=0.05) if kind == "kelvin-voigt" else MAT
    eng = perturbed_engine(material=material, damping=2e6 if kind == "mass" else 0.0)
    dt = 0.5 * stable_time_step(eng)["dt_limit"]
    e0 = total_energy(eng)
    energies, dissipated = [e0], [0.0]
    for _ in range(60):
        eng.advance(20, dt)
        energies.append(total_energy(eng))
        dissipated.append(eng.energies()["energy_dissipated"])
    energies = np.array(energies)
    assert np.all(np.diff(energies) <= 1e-12 * e0), "mechanical energy must not grow"
    assert energies[-1] < 0.5 * e0
    # what is lost is what the damping recorded as dissipated (leapfrog's O(dt^2) aside)
    balance = (energies + np.array(dissipated) - e0) / e0
    assert np.abs(balance).max() < 2e-2


def test_chunk_report_matches_the_host_side_measurements_and_rewind_restores():
    """The one-launch chunk report (what the runner reads per chunk) equals the quantities
    measured the slow way on the host; rewind returns to the mark_good state exactly."""
    eng = perturbed_engine()
    eng.set_cis(np.linspace(0.0, 0.5, eng.node_count))
    eng.set_prescribed(eng.mesh.left_face)
    eng.set_mass_damping(100.0)
    dt = 0.5 * stable_time_step(eng)["dt_limit"]
    eng.compute_forces()
    eng.mark_good()
    x0, v0, c0 = eng.positions(), eng.node_v.to_numpy(), eng.node_cis.to_numpy()
    eng.advance(37, dt)
    rep = eng.chunk_report()
    x, f = eng.positions(), eng.node_f.to_numpy()
    e = eng.energies()
    for key in ("energy_elastic", "energy_nematic", "energy_kinetic", "energy_dissipated"):
        assert rep[key] == pytest.approx(e[key], rel=1e-12, abs=1e-30), key
    free = np.ones(eng.node_count, bool)
    free[eng.mesh.left_face] = False
    assert rep["max_free_force"] == pytest.approx(np.hypot(*f[free].T).max(), rel=1e-12)
    m = eng.mesh.midspan_node
    assert (rep["mid_x"], rep["mid_y"]) == (x[m, 0], x[m, 1])
    gx, gy = eng.mesh.grid_shape
    g = x.reshape(gy, gx, 2)
    spacing = min(np.hypot(*np.diff(g, axis=1).reshape(-1, 2).T).min(),
                  np.hypot(*np.diff(g, axis=0).reshape(-1, 2).T).min())
    assert rep["min_spacing"] == pytest.approx(spacing, rel=1e-12)
    assert rep["status"] == 0
    eng.set_cis(0.9)
    eng.rewind()
    assert np.array_equal(eng.positions(), x0) and np.array_equal(eng.node_v.to_numpy(), v0)
    assert np.array_equal(eng.node_cis.to_numpy(), c0)


def test_chunk_report_flags_non_finite_state():
    eng = small_engine()
    x = eng.positions()
    x[3, 0] = np.nan
    eng.set_positions(x)
    eng.advance(2, 1e-9)
    assert eng.chunk_report()["status"] != 0


def test_node_fields_round_trip_through_the_one_transfer_kernel_strip_by_strip():
    """Each node field written to strip 1 of a batch reads back exactly and leaves strip 0 as it
    was; the energies' report leaves the status flags it read in place."""
    mesh = build_strip_mesh(60e-6, 30e-6, 2)
    eng = Engine(mesh, MAT, strips=2)
    one = eng.strip(1)
    before = [eng.positions(), eng.velocities(), eng.cis(), eng.nodal_forces()]
    rng = np.random.default_rng(0)
    N = mesh.node_count
    x, v, f = (rng.standard_normal((N, 2)) * 1e-5 for _ in range(3))
    cis = rng.uniform(0.0, 0.5, N)
    one.set_state(x, v, cis, f, dissipated=0.0)
    assert np.array_equal(one.positions(), x) and np.array_equal(one.velocities(), v)
    assert np.array_equal(one.cis(), cis) and np.array_equal(one.nodal_forces(), f)
    for a, b in zip(before, [eng.positions(), eng.velocities(), eng.cis(), eng.nodal_forces()]):
        assert np.array_equal(a, b)
    # set_positions with no velocities: one launch places x, zeroes v and computes the forces
    one.set_cis(0.0)
    one.set_positions(mesh.node_X)
    assert np.array_equal(one.velocities(), np.zeros((N, 2)))
    assert np.max(np.abs(one.nodal_forces())) < 1e-9 * force_scale(eng)  # the reference state
    eng.raise_status(4)
    eng.energies()
    assert eng.take_status() == 4
