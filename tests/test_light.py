"""Light kernels: attenuation through the deformed mesh, the isomerization ODE, masks in the
kernels, and the LightDriver in a scene."""

import math

import numpy as np
import pytest
import taichi as ti
from scipy.special import lambertw

from lcetaichi import backend
from lcetaichi.light import masks
from lcetaichi.fe.mesh import sub_triangles
from lcetaichi.light.model import LightModel
from lcetaichi.fe.mesh import build_strip_mesh

UM = 1e-6
H = 30 * UM


@pytest.fixture(autouse=True)
def _cpu64(cpu64):
    yield


_MODELS = {}


def model(length=120 * UM, rows=2, column_width=None):
    """A LightModel, cached per Taichi runtime (fields die with ti.reset, which conftest calls
    between tests): the cache is emptied when the runtime's Program is another object (its id
    alone could be a dead one's)."""
    prog = ti.lang.impl.get_runtime().prog
    if _MODELS.get("prog") is not prog:
        _MODELS.clear()
        _MODELS["prog"] = prog
    key = (length, rows, column_width)
    if key not in _MODELS:
        mesh = build_strip_mesh(length, H, rows)
        _MODELS[key] = LightModel(mesh, column_width)
    lm = _MODELS[key]
    lm.set_illumination(masks.Illumination(kind="uniform", intensity=1.0), 0.0)
    return lm


def corbett_warner(depth, u0, d):
    """Exact steady intensity / I_s at depth: ln(u/u0) + (u - u0) = -depth/d."""
    return lambertw(u0 * np.exp(u0 - depth / d), 0).real


def rotated(mesh, theta, shift=(0.0, 0.0)):
    X = mesh.node_X - [0.5 * mesh.length, 0.5 * mesh.thickness]
    c, s = math.cos(theta), math.sin(theta)
    return X @ np.array([[c, s], [-s, c]]) + np.asarray(shift)


def picard_steady(lm, x, intensity, saturation, depth, iters=400):
    """The time-resolved path's own steady state: Beer pass + jump to steady, repeated."""
    lm.x_work.from_numpy(x)
    cis = lm.node_cis_work
    cis.fill(0.0)
    for _ in range(iters):
        before = cis.to_numpy()
        lm.compute_beer(lm.x_work, cis, intensity, depth)
        lm.isomerize(cis, None, 1.0, saturation)
        if np.max(np.abs(cis.to_numpy() - before)) < 1e-14:
            break
    return lm.node_intensity.to_numpy()


# ---- geometry ------------------------------------------------------------------------------
def test_sub_triangles_tile_each_element():
    mesh = build_strip_mesh(60 * UM, H, 1)
    tri = sub_triangles(mesh.elem_nodes)
    assert tri.shape == (8 * mesh.elem_count, 3)
    X = mesh.node_X
    a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))
    assert np.all(area > 0)
    assert area.sum() == pytest.approx(mesh.length * mesh.thickness, rel=1e-12)


def test_beer_law_through_flat_strip():
    lm = model()
    d = 4.5 * UM
    I = lm.beer_at(lm.mesh.node_X, 0.0, 100.0, d)
    np.testing.assert_allclose(I, 100.0 * np.exp(-lm.mesh.node_X[:, 1] / d), rtol=1e-12, atol=0)
    # half-isomerized material absorbs half as much (n_t linear: exact)
    I = lm.beer_at(lm.mesh.node_X, 0.5, 100.0, d)
    np.testing.assert_allclose(I, 100.0 * np.exp(-0.5 * lm.mesh.node_X[:, 1] / d), rtol=1e-12)


def test_steady_solver_low_intensity_is_beer():
    lm = model()
    d, sat = 4.5 * UM, 160.0
    I, cis = lm.steady_at(lm.mesh.node_X, 1e-4 * sat, sat, d)
    beer = 1e-4 * sat * np.exp(-lm.mesh.node_X[:, 1] / d)
    np.testing.assert_allclose(I, beer, rtol=2e-4)
    np.testing.assert_allclose(cis, (I / sat) / (1 + I / sat), rtol=1e-9)


