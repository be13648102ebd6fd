"""Steady states against closed forms: pure bending (beam theory), uniform isomerization
(the calibrated free deformation), the clamped elastica, and up/down mirror symmetry."""

import functools

import numpy as np
import pytest

from lcetaichi import backend
from lcetaichi.fe import measure
from lcetaichi.analytic.elastica import clamped_elastica, pinned_elastica
from lcetaichi.tools.statics import (beam_theory_curvature, clamped, extensible_elastica_deflection, free_strip,
                                     relax)


def test_pure_bending_matches_beam_theory():
    """Cis fraction linear through the thickness (eigenstrain ~0.3 %, the linear regime)."""
    bottom, top = 0.01, 0.0
    sim, x = relax(free_strip(400.0, {"bottom": bottom, "top": top}))
    k_ref, _ = measure.curvature(sim.mesh, x)
    expected = beam_theory_curvature(bottom, top, 30e-6)
    assert expected > 0  # more cis at the bottom contracts the bottom: bends towards the light
    assert k_ref == pytest.approx(expected, rel=0.02), f"FE {k_ref:.5g} 1/m vs beam {expected:.5g} 1/m"


@pytest.mark.parametrize("director, length, thickness", [("along", 0.75, 1.33), ("across", 1.33, 0.75)])
def test_uniform_isomerization_gives_calibrated_deformation(director, length, thickness):
    sim, x = relax(free_strip(150.0, 1.0, director=director, rows=2))
    assert measure.length_ratio(sim.mesh, x) == pytest.approx(length, rel=0.02)
    assert measure.thickness_ratio(sim.mesh, x) == pytest.approx(thickness, rel=0.02)
    k_ref, _ = measure.curvature(sim.mesh, x)
    assert abs(k_ref) * 30e-6 < 1e-3  # uniform: no bending


@functools.lru_cache(maxsize=None)
def clamped_deflection(prestrain, rows=4):
    """Mid-span deflection [m, positive down] of the relaxed dark clamped strip (cached: the
    convergence test reuses the runs of the elastica test)."""
    backend.fresh("cpu", 64)  # several in one test: each one's kernels from the offline cache
    sim, x = relax(clamped(prestrain, rows=rows, solver="quasistatic"))
    return -measure.midspan_deflection(sim.mesh, x)


@pytest.mark.slow
@pytest.mark.parametrize("prestrain", [0.05, 0.1, 0.3])
def test_dark_clamped_strip_buckles_to_the_elastica(prestrain):
    fe = clamped_deflection(prestrain)
    exact = extensible_elastica_deflection(prestrain)
    inextensible = clamped_elastica(prestrain).deflection_ratio * 1e-3
    assert fe == pytest.approx(exact, rel=0.02), (
        f"FE {fe * 1e6:.2f} um, elastica {exact * 1e6:.2f} um (inextensible {inextensible * 1e6:.2f})")


@pytest.mark.slow
def test_pinned_strip_buckles_to_the_pinned_elastica():
    sim, x = relax(clamped(0.1, boundary="pinned", solver="quasistatic"))
    fe = -measure.midspan_deflection(sim.mesh, x)
    exact = extensible_elastica_deflection(0.1, elastica=pinned_elastica)
    assert fe == pytest.approx(exact, rel=0.02), f"FE {fe * 1e6:.2f} um, elastica {exact * 1e6:.2f} um"


@pytest.mark.slow
def test_buckling_converges_with_refinement():
    """Successive refinements change the deflection less and less (the FE converges to its own
    limit, which differs from the first-order extensible elastica by a few tenths of 1 %)."""
    d = [clamped_deflection(0.3, rows) for rows in (1, 2, 4)]
    steps = [abs(d[1] - d[0]), abs(d[2] - d[1])]
    assert steps[1] < 0.5 * steps[0], f"deflections at rows 1, 2, 4: {np.array(d) * 1e6} um"


@pytest.mark.slow
def test_up_and_down_are_mirror_images_with_equal_energy():
    states = {}
    for side in ("up", "down"):
        backend.fresh("cpu", 64)
        sim, x = relax(clamped(0.3, initial=side, rows=2, solver="quasistatic"))
        states[side] = (sim.mesh, x, sim.engine.energies())
    (mesh, xu, eu), (_, xd, ed) = states["up"], states["down"]
    h = mesh.thickness
    # mirror about the clamp line y = h/2 maps node (i, j) of one to node (i, 2ny - j) of the other
    gx, gy = mesh.grid_shape
    mirror = np.array([mesh.node(i, gy - 1 - j) for j in range(gy) for i in range(gx)])
    xd_m = xd[mirror].copy()
    xd_m[:, 1] = h - xd_m[:, 1]
    assert np.abs(xu - xd_m).max() < 1e-3 * h
    assert eu["energy_elastic"] == pytest.approx(ed["energy_elastic"], rel=1e-4)


@pytest.mark.parametrize("prestrain", [1e-6, 0.01, 0.3, 0.7, 0.99])
def test_seed_amplitude_closes_the_end_distance(prestrain):
    """The buckled seed's slope amplitude solves J0(A) = 1 - prestrain (scipy's Bessel function
    and root finder as the yardstick), so the sine seed spans exactly the clamp distance; and
    the Bessel integrals behind it against scipy's J0 and J1."""
    from scipy.optimize import brentq
    from scipy.special import j0, j1

    from lcetaichi.fe.shapes import bessel_j0_j1, mode_amplitude

    for v in (1e-4, 0.5, 1.3, 2.0, 2.4048):
        assert bessel_j0_j1(v) == pytest.approx((j0(v), j1(v)), rel=1e-14, abs=1e-16)
    a = mode_amplitude(prestrain)
    assert abs(j0(a) - (1.0 - prestrain)) < 2e-16
    assert a == pytest.approx(brentq(lambda v: j0(v) - (1.0 - prestrain), 0.0, 2.4048, xtol=1e-14),
                              rel=1e-9)
