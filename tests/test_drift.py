"""The sideways drift (sim/drift.py): its growth rate is that of a run's own antisymmetric
deviation, and its Jacobian products are directional derivatives of the equilibrated cis rate.

Neither check uses the eigen-solver's own assumptions: the first measures the growth of
||c - mirror(c)|| in a run seeded by a 1 nm mask offset (a linear response, far from the fold),
the second re-solves the equilibrium with Newton at c +- h v and takes the Beer pass there."""

import math

import numpy as np
import pytest

from lcetaichi.errors import RunError
from lcetaichi.scene.schema import scene_from_dict
from lcetaichi.sim import drift, runner


def _scene(offset_um: float = 0.0, lit_s: float = 1.3):
    return scene_from_dict({
        "name": "drift", "mesh": {"rows": 2}, "dynamics": {"solver": "quasistatic"},
        "light": {"mask_offset_um": offset_um},
        "output": {"render": False, "snapshots": 4},
        "stages": [{"duration": "steady"},
                   {"mask": "aperture", "width_um": 300.0, "intensity_mW_cm2": 45.0,
                    "duration": lit_s}]})


def test_growth_rate_is_the_runs_own_drift(tmp_path):
    path = drift.growth_path(_scene(), every_s=0.1)
    t = np.array([r["time_s"] for r in path["rows"]]) - path["light_on_s"]
    s = np.array([r["growth_per_s"] for r in path["rows"]])
    seen = []

    def monitor(sim, recorder):
        if not seen:
            seen.append(drift.mirror_partner(sim.mesh.node_X))
        c = sim.engine.cis()
        seen.append((sim.time, float(np.linalg.norm(c - c[seen[0]]))))

    runner.run_scene(_scene(offset_um=1e-3), tmp_path / "run", quiet=True, on_sample=monitor)
    rt, ra = np.array([a for a, _ in seen[1:]]), np.array([b for _, b in seen[1:]])
    keep = ra > 0
    rt, la = rt[keep], np.log(ra[keep])
    # near the growth's peak the frozen-time eigenvalue varies slowly, and the 1 nm seed's
    # forcing is long outgrown: the run's own log-growth rate is the eigenvalue there
    t_star = t[int(np.argmax(s))]
    window = (rt > t_star - 0.15) & (rt < t_star + 0.15)
    measured = np.polyfit(rt[window], la[window], 1)[0]
    sigma = float(np.interp(t_star, t, s))
    assert sigma > 0.5  # the symmetric path is unstable at 45 mW/cm^2 through a 300 um aperture
    assert abs(measured - sigma) < 0.05 * sigma, (measured, sigma)


def test_jacobian_products_are_directional_derivatives():
    from lcetaichi import backend
    from lcetaichi.sim.chunks import drive
    from lcetaichi.sim.recorder import Recorder
    from lcetaichi.sim.simulation import Simulation
    from lcetaichi.sim.stages import StageLoop

    scene = _scene(lit_s=0.4)
    backend.fresh("cpu", scene.mesh.float_bits)
    sim = Simulation(scene, arch="cpu")
    loop = StageLoop(sim, Recorder(sim, 4))
    drive(sim, loop.chunks())
    from lcetaichi.sim.drivers import stage_illumination
    ill = stage_illumination(sim, scene.stages[1])
    solver, eng = loop.solver, sim.engine
    x, cis = eng.positions(), eng.cis()
    jac = drift.FeedbackJacobian(sim, solver.eq, x, cis, ill, 0.4)
    partner = drift.mirror_partner(sim.mesh.node_X)
    rng = np.random.default_rng(1)
    v = rng.standard_normal(len(cis)) * (cis > 1e-3)  # where the light has made cis
    v = 0.5 * (v - v[partner])
    h = 1e-5 / np.max(np.abs(v))

    def equilibrated_rate(c):  # Newton to the equilibrium at c, the Beer pass there
        eng.set_cis(c)
        result, _ = solver.eq.solve(x, c)
        assert result.converged
        return jac.rate(c, jac.model.beer_at(result.x, c, jac.intensity, jac.depth))

    direct = (equilibrated_rate(cis + h * v) - equilibrated_rate(cis - h * v)) / (2 * h)
    eng.set_cis(cis)
    product = jac.matvec(v)
    assert np.max(np.abs(product - direct)) < 1e-4 * np.max(np.abs(direct))


def test_onset_rate_and_law_on_a_known_curve():
    t = np.linspace(0.0, 3.0, 301)
    s = 2.0 * np.sin(np.pi * (t - 0.5) / 2.5)  # crosses zero at 0.5 s, peak 2 at 1.75 s
    onset, rate, peak = drift.onset_and_rate(t, s)
    assert onset == pytest.approx(0.5, abs=1e-6) and rate == pytest.approx(2.0, rel=1e-6)
    assert peak == pytest.approx(1.75, abs=0.01)
    assert drift.onset_and_rate(t, -1.0 - t) == (None, None, None)  # stable throughout
    A, law = drift.snap_law(0.5, 2.0, 2.0, 1.2)
    assert law(2.0) == pytest.approx(1.2) and law(4.0) == pytest.approx(1.2 - math.log(2) / 2)
    assert A == pytest.approx(2.0 * math.exp(1.4))


def test_drift_needs_a_symmetric_mesh_and_the_quasistatic_solver():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [0.3, 0.0]])
    with pytest.raises(RunError, match="not mirror-symmetric"):
        drift.mirror_partner(X)
    assert list(drift.mirror_partner(np.array([[0.0, 0.0], [0.5, 1.0], [1.0, 0.0]]))) == [2, 1, 0]
    explicit = scene_from_dict({"name": "e", "dynamics": {"solver": "explicit"},
                                "stages": [{"duration": 0.1}]})
    with pytest.raises(RunError, match="quasistatic"):
        drift.symmetric_twin(explicit)