@pytest.mark.parametrize("rows", [1, 2, 4])
def test_steady_solver_matches_corbett_warner_exactly(rows):
    lm = model(rows=rows)
    d, sat, u0 = 6.0 * UM, 160.0, 10.0
    I, cis = lm.steady_at(lm.mesh.node_X, u0 * sat, sat, d)
    exact = corbett_warner(lm.mesh.node_X[:, 1], u0, d)
    np.testing.assert_allclose(I / sat, exact, rtol=1e-10)
    np.testing.assert_allclose(cis, exact / (1 + exact), rtol=1e-10)
    # bleaching: far slower decay than Beer's law at the lit face
    assert exact.min() > u0 * math.exp(-H / d) * 20


def test_time_path_steady_state_converges_to_corbett_warner():
    """The Beer pass with nodal n_t (linear in each sub-triangle) at its steady state: second
    order in the node spacing through the thickness."""
    d, sat, u0 = 10.0 * UM, 160.0, 5.0
    spacing, errors = [], []
    for rows in (1, 2, 4, 8):
        lm = model(length=60 * UM, rows=rows)
        I = picard_steady(lm, lm.mesh.node_X, u0 * sat, sat, d)
        exact = corbett_warner(lm.mesh.node_X[:, 1], u0, d)
        errors.append(np.max(np.abs(I / sat - exact) / exact))
        spacing.append(0.5 * H / rows)
    rate = np.polyfit(np.log(spacing), np.log(errors), 1)[0]
    assert errors[-1] < 2e-3, errors
    assert 1.8 < rate < 2.3, f"convergence rate {rate:.2f}, errors {errors}"


def test_rigid_rotation_lengthens_path_by_one_over_cosine():
    lm = model(length=300 * UM)
    mesh, d = lm.mesh, 10 * UM
    top = mesh.row(2 * mesh.ny)
    mid = top[np.abs(mesh.node_X[top, 0] - 0.5 * mesh.length) < mesh.length / 6]
    for theta in (0.0, 0.3, 0.7, 1.2, -0.9):
        I = lm.beer_at(rotated(mesh, theta, (1e-3, 2e-4)), 0.0, 1.0, d)
        ratio = -np.log(I[mid]) * d / H
        np.testing.assert_allclose(ratio, 1.0 / math.cos(theta), rtol=1e-11)


def fold(mesh):
    """The right half laid back over the left half, upside down, one thickness above it."""
    L, h = mesh.length, mesh.thickness
    x = mesh.node_X.copy()
    right = mesh.node_X[:, 0] > 0.5 * L + 1e-12
    x[right, 0] = L - mesh.node_X[right, 0]
    x[right, 1] = 3 * h - mesh.node_X[right, 1]
    upper = right & (np.abs(x[:, 0] - 0.25 * L) < 0.125 * L)
    return x, upper


def test_overhanging_strip_attenuates_twice():
    lm = model(length=240 * UM)
    d = 10 * UM
    x, upper = fold(lm.mesh)
    I = lm.beer_at(x, 0.0, 1.0, d)
    depth_in_upper = x[upper, 1] - 2 * H
    np.testing.assert_allclose(-np.log(I[upper]) * d, H + depth_in_upper, rtol=1e-12)


def test_column_width_changes_speed_not_results():
    d = 6 * UM
    x = None
    results = []
    for w in (None, 1.3 * UM, 17 * UM):
        lm = model(length=240 * UM, column_width=w)
        if x is None:
            x, _ = fold(lm.mesh)
            x = x @ np.array([[0.96, 0.28], [-0.28, 0.96]])  # and tilt it
        results.append(lm.beer_at(x, 0.3, 1.0, d))
        results.append(lm.steady_at(x, 400.0, 160.0, d)[0])
    np.testing.assert_allclose(results[2], results[0], rtol=1e-12)
    np.testing.assert_allclose(results[4], results[0], rtol=1e-12)
    np.testing.assert_allclose(results[3], results[1], rtol=1e-12)
    np.testing.assert_allclose(results[5], results[1], rtol=1e-12)


