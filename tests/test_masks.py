"""Illumination masks and schedules (numpy only)."""

import numpy as np
import pytest

from lcetaichi.light import masks
from lcetaichi.scene.schema import scene_from_dict

UM = 1e-6


def stage(**keys):
    scene = scene_from_dict({"stages": [{"intensity_mW_cm2": 10.0}, keys]})
    return scene.stages


# Mask geometry in exactly representable numbers (any length unit), so edges are exact.
def test_aperture_lit_exactly_inside_closed_interval():
    ill = masks.Illumination(kind="aperture", intensity=450.0, width=3.0, center=3.5)
    x = np.array([1.99, 2.0, 2.001, 3.5, 4.999, 5.0, 5.001])
    assert ill.lab_factor(x, 0.0).tolist() == [0, 1, 1, 1, 1, 1, 0]
    assert ill.intensity_field(x, 0.0).tolist() == [0, 450, 450, 450, 450, 450, 0]
    assert ill.material_factor(x, 0.0).tolist() == [1] * 7  # lab masks leave all material free


def test_screen_dark_exactly_inside_open_interval():
    ill = masks.Illumination(kind="screen", intensity=450.0, width=1.0, center=3.5)
    x = np.array([0.0, 2.999, 3.0, 3.001, 3.5, 3.999, 4.0, 10.0])
    assert ill.lab_factor(x, 0.0).tolist() == [1, 1, 1, 0, 0, 0, 1, 1]


def test_intervals_and_uniform():
    ill = masks.Illumination(kind="intervals", intensity=1.0, intervals=((0.0, 1e-4), (3e-4, 4e-4)))
    x = np.array([-1e-6, 0.0, 1e-4, 2e-4, 3e-4, 3.5e-4, 4.1e-4])
    assert ill.lab_factor(x, 0.0).tolist() == [0, 1, 1, 0, 1, 1, 0]
    uni = masks.Illumination(kind="uniform", intensity=1.0)
    assert uni.lab_factor(x, 0.0).tolist() == [1] * len(x)
    dark = masks.Illumination(kind="dark", intensity=0.0)
    assert not dark.lit and dark.lab_factor(x, 0.0).tolist() == [0] * len(x)


def test_material_mask_is_in_the_reference_frame():
    ill = masks.Illumination(kind="material", intensity=1.0, width=2.0, center=5.0)
    X = np.array([3.99, 4.0, 6.0, 6.01])
    assert ill.material_factor(X, 0.0).tolist() == [0, 1, 1, 0]
    assert ill.lab_intervals(0.0) is None  # uniform light in the lab
    pattern = masks.Illumination(kind="material", intensity=1.0, intervals=((0.0, 1.0),))
    assert pattern.material_factor(X - 3.5, 0.0).tolist() == [1, 1, 0, 0]


def test_intensity_ramp_from_previous_stage():
    stages = scene_from_dict({"stages": [
        {"intensity_mW_cm2": 10.0},
        {"intensity_mW_cm2": 50.0, "ramp_s": 2.0, "duration": 4.0},
        {"light": "off"},
        {"intensity_mW_cm2": 30.0, "ramp_s": 1.0},
    ]}).stages
    assert masks.previous_intensity(stages, 0) == 0.0
    assert masks.previous_intensity(stages, 1) == pytest.approx(100.0)  # W/m^2
    assert masks.previous_intensity(stages, 3) == 0.0  # after a dark stage
    ill = masks.illumination_for(stages[1], masks.previous_intensity(stages, 1), 0.0, 0.0)
    assert [ill.intensity_at(t) for t in (0.0, 1.0, 2.0, 3.0)] == pytest.approx([100, 300, 500, 500])
    assert not ill.ramp_done(1.9) and ill.ramp_done(2.0)
    first = masks.illumination_for(stages[3], 0.0, 0.0, 0.0)
    assert first.intensity_at(0.5) == pytest.approx(150.0)


def test_width_ramp_keeps_intensity():
    st = stage(intensity_mW_cm2=45.0, mask="aperture", width_um=300.0, start_width_um=100.0,
               ramp_s=1.0, center_um=500.0)
    ill = masks.illumination_for(st[1], masks.previous_intensity(st, 1), 0.0, 0.0)
    assert ill.intensity_at(0.0) == ill.intensity_at(0.5) == pytest.approx(450.0)
    assert ill.width_at(0.0) == pytest.approx(100 * UM)
    assert ill.width_at(0.5) == pytest.approx(200 * UM)
    assert ill.width_at(2.0) == pytest.approx(300 * UM)
    (a, b), = ill.lab_intervals(0.5)
    assert (a, b) == pytest.approx((400 * UM, 600 * UM))


