"""Laminate free-strip estimate and the free-strip table: light profile and mechanics checks."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lcetaichi.analytic.free_strip import (DEFAULT_TABLE, FE_TABLE, LAMINATE_TABLE,
                                           load_free_strip_table)
from lcetaichi.analytic.laminate import (TABLE_COLUMNS, LaminateParams, free_strip_state,
                                         intensity_profile, write_free_strip_table)

D, IS = 4.5, 16.0


def test_beer_law_at_low_intensity():
    z = np.linspace(0, 30, 61)
    I0 = 1e-3
    np.testing.assert_allclose(intensity_profile(z, I0, D, IS), I0 * np.exp(-z / D), rtol=1e-4)


@pytest.mark.parametrize("I0", [20.0, 100.0, 200.0])
def test_exact_corbett_warner_profile_at_high_intensity(I0):
    z = np.linspace(0, 30, 61)
    I = intensity_profile(z, I0, D, IS)
    # the implicit solution of dI/dz = -I/(d (1 + I/I_s))
    np.testing.assert_allclose(np.log(I / I0) + (I - I0) / IS, -z / D, atol=1e-10)
    # and an independent ODE integration
    ode = solve_ivp(lambda _z, y: -y / (1 + y / IS) / D, (0, 30), [I0], t_eval=z, rtol=1e-11,
                    atol=1e-14)
    np.testing.assert_allclose(I, ode.y[0], rtol=1e-8)
    # bleaching lets light deeper than Beer's law
    assert np.all(I[1:] > I0 * np.exp(-z[1:] / D))


def test_uniform_isomerization_gives_pure_stretch():
    """d >> h: n_c is uniform, so no curvature and the stretches are the eigenstretches."""
    p = LaminateParams(penetration_depth_um=1e6)
    s = free_strip_state(2000.0, p)
    nc = 1 - 1 / (1 + 2000.0 / 16.0)
    assert abs(s.curvature_rad_per_um) < 1e-9
    assert s.length_ratio == pytest.approx(0.75**nc, rel=1e-9)
    assert s.thickness_ratio == pytest.approx(1.33**nc, rel=1e-9)


def test_small_eigenstrain_matches_linear_laminate():
    """Weak light: a plate with eigenstrain e*(z) bends at 12/h^3 int e* (z - h/2) dz."""
    p = LaminateParams()
    I0 = 0.05
    s = free_strip_state(I0, p)
    z = np.linspace(0, p.thickness_um, 4001)
    nc = 1 - 1 / (1 + intensity_profile(z, I0, D, IS) / IS)
    e = nc * np.log(0.75)
    h = p.thickness_um
    kappa_lin = 12 / h**3 * np.trapezoid(e * (z - h / 2), z)  # towards the lit (z=0) face
    assert s.curvature_rad_per_um == pytest.approx(kappa_lin, rel=2e-3)
    assert s.length_ratio == pytest.approx(np.exp(np.trapezoid(e, z) / h), rel=1e-5)


def test_laminate_calibration_shape():
    """The SPEC's laminate reference: peak ~6e-3 rad/um near 40 mW/cm2, towards the light,
    relaxing at high intensity while the length approaches 0.75."""
    I = np.arange(0, 200.1, 2.5)
    k = np.array([free_strip_state(i).curvature_rad_per_um for i in I])
    peak = int(np.argmax(k))
    assert 5.0e-3 < k[peak] < 7.0e-3
    assert 25.0 <= I[peak] <= 50.0
    assert k[-1] < 0.1 * k[peak]
    assert free_strip_state(200.0).length_ratio < 0.78


def test_table_roundtrip_and_interpolation(tmp_path):
    path = write_free_strip_table(tmp_path / "t.csv", np.arange(0, 100.1, 5.0))
    table = load_free_strip_table(path)
    assert table.intensity_range == (0.0, 100.0)
    exact = free_strip_state(40.0)
    p = table.props(40.0)
    assert p.curvature_rad_per_um == pytest.approx(exact.curvature_rad_per_um, rel=1e-9)
    between = table.props(42.5)
    assert between.curvature_rad_per_um == pytest.approx(
        free_strip_state(42.5).curvature_rad_per_um, rel=1e-3)
    assert any("penetration_depth_um = 4.5" in h for h in table.header)
    with pytest.raises(ValueError):
        table.props(150.0)


def test_packaged_table_is_the_fe_default():
    """The default is the shipped FE table (``lcetaichi free-strip``); the laminate estimate
    stays available by name."""
    table = load_free_strip_table()
    assert DEFAULT_TABLE == FE_TABLE and table.source == str(FE_TABLE)
    assert load_free_strip_table("fe").source == str(FE_TABLE)
    assert set(TABLE_COLUMNS) <= set(table.columns)
    assert table.intensity_range == (0.0, 200.0)
    assert any("lcetaichi free-strip" in h for h in table.header)
    assert any("penetration_depth_um = 4.56" in h for h in table.header)
    row = list(table.columns["intensity_mW_cm2"]).index(60.0)
    assert table.props(60.0).length_ratio == pytest.approx(table.columns["length_ratio"][row],
                                                           rel=1e-12)
    laminate = load_free_strip_table("laminate")
    assert laminate.source == str(LAMINATE_TABLE)
    assert laminate.props(60.0).length_ratio == pytest.approx(free_strip_state(60.0).length_ratio,
                                                              rel=1e-9)