def test_steady_march_through_both_kinds_of_material_in_order():
    """Folded strip: bottom layer may not isomerize (Beer), top layer may (Corbett-Warner), and
    the other way round: the march must take the crossings in height order."""
    lm = model(length=240 * UM)
    mesh = lm.mesh
    d, sat, u0 = 8 * UM, 160.0, 6.0
    x, upper = fold(mesh)
    z = x[upper, 1] - 2 * H  # depth inside the upper layer
    for lower_active in (False, True):
        half = (0.0, 0.5 * mesh.length) if lower_active else (0.5 * mesh.length, mesh.length)
        # nodes at the fold belong to both halves: keep the interval closed on the far side
        lm.set_material_intervals((half,))
        lm.set_lab_intervals(None)
        lm.x_work.from_numpy(x)
        lm.compute_steady(lm.x_work, u0 * sat, sat, d)
        u = lm.node_intensity.to_numpy()[upper] / sat
        if lower_active:
            u_entry = corbett_warner(H, u0, d)
            expect = u_entry * np.exp(-z / d)
        else:
            expect = corbett_warner(z, u0 * math.exp(-H / d), d)
        np.testing.assert_allclose(u, expect, rtol=1e-9)
        assert lm.mixed_rays[None] > 0
    lm.set_material_intervals(None)


# ---- isomerization ODE ---------------------------------------------------------------------
def test_isomerization_matches_exact_solution():
    lm = model()
    n = lm.node_count
    sat, tau = 160.0, 2.0
    intensity = np.linspace(0.0, 3000.0, n)
    lm.node_intensity.from_numpy(intensity)
    cis = lm.node_cis_work
    c0 = np.linspace(0.0, 1.0, n)[::-1].copy()
    cis.from_numpy(c0)
    t = 0.0
    for dt in (0.01, 0.2, 0.05, 1.3):
        lm.isomerize(cis, dt, tau, sat)
        t += dt
    u = intensity / sat
    n_inf = 1.0 / (1.0 + u)
    exact = n_inf + ((1.0 - c0) - n_inf) * np.exp(-(1.0 + u) * t / tau)
    np.testing.assert_allclose(1.0 - cis.to_numpy(), exact, rtol=1e-12, atol=1e-15)
    # the steadiness measure is |dn_t/dt| tau
    rate = np.abs((1.0 - exact) - u * exact)
    assert lm.residual[None] == pytest.approx(rate.max(), rel=1e-9)


def test_isomerization_stays_in_unit_interval():
    lm = model()
    n = lm.node_count
    rng = np.random.default_rng(1)
    cis = lm.node_cis_work
    for intensity_mW in (0.0, 1e-3, 1.0, 16.0, 1e3, 1e5):
        lm.node_intensity.from_numpy(np.full(n, 10.0 * intensity_mW))
        for dt in (1e-12, 1e-3, 1.0, 1e3, 1e9):
            cis.from_numpy(rng.uniform(0.0, 1.0, n))
            lm.isomerize(cis, dt, 1.0, 160.0)
            c = cis.to_numpy()
            assert np.all((c >= 0.0) & (c <= 1.0)), (intensity_mW, dt)
        lm.isomerize(cis, None, 1.0, 160.0)
        u = intensity_mW / 16.0
        np.testing.assert_allclose(cis.to_numpy(), u / (1 + u), rtol=1e-12, atol=1e-15)


# ---- masks in the kernels ------------------------------------------------------------------
@pytest.mark.parametrize("ill", [
    masks.Illumination(kind="aperture", intensity=1.0, width=100 * UM, center=130 * UM),
    masks.Illumination(kind="screen", intensity=1.0, width=60 * UM, center=100 * UM),
    masks.Illumination(kind="intervals", intensity=1.0, intervals=((0.0, 40 * UM), (90 * UM, 150 * UM))),
], ids=["aperture", "screen", "intervals"])
def test_lit_nodes_are_exactly_those_in_the_lit_region(ill):
    lm = model(length=240 * UM)
    mesh = lm.mesh
    for shift in (0.0, 7.5 * UM, 33.3 * UM):
        x = mesh.node_X + [shift, 0.0]
        lm.set_illumination(ill, 0.0)
        I = lm.beer_at(x, 0.0, 1.0, 10 * UM)
        expect = ill.lab_factor(x[:, 0], 0.0)
        assert np.array_equal(I > 0, expect > 0), shift
        assert 0 < expect.sum() < len(expect)
    lm.set_illumination(masks.Illumination(kind="uniform", intensity=1.0), 0.0)


