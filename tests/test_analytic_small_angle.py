"""Small-angle piecewise-sine beam model, each check against something independent of it."""

from dataclasses import replace

import numpy as np
import pytest

from lcetaichi.analytic.problem import DARK, BeamProblem, BeamSetup, LabMask, Material, build_problem
from lcetaichi.analytic.small_angle import dark_regions, solve_family, solve_state
from lcetaichi.analytic.elastica import clamped_elastica


def _dark(eps=0.3, ends="clamped"):
    return BeamProblem(eps, ends, DARK, DARK, LabMask("dark"))


def test_dark_clamped_up_down_mirror_and_one_sine_period():
    pb = _dark()
    up, down = solve_state(pb, "up"), solve_state(pb, "down")
    assert up.energy == pytest.approx(down.energy, rel=1e-12)
    a = np.linspace(0, 1, 201)
    su, sd = up.sample(a), down.sample(a)
    assert np.max(np.abs(su["theta"] + sd["theta"])) < 1e-12
    assert np.max(np.abs(su["y"] + sd["y"])) < 1e-12
    # one full period: theta = A sin(2 pi alpha), P = 4 pi^2, E = P eps (linear buckling)
    assert up.omega[0] == pytest.approx(2 * np.pi, rel=1e-12)
    amp = np.max(np.abs(su["theta"]))
    assert np.max(np.abs(su["theta"] - amp * np.sin(2 * np.pi * a))) < 1e-10
    assert up.force == pytest.approx(4 * np.pi**2, rel=1e-12)
    assert up.energy == pytest.approx(4 * np.pi**2 * 0.3, rel=1e-12)


@pytest.mark.parametrize("eps", [1e-4, 1e-3])
def test_dark_amplitude_matches_exact_elastica_small_strain(eps):
    up = solve_state(_dark(eps), "up")
    exact = clamped_elastica(eps)
    assert up.mid_deflection == pytest.approx(exact.deflection_ratio, rel=2 * eps)


def test_dark_pinned_is_a_half_sine():
    up = solve_state(_dark(0.01, "pinned"), "up")
    assert up.force == pytest.approx(np.pi**2, rel=1e-10)
    assert up.mid_deflection == pytest.approx(2 / np.pi * np.sqrt(0.01), rel=1e-10)


def test_uniform_curvature_clamped_closed_form():
    """Uniform kappa over a uniform clamped strip: int theta' = 0, so E = E_dark + b kappa^2/2
    and the shapes are those of the dark strip (kappa adds no moment change anywhere)."""
    kappa = 3.0
    mat = Material(1.0, 1.0, kappa, 1.0)
    pb = BeamProblem(0.3, "clamped", mat, mat, LabMask("uniform"))
    dark = solve_state(_dark(), "up")
    for branch in ("up", "down"):
        s = solve_state(pb, branch)
        assert s.force == pytest.approx(4 * np.pi**2, rel=1e-10)
        assert s.energy == pytest.approx(dark.energy + 0.5 * kappa**2, rel=1e-10)
        a = np.linspace(0, 1, 101)
        sign = 1 if branch == "up" else -1
        assert np.max(np.abs(s.sample(a)["theta"] - sign * dark.sample(a)["theta"])) < 1e-9


def _lit_problem(mask="aperture", width=300.0, intensity=45.0, **kw):
    return build_problem(BeamSetup(mask=mask, width_um=width, intensity_mW_cm2=intensity, **kw))


@pytest.mark.parametrize("mask", ["aperture", "screen"])
def test_matching_conditions_at_every_boundary(mask):
    pb = _lit_problem(mask)
    for branch in ("up", "down"):
        s = solve_state(pb, branch)
        r = s.regions
        assert len(r.widths) == 3
        for j in range(1, len(r.widths)):
            e = r.edges[j]
            left, right = s.sample(e - 1e-13), s.sample(e + 1e-13)
            m_left = r.stiffness[j - 1] * (left["dtheta"][0] - r.kappa[j - 1])
            m_right = r.stiffness[j] * (right["dtheta"][0] - r.kappa[j])
            assert left["theta"][0] == pytest.approx(right["theta"][0], abs=1e-10)
            assert m_left == pytest.approx(m_right, abs=1e-9 * max(1, abs(m_left)))
        end = s.sample(np.array([0.0, 1.0]))
        assert np.max(np.abs(end["theta"])) < 1e-10  # clamped
        assert end["x"][1] == pytest.approx(pb.span, abs=1e-12)
        assert abs(end["y"][1]) < 1e-12
        # the region boundaries sit on the lab light edges (self-consistency)
        for e_alpha, e_lab in zip(r.edges[1:-1], pb.mask.edges(pb.span)):
            assert s.sample(e_alpha)["x"][0] == pytest.approx(e_lab, abs=1e-9)


def test_pinned_ends_are_moment_free_under_light():
    pb = _lit_problem("aperture", width=300.0, intensity=45.0, ends="pinned")
    for branch in ("up", "down"):
        s = solve_state(pb, branch)
        ends = s.sample(np.array([0.0, 1.0]))
        np.testing.assert_allclose(ends["dtheta"], s.regions.kappa[[0, -1]], atol=1e-9)
        assert ends["x"][1] == pytest.approx(pb.span, abs=1e-12)
        assert abs(ends["y"][1]) < 1e-12