def test_default_centres():
    st = stage(intensity_mW_cm2=45.0, mask="aperture", width_um=300.0)
    ill = masks.illumination_for(st[1], 0.0, lab_centre=0.35e-3, material_centre=0.5e-3)
    assert ill.center == pytest.approx(0.35e-3)
    mat = stage(intensity_mW_cm2=45.0, mask="material", width_um=300.0)
    assert masks.illumination_for(mat[1], 0.0, 0.35e-3, 0.5e-3).center == pytest.approx(0.5e-3)
    given = stage(intensity_mW_cm2=45.0, mask="screen", width_um=300.0, center_um=200.0)
    assert masks.illumination_for(given[1], 0.0, 0.35e-3, 0.5e-3).center == pytest.approx(200 * UM)


def test_lab_centre_between_clamps_or_centre_of_mass():
    x = np.array([[0.0, 0.0], [0.0, 1.0], [0.5, 0.2], [0.7, 0.0], [0.7, 1.0]])
    m = np.array([1.0, 1.0, 1.0, 1.0, 1.0])
    assert masks.lab_center(x, m, (np.array([0, 1]), np.array([3, 4]))) == pytest.approx(0.35)
    assert masks.lab_center(x, m, None) == pytest.approx(1.9 / 5)


def test_node_edges_carry_the_exact_lit_length_wherever_the_edges_fall():
    # light.mask_edge = "node": a row of nodes spaced w apart, each lit by the lit fraction of
    # its own w-wide segment, carries exactly the aperture's width (the sharp rule is off by
    # up to a node spacing, and jumps as an edge passes a node)
    w = 0.25
    x = np.arange(-40, 41) * w
    for centre in np.linspace(0.0, w, 7):
        for width in (3.0, 3.1, 3.3, 0.1):
            ill = masks.Illumination(kind="aperture", intensity=1.0, width=width, center=centre)
            f = ill.lab_factor(x, 0.0, edge_width=w)
            assert f.sum() * w == pytest.approx(width, rel=1e-12)
            assert np.all((f >= 0.0) & (f <= 1.0))
            sharp = ill.lab_factor(x, 0.0)
            assert np.array_equal(f == 1.0, (sharp == 1.0) & (np.abs(x - centre) <= 0.5 * width - 0.5 * w))
    # a screen leaves exactly its width dark; edge width 0 is the sharp rule
    screen = masks.Illumination(kind="screen", intensity=1.0, width=2.2, center=0.1)
    assert (1.0 - screen.lab_factor(x, 0.0, edge_width=w)).sum() * w == pytest.approx(2.2, rel=1e-12)
    assert np.array_equal(screen.lab_factor(x, 0.0, edge_width=0.0), screen.lab_factor(x, 0.0))


def test_smooth_edges_keep_the_lit_length_and_have_no_kinks():
    # light.mask_edge = "smooth": each edge the indicator convolved with a triangle (a box with
    # a box), so the light keeps the aperture's integral exactly and rises C1 over edge_width
    w = 0.6
    x = np.linspace(-6.0, 6.0, 240001)
    dx = x[1] - x[0]
    for width in (3.0, 0.4):  # wider and narrower than the ramp
        ill = masks.Illumination(kind="aperture", intensity=1.0, width=width, center=0.2)
        f = ill.lab_factor(x, 0.0, edge_width=-w)
        assert np.trapezoid(f, x) == pytest.approx(width, rel=1e-9)
        assert np.all((f >= 0.0) & (f <= 1.0))
        slope = np.diff(f) / dx
        assert np.max(np.abs(np.diff(slope))) < 1e-3 * np.max(np.abs(slope))  # no jump in the slope
    ill = masks.Illumination(kind="aperture", intensity=1.0, width=3.0, center=0.0)
    left = -1.5
    at = ill.lab_factor(np.array([left - 0.5 * w, left, left + 0.5 * w, 0.0]), 0.0, edge_width=-w)
    np.testing.assert_allclose(at, [0.0, 0.5, 1.0, 1.0], atol=1e-15)
    # a row of nodes: the sum of the light's sensitivity to a common shift, at one edge, is
    # smooth in the shift; the "node" rule's jumps as a node enters or leaves its window
    row = np.arange(-40, 1) * 0.25  # the left edge's side

    def gains(edge_width):
        return np.array([np.sum(ill.lab_factor(row + s + 1e-7, 0.0, edge_width=edge_width)
                                - ill.lab_factor(row + s - 1e-7, 0.0, edge_width=edge_width)) / 2e-7
                         for s in np.linspace(0.0, 0.25, 101)])

    smooth, node = gains(-w), gains(0.3)  # the "node" window wider than the spacing
    assert np.max(np.abs(np.diff(smooth))) < 0.05 * np.max(np.abs(smooth))
    assert np.max(np.abs(np.diff(node))) > 0.2 * np.max(np.abs(node))  # 1 or 2 nodes in it