def test_material_mask_follows_the_material_lab_mask_does_not():
    lm = model(length=240 * UM)
    mesh = lm.mesh
    d, sat = 8 * UM, 160.0
    material = masks.Illumination(kind="material", intensity=400.0, width=80 * UM, center=120 * UM)
    aperture = masks.Illumination(kind="aperture", intensity=400.0, width=80 * UM, center=120 * UM)
    isomerizable, lit = [], []
    for shift in (0.0, 50 * UM):
        x = mesh.node_X + [shift, 0.0]
        lm.set_illumination(material, 0.0)
        I, cis = lm.steady_at(x, 400.0, sat, d)
        assert np.all(I > 0)  # uniform light
        isomerizable.append(cis > 0)
        lm.set_illumination(aperture, 0.0)
        I, cis = lm.steady_at(x, 400.0, sat, d)
        lit.append(cis > 0)
    expect = material.material_factor(mesh.node_X[:, 0], 0.0) > 0
    assert np.array_equal(isomerizable[0], expect) and np.array_equal(isomerizable[1], expect)
    assert not np.array_equal(lit[0], lit[1])
    lm.set_illumination(masks.Illumination(kind="uniform", intensity=1.0), 0.0)


# ---- the driver in a scene -----------------------------------------------------------------
def test_driver_dark_stage_relaxes_thermally_and_light_isomerizes():
    from lcetaichi.sim.recorder import Recorder
    from lcetaichi.sim.simulation import Simulation
    from lcetaichi.sim.stages import run_stages
    from lcetaichi.scene.schema import scene_from_dict

    scene = scene_from_dict({
        "strip": {"boundary": "free", "length_um": 120.0, "initial": "flat"},
        "mesh": {"rows": 1}, "light": {"cis_lifetime_s": 2.0, "time_scale": 30.0},
        "stages": [{"cis_fraction": 0.6, "duration": 0.001},
                   {"light": "off", "duration": 1.0},
                   {"intensity_mW_cm2": 32.0, "duration": 0.25}],
    })
    sim = Simulation(scene)
    rec = Recorder(sim, 100000)
    reports = run_stages(sim, rec)
    # dark stage: n_c = 0.6 exp(-t / tau), exactly (the update is exact per chunk)
    cis_dark = rec.traj.snap_cis[[k for k, s in enumerate(rec.traj.snap_stage) if s == 1][-1]]
    t_dark = reports[1]["end_time_s"] - reports[0]["end_time_s"]
    assert t_dark == pytest.approx(1.0, abs=1e-2)
    np.testing.assert_allclose(cis_dark, 0.6 * math.exp(-t_dark / 2.0), rtol=1e-9)
    # lit stage: the lit face isomerizes towards I/(I + I_s) = 2/3, the back stays behind
    cis = sim.engine.node_cis.to_numpy()
    bottom, top = sim.mesh.bottom_face, sim.mesh.row(2 * sim.mesh.ny)
    assert np.all(cis[bottom] > cis[top])
    assert np.all(cis[bottom] > cis_dark[bottom])
    assert np.all(cis <= 2.0 / 3.0 + 1e-12)
    assert reports[-1]["end_time_s"] == pytest.approx(1.251, abs=5e-3)  # +- half a step per stage
    # a lit "steady" stage waits (ln(1/tol) + 3) lifetimes at most, and is not steady at once
    from lcetaichi.sim.drivers import LightDriver

    driver = LightDriver(sim, scene.stages[2])
    tau_mech = 2.0 * sim.mech_per_second
    n = math.log(1.0 / scene.dynamics.steady_tolerance) + 3.0
    assert driver.default_cap(0.0) == pytest.approx(n * tau_mech)
    assert not driver.steady()
    driver.before_chunk(0.0, 1e3 * tau_mech)  # a huge chunk: exact update, steady for this light
    assert driver.steady()
    assert np.all(sim.engine.node_cis.to_numpy() <= 2.0 / 3.0 + 1e-12)


