"""The quasi-static solver's mechanics (fe/tangent.py, fe/equilibrium.py, fe/implicit.py) against
what does not come from them: finite differences of the engine's own forces, Newton's quadratic
rate, dense eigenvalues, and the linear oscillator's period and decay."""

import numpy as np
import pytest
import scipy.linalg

from lcetaichi.fe import measure
from lcetaichi.fe.equilibrium import Equilibrium
from lcetaichi.fe.implicit import GeneralizedAlpha
from lcetaichi.scene.schema import scene_from_dict
from lcetaichi import backend
from lcetaichi.sim.simulation import Simulation

pytestmark = pytest.mark.shared_taichi  # the module's strip (an Engine) serves every test


def small_scene(**strip):
    return scene_from_dict({"name": "eq", "strip": {"length_um": 400.0, "prestrain": 0.2, **strip},
                            "mesh": {"rows": 1}, "output": {"render": False},
                            "stages": [{"duration": "steady"}]})


@pytest.fixture(scope="module")
def sim():
    backend.init("cpu", 64)  # a runtime of its own, kept for the module (shared_taichi)
    sim = Simulation(small_scene())
    sim.laid = sim.engine.positions()
    return sim


@pytest.fixture
def eq(sim):
    """The solver on the module's strip, put back at its laid shape in the dark."""
    sim.engine.set_cis(0.0)
    sim.engine.set_positions(sim.laid)
    return Equilibrium(sim.engine, "clamped", sim.stress_scale, tol=1e-10)


def free_dofs(eq, x):
    return x.reshape(-1)[eq.free]


def test_tangent_matches_finite_differences_of_the_engine_forces(sim, eq):
    rng = np.random.default_rng(1)
    eng = sim.engine
    x = eng.positions() + 2e-7 * rng.standard_normal((eng.node_count, 2))
    cis = 0.6 * rng.random(eng.node_count)
    eng.set_cis(cis)
    K = eq.tangent.matrix(x, cis).toarray()
    idx = np.flatnonzero(eq.free)
    h = 1e-9
    worst = 0.0
    for col in rng.choice(len(idx), 25, replace=False):
        xp, xm = x.reshape(-1).copy(), x.reshape(-1).copy()
        xp[idx[col]] += h
        xm[idx[col]] -= h
        fp, _, _ = eq.evaluate(xp.reshape(-1, 2))
        fm, _, _ = eq.evaluate(xm.reshape(-1, 2))
        fd = -(fp - fm) / (2 * h)
        worst = max(worst, np.linalg.norm(fd - K[:, col]) / np.linalg.norm(K[:, col]))
    eng.set_cis(0.0)
    assert worst < 1e-6
    assert np.abs(K - K.T).max() < 1e-12 * np.abs(K).max()


def test_newton_converges_quadratically_near_a_solution(sim, eq):
    eng = sim.engine
    cis = np.zeros(eng.node_count)
    ref, _ = eq.solve(eng.positions(), cis)
    assert ref.converged
    rng = np.random.default_rng(2)
    start = ref.x + 3e-7 * rng.standard_normal(ref.x.shape) * np.repeat(eq.free.reshape(-1, 2)[:, :1], 2, 1)
    eq.tol = 1e-13
    out, _ = eq.solve(start, cis, modified=False)
    r = [eq.residual_of(eq.evaluate(start)[0])] + out.history
    r = [v for v in r if v > 1e-12]  # above round-off
    assert len(r) >= 3
    # e_(k+1) ~ C e_k^2: the rate exponent log(r2/r1)/log(r1/r0) near 2
    rates = [np.log(r[k + 2] / r[k + 1]) / np.log(r[k + 1] / r[k]) for k in range(len(r) - 2)]
    assert max(rates) > 1.7, (r, rates)


def test_inertia_and_lowest_mode_against_dense_eigenvalues(sim, eq):
    eng = sim.engine
    # the straight strip compressed between the clamps: buckled modes with negative eigenvalues
    x = eng.positions()
    X = sim.mesh.node_X
    flat = np.stack([X[:, 0] * (1 - 0.2), X[:, 1]], axis=1)
    cis = np.zeros(eng.node_count)
    for state in (flat, eq.solve(x, cis)[0].x):
        factor = eq.factor(state, cis)
        K = factor.matrix.toarray()
        dense = scipy.linalg.eigh(K, np.diag(eq.mass), eigvals_only=True)
        assert factor.negative == int(np.count_nonzero(dense < 0))
        lam, phi = eq.lowest_modes(factor, 1)  # the eigenvalue nearest zero: the lowest when stable
        assert lam[0] == pytest.approx(dense[np.argmin(np.abs(dense))], rel=1e-7)
    assert eq.factor(flat, cis).negative >= 1  # the compressed flat strip is unstable
    assert eq.factor(eq.solve(x, cis)[0].x, cis).negative == 0  # the buckled one is stable