def test_tensile_state_when_the_light_overshoots_the_end_shortening():
    """Pinned ends under a strong aperture: the lit curvature alone asks for more contour
    than eps leaves (the constraint residual is positive even at P = 0), so the up state is
    held in TENSION (P < 0, cosh/sinh instead of sines); both tables."""
    for table in ("fe", "laminate"):
        pb = _lit_problem("aperture", width=300.0, intensity=45.0, ends="pinned", table=table)
        up = solve_state(pb, "up")
        assert up is not None and up.force < 0 and up.mid_deflection > 0
        a = np.linspace(0.0, 1.0, 20001)
        s = up.sample(a)
        # the constraint by quadrature, independently of the closed-form integrals
        x_end = np.sum(np.diff(a) * 0.5 * (1 - s["theta"][1:] ** 2 / 2 + 1 - s["theta"][:-1] ** 2 / 2)
                       * np.where(up.regions.lit[np.clip(np.searchsorted(up.regions.edges, a[1:])
                                                          - 1, 0, 2)], pb.lit.length_ratio, 1.0))
        assert x_end == pytest.approx(pb.span, abs=1e-5)  # quadrature across the edges
        assert np.all(np.isinf(up.wavelengths()))
        assert up.energy < solve_state(pb, "down").energy


def test_euler_lagrange_inside_regions():
    """theta'' + omega_j^2 (theta - C) = 0 with omega_j^2 b_j / l_j = P in every region."""
    s = solve_state(_lit_problem(), "down")
    r = s.regions
    np.testing.assert_allclose(s.omega**2 * r.stiffness / r.length_ratio, s.force, rtol=1e-12)
    for j in range(len(r.widths)):
        a = np.linspace(r.edges[j], r.edges[j + 1], 9)[1:-1]
        h = 1e-4
        d2 = (s.sample(a + h)["theta"] - 2 * s.sample(a)["theta"] + s.sample(a - h)["theta"]) / h**2
        res = d2 + s.omega[j] ** 2 * (s.sample(a)["theta"] - s.offset)
        assert np.max(np.abs(res)) < 1e-4 * s.omega[j] ** 2


@pytest.mark.parametrize("p", [2.0, 3.0])
def test_wavelength_ratio(p):
    """omega_j = sqrt(P l_j / b_j), b = h^p / l: lambda_lit / lambda_dark =
    (h_lit^(p/2) / l_lit) / (h_dark^(p/2) / l_dark); for p = 2 that is (h/l)_lit / (h/l)_dark."""
    pb = _lit_problem(width=400.0, intensity=60.0, stiffness_exponent=p)
    s = solve_state(pb, "up")
    lam = s.wavelengths()
    lit, dark = pb.lit, pb.dark
    expected = (lit.thickness_ratio ** (p / 2) / lit.length_ratio) / (
        dark.thickness_ratio ** (p / 2) / dark.length_ratio)
    assert lam[s.regions.lit][0] / lam[~s.regions.lit][0] == pytest.approx(expected, rel=1e-12)


def test_light_lowers_the_state_away_from_the_light():
    """Aperture light (curvature towards the light) favours UP; the gap closes in the dark."""
    gaps = []
    for intensity in (45.0, 5.0, 0.5, 0.0):
        pb = _lit_problem(intensity=intensity)
        up, down = solve_state(pb, "up"), solve_state(pb, "down")
        gaps.append(down.energy - up.energy)
    assert gaps[0] > 0 and gaps[1] > 0 and gaps[2] > 0
    assert gaps[0] > gaps[1] > gaps[2] > abs(gaps[3])
    assert abs(gaps[3]) < 1e-9
    # a screen lights the clamp regions instead, which favours DOWN
    pb = _lit_problem("screen", width=300.0, intensity=45.0)
    assert solve_state(pb, "up").energy > solve_state(pb, "down").energy


def test_family_contains_the_second_mode():
    """The antisymmetric clamped mode: tan(x) = x with x = sqrt(P)/2, P = 8.183 pi^2."""
    states = solve_family(dark_regions(_dark()), 0.3)
    forces = sorted(s.force for s in states)
    second = next(f for f in forces if f > 1.1 * forces[0])
    assert forces[0] == pytest.approx(4 * np.pi**2, rel=1e-9)
    assert second == pytest.approx(4 * 4.493409457909064**2, rel=1e-9)


def test_taut_strip_has_no_buckled_state():
    lit = Material(0.6, 1.2, -1.0, 1.2**2 / 0.6)
    pb = BeamProblem(0.3, "clamped", lit, lit, LabMask("uniform"))
    assert solve_state(pb, "up") is None
    assert replace(pb, prestrain=0.5).prestrain == 0.5


@pytest.mark.parametrize("mask", ["aperture", "screen"])
def test_a_warm_started_state_is_the_cold_one(mask):
    # a sweep starts each state from the last one's breaks and Jacobian (and continues the
    # state between Newton steps instead of solving the whole family): the same state, to the
    # edge tolerance, as a cold solve
    before = {b: solve_state(_lit_problem(mask, intensity=30.0), b) for b in ("up", "down")}
    for intensity in (45.0, 75.0):
        pb = _lit_problem(mask, intensity=intensity)
        for branch in ("up", "down"):
            cold, warm = solve_state(pb, branch), solve_state(pb, branch, start=before[branch])
            assert (cold is None) == (warm is None)
            if cold is None:
                continue
            assert warm.energy == pytest.approx(cold.energy, rel=1e-9)
            assert warm.force == pytest.approx(cold.force, rel=1e-9)
            assert warm.mid_deflection == pytest.approx(cold.mid_deflection, rel=1e-8)
            np.testing.assert_allclose(warm.breaks, cold.breaks, atol=1e-10)
            before[branch] = warm