@pytest.mark.slow
def test_time_resolved_free_strip_is_quasi_static():
    """Halving or doubling R = tau omega_1 moves the curvature at a fixed physical time of the
    transient by under 2 % (a stricter and cheaper check than the steady value, which cannot
    depend on R at all once reached): short free strip (150 um, 2 rows), 0.5 tau at
    40 mW/cm^2, about 40 s.  The lag behind the light scales as 1/R: at 0.3 tau, where the
    curvature still grows at 2/tau, halving R moves it by 2.6 %."""
    from lcetaichi.fe import measure
    from lcetaichi.sim.recorder import Recorder
    from lcetaichi.sim.simulation import Simulation
    from lcetaichi.sim.stages import run_stages
    from lcetaichi.scene.schema import scene_from_dict

    kappa = {}
    for R in (150.0, 300.0, 600.0):
        scene = scene_from_dict({
            "strip": {"boundary": "free", "length_um": 150.0, "initial": "flat"},
            "mesh": {"rows": 2}, "light": {"time_scale": R},
            "stages": [{"intensity_mW_cm2": 40.0, "duration": 0.5}],
        })
        backend.fresh("cpu", 64)  # each Simulation's kernels from the offline cache
        sim = Simulation(scene)
        run_stages(sim, Recorder(sim, 2))
        kappa[R] = measure.curvature(sim.mesh, sim.engine.positions())[0]
    assert kappa[300.0] > 1e3  # bent towards the light by now (rad/m)
    for R in (150.0, 600.0):
        assert abs(kappa[R] / kappa[300.0] - 1.0) < 0.02, kappa


def test_bins_are_sorted_and_complete():
    lm = model(length=240 * UM)
    x, _ = fold(lm.mesh)
    lm.x_work.from_numpy(x)
    lm.bin(lm.x_work)
    start, count = lm.col_start.to_numpy()[:lm.ncols], lm.col_count.to_numpy()[:lm.ncols]
    tri = lm.bin_tri.to_numpy()
    xs = x[sub_triangles(lm.mesh.elem_nodes), 0]
    lo, hi = xs.min(axis=1), xs.max(axis=1)
    w = lm.column_width
    for k in range(lm.ncols):
        members = tri[start[k]:start[k] + count[k]]
        assert np.all(np.diff(members) > 0)
        a, b = lm.x0 + k * w, lm.x0 + (k + 1) * w
        expect = np.nonzero((hi >= a) & (lo < b))[0]
        assert np.array_equal(members, expect), k


def test_serial_cpu_pass_equals_the_multi_kernel_pass_and_regrows_its_bins():
    """beer_serial (the CPU's one-task pass) and bin + compute_intensity_beer (the GPU's path)
    give the same intensities on a folded, overhanging strip, bit for bit (same sum order);
    bins that are too small are regrown and the pass redone."""
    lm = model(length=240 * UM)
    x, _ = fold(lm.mesh)
    cis = np.linspace(0.0, 0.7, lm.node_count)
    assert lm.serial  # the tests pin the CPU backend
    lm._alloc_bins(8)  # far too small: the serial pass must regrow them
    lm._alloc_columns(4)
    serial = lm.beer_at(x, cis, 400.0, 4.56 * UM)
    assert lm.bin_capacity > 8 and lm.col_capacity > 4
    lm.serial = False
    try:
        multi = lm.beer_at(x, cis, 400.0, 4.56 * UM)
    finally:
        lm.serial = True
    assert np.any(serial > 0.0) and np.any(serial < 0.5 * 400.0)
    assert np.array_equal(serial, multi)


@pytest.mark.parametrize("edge", ["node", "smooth"])
def test_mask_edges_in_the_kernel_are_the_numpy_rule(edge):
    # light.mask_edge = "node": each node lit by the lit fraction of its own spacing; "smooth":
    # a C1 ramp 30 um wide at each edge; with no attenuation to speak of the node intensity is
    # the entering light times that fraction
    mesh = build_strip_mesh(240 * UM, H, 2)
    w = 0.5 * mesh.elem_size[0] if edge == "node" else -30 * UM
    lm = LightModel(mesh, edge_width=w)
    ill = masks.Illumination(kind="aperture", intensity=1.0, width=100 * UM, center=130 * UM)
    for shift in (0.0, 0.3 * w, 7.5 * UM):
        x = mesh.node_X + [shift, 0.0]
        lm.set_illumination(ill, 0.0)
        I = lm.beer_at(x, 0.0, 1.0, 1e3)  # penetration depth 1 km: no attenuation
        expect = ill.lab_factor(x[:, 0], 0.0, edge_width=w)
        np.testing.assert_allclose(I, expect, rtol=1e-6, atol=1e-12)  # exp(-h0 / 1 km) ~ 1 - 3e-8
        assert np.any((expect > 0) & (expect < 1)) or shift == 0.0