def test_the_first_mode_from_a_guess_is_checked_to_be_the_lowest(sim, eq):
    """Inverse iteration from a start without the lowest mode settles on the next one; Sylvester's
    count (no negative pivot of K - 0.999 lambda M) accepts only the lowest."""
    x = eq.solve(sim.engine.positions(), np.zeros(sim.engine.node_count))[0].x
    factor = eq.factor(x, np.zeros(sim.engine.node_count))
    vals, vecs = scipy.linalg.eigh(factor.matrix.toarray(), np.diag(eq.mass))
    start = vecs[:, 1] + 0.1 * vecs[:, 2]  # M-orthogonal to mode 1
    found = eq._inverse_iteration(factor, start)
    assert found is not None and found[0][0] == pytest.approx(vals[1], rel=1e-7)
    assert not eq._none_below(factor, 0.999 * found[0][0])
    assert eq._none_below(factor, 0.999 * vals[0])


def test_the_positive_shift_is_the_least_on_its_grid_wherever_the_search_starts(sim, eq):
    """K + sigma M for the least sigma = 1e-7 2^k max(K/M) that is positive definite, whether the
    bracketing starts below, at or above it (the same sigma as doubling from k = 0)."""
    X = sim.mesh.node_X
    flat = np.stack([X[:, 0] * (1 - 0.2), X[:, 1]], axis=1)
    factor = eq.factor(flat, np.zeros(sim.engine.node_count))
    K = factor.matrix.toarray()
    d = np.max(np.diag(K) / eq.mass)
    lowest = scipy.linalg.eigh(K, np.diag(eq.mass), eigvals_only=True)[0]
    least = next(k for k in range(40) if lowest + 1e-7 * d * 2.0 ** k > 0)
    assert least > 2  # the compressed flat strip needs a real shift
    for start in (0, least, least + 7, 39):
        eq._shift_k = start
        shifted = eq.least_positive_shift(factor)
        assert shifted.negative == 0 and eq._shift_k == least
        assert shifted.shift == pytest.approx(1e-7 * d * 2.0 ** least, rel=1e-12)


def test_a_free_strip_keeps_its_deformation_modes_and_loses_its_rigid_ones():
    sim = Simulation(small_scene(boundary="free", prestrain=0.0))
    eq = Equilibrium(sim.engine, "free", sim.stress_scale)
    cis = np.full(sim.engine.node_count, 0.3)
    sim.engine.set_cis(cis)  # the caller's field, on the engine and to the tangent
    out, _ = eq.solve(sim.engine.positions(), cis)  # contracts along and swells across
    assert out.converged
    factor = eq.factor(out.x, cis)
    assert factor.negative == 0
    dense_K = eq.tangent.matrix(out.x, cis).toarray()
    dense = scipy.linalg.eigh(dense_K, np.diag(eq.mass), eigvals_only=True)
    assert np.sum(np.abs(dense) < 1e-6 * dense[-1]) == 3  # two translations and a rotation
    lam, _ = eq.lowest_modes(factor, 1)
    assert lam[0] == pytest.approx(dense[3], rel=1e-6)  # the first deformation mode
    x0 = sim.engine.positions()
    m = sim.engine.mass
    assert np.allclose((m[:, None] * out.x).sum(0) / m.sum(), (m[:, None] * x0).sum(0) / m.sum(),
                       atol=1e-12)
    assert measure.length_ratio(sim.mesh, out.x) < 0.99


def test_newton_stops_with_the_cause_when_an_element_would_invert(sim, eq):
    eng = sim.engine
    x = eng.positions()
    bad = x.copy()
    e = sim.mesh.elem_nodes[3]
    bad[e[4]] = bad[e[0]] + 2 * (bad[e[8]] - bad[e[0]])  # the centre node thrown outside
    out, _ = eq.solve(bad, np.zeros(eng.node_count))
    assert not out.converged
    assert "inverts" in out.reason
    assert np.all(np.isfinite(out.x))