def test_the_host_transfers_land_in_the_fields():
    """LightModel's one transfer kernel against Taichi's own field reads: the load, both masks,
    the work fields both ways, a dark update, and 'not steady' on new illumination."""
    lm = model()
    mesh = lm.mesh
    assert np.array_equal(lm.tri_nodes.to_numpy(), sub_triangles(mesh.elem_nodes))
    assert np.array_equal(lm.X_ref.to_numpy(), mesh.node_X)
    half = (0.0, 0.5 * mesh.length)
    lm.set_lab_intervals(((1 * UM, 2 * UM), (3 * UM, 5 * UM)))
    lm.set_material_intervals((half,))
    assert lm.lab_iv_count[None] == 2 and lm.mat_iv_count[None] == 1
    assert np.array_equal(lm.lab_iv.to_numpy()[:2], [[1 * UM, 2 * UM], [3 * UM, 5 * UM]])
    assert np.array_equal(lm.mat_iv.to_numpy()[0], half)
    assert np.array_equal(lm.node_active.to_numpy(), masks.in_intervals(mesh.node_X[:, 0], (half,)).astype(float))
    lm.residual[None] = 0.0
    lm.set_illumination(masks.Illumination(kind="uniform", intensity=1.0), 0.0)
    assert lm.lab_iv_count[None] == 1 and lm.mat_iv_count[None] == 1 and np.all(lm.node_active.to_numpy() == 1.0)
    assert lm.residual[None] == masks.FAR
    rng = np.random.default_rng(3)
    x, cis = mesh.node_X + rng.normal(scale=UM, size=mesh.node_X.shape), rng.random(mesh.node_count)
    lm.put_work(x, cis)
    assert np.array_equal(lm.x_work.to_numpy(), x) and np.array_equal(lm.read()[1], cis)
    lm.node_intensity.from_numpy(np.full(mesh.node_count, 7.0))
    assert np.array_equal(lm.read()[0], np.full(mesh.node_count, 7.0))
    lm.clear_intensity()
    assert not np.any(lm.node_intensity.to_numpy())


@pytest.mark.parametrize("theta_deg", [30.0, -60.0])
def test_a_tilted_beam_on_a_flat_strip_is_normal_incidence_with_depth_d_cos(theta_deg):
    # light.angle_deg: the pass runs in the beam's frame (x' = x cos - y sin, y' = x sin + y cos);
    # through a flat strip every ray crosses the thickness over h / cos(theta), so the steady
    # state is Corbett-Warner's with the depth d cos(theta): ln u + u = ln u0 + u0 - z / (d cos)
    lm = model(length=300 * UM, rows=4)
    theta = math.radians(theta_deg)
    d, sat, u0 = 10.0 * UM, 160.0, 5.0
    X = lm.mesh.node_X
    lm.x_work.from_numpy(X)
    lm.node_cis_work.fill(0.0)
    lm.to_beam_frame(lm.x_work, lm.node_cis_work, theta)
    x = lm.x_work.to_numpy()
    np.testing.assert_allclose(x, masks.beam_frame(X, theta), rtol=0, atol=1e-18)
    np.testing.assert_allclose(np.hypot(*(x[1:] - x[:-1]).T), np.hypot(*(X[1:] - X[:-1]).T), rtol=1e-12)
    I = picard_steady(lm, x, u0 * sat, sat, d)
    exact = corbett_warner(X[:, 1], u0, d * math.cos(theta))
    away = np.abs(X[:, 0] - 0.5 * lm.mesh.length) < 0.5 * lm.mesh.length - 2 * H * abs(math.tan(theta)) - 20 * UM
    err = np.max(np.abs(I[away] / sat - exact[away]) / exact[away])
    normal = picard_steady(lm, X, u0 * sat, sat, d * math.cos(theta))  # the same depth, untilted
    err_normal = np.max(np.abs(normal[away] / sat - exact[away]) / exact[away])
    assert err < 1e-2 and err < 3 * err_normal + 1e-4, (err, err_normal)
    # and far from the cosine-free answer
    assert np.max(np.abs(I[away] / sat - corbett_warner(X[away, 1], u0, d))) > 10 * err * exact[away].min()