def test_newton_that_stalls_says_so(sim, eq):
    eq = Equilibrium(sim.engine, "clamped", sim.stress_scale, tol=1e-30, max_iter=8)
    out, _ = eq.solve(sim.engine.positions(), np.zeros(sim.engine.node_count))
    assert not out.converged
    assert out.reason and ("stalled" in out.reason or "did not converge" in out.reason
                           or "lowers the energy" in out.reason)
    assert np.isfinite(out.residual)


def test_generalized_alpha_rings_at_the_lowest_mode_and_decays_at_the_damping_rate(sim, eq):
    eng = sim.engine
    cis = np.zeros(eng.node_count)
    x_eq = eq.solve(eng.positions(), cis)[0].x
    lam, phi = eq.lowest_modes(eq.factor(x_eq, cis), 1)
    omega = np.sqrt(lam[0])
    gamma = 0.02 * omega
    amp = 1e-3 * sim.mesh.thickness / np.max(np.abs(phi))
    start = x_eq.copy()
    start.reshape(-1)[eq.free] += amp * phi[:, 0]
    alpha = GeneralizedAlpha(eq, gamma, rho_inf=0.9, tol=1e-12)
    state = alpha.start(start, np.zeros(int(eq.free.sum())), cis)
    dt = 2 * np.pi / omega / 80
    t, q = [0.0], [amp]
    for n in range(400):  # five periods
        step = alpha.solve_step(state, dt, cis)
        assert step.state is not None, step.reason
        state = step.state
        t.append((n + 1) * dt)
        q.append(float(phi[:, 0] @ (eq.mass * (free_dofs(eq, state.x) - free_dofs(eq, x_eq)))))
    q = np.array(q)
    # zero crossings going down: the damped period 2 pi / sqrt(omega^2 - gamma^2 / 4)
    down = [t[i] - q[i] * (t[i + 1] - t[i]) / (q[i + 1] - q[i]) for i in range(len(q) - 1)
            if q[i] > 0 >= q[i + 1]]
    period = np.mean(np.diff(down))
    assert period == pytest.approx(2 * np.pi / np.sqrt(omega ** 2 - gamma ** 2 / 4), rel=5e-3)
    peaks = [i for i in range(1, len(q) - 1) if q[i] > q[i - 1] and q[i] >= q[i + 1]]
    rate = -np.polyfit([t[i] for i in peaks], np.log([q[i] for i in peaks]), 1)[0]
    # mass damping decays the amplitude at gamma / 2; generalized-alpha adds its own (small) damping
    assert rate == pytest.approx(gamma / 2, rel=0.1)


def test_generalized_alpha_resumes_from_its_state_with_the_same_digits(sim, eq):
    """A step after set_state(get_state()) in a fresh integrator (its kept matrix rebuilt from
    where it was taken) gives the same bits as the step of the integrator that kept it."""
    eng = sim.engine
    cis = np.full(eng.node_count, 0.2)
    eng.set_cis(cis)
    x_eq = eq.solve(eng.positions(), cis)[0].x
    lam, phi = eq.lowest_modes(eq.factor(x_eq, cis), 1)
    start = x_eq.copy()
    start.reshape(-1)[eq.free] += 1e-2 * sim.mesh.thickness / np.max(np.abs(phi)) * phi[:, 0]
    alpha = GeneralizedAlpha(eq, 0.05 * np.sqrt(lam[0]))
    state = alpha.start(start, np.zeros(int(eq.free.sum())), cis)
    dt = 2 * np.pi / np.sqrt(lam[0]) / 20
    for _ in range(3):
        state = alpha.solve_step(state, dt, cis).state
    saved = alpha.get_state()
    assert saved["kept_x"].size  # a matrix is kept: the resume has something to rebuild
    resumed = GeneralizedAlpha(eq, alpha.damping)
    resumed.set_state(saved)
    for _ in range(2):
        a, b = alpha.solve_step(state, dt, cis), resumed.solve_step(state, dt, cis)
        assert a.state is not None and a.iterations == b.iterations and a.tangents == b.tangents
        for name in ("x", "v", "a"):
            assert np.array_equal(getattr(a.state, name), getattr(b.state, name))
        state = a.state
