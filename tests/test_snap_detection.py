"""Outcome detection on synthetic mid-span histories."""

import numpy as np
import pytest

from lcetaichi.fe.measure import classify_state, first_crossing, snap_outcome

H = 30e-6
T = np.linspace(0.0, 10.0, 1001)


def test_no_crossing_is_no_snap():
    d = -300e-6 + 20e-6 * np.sin(T)
    out = snap_outcome(T, d, H, start=1.0)
    assert out == {"initial_state": "down", "final_state": "down", "snapped": False, "snap_time_s": None}


def test_one_crossing_is_a_snap_at_the_crossing():
    d = -300e-6 * np.tanh(4.0 - T)  # down, crosses zero at t = 4, ends up
    out = snap_outcome(T, d, H, start=1.0)
    assert out["initial_state"] == "down" and out["final_state"] == "up" and out["snapped"]
    assert out["snap_time_s"] == pytest.approx(4.0, abs=1e-3)


def test_a_crossing_and_back_is_not_a_snap():
    d = -300e-6 + 400e-6 * np.exp(-((T - 5.0) ** 2))  # swings up through zero and back down
    assert first_crossing(T, d) is not None
    out = snap_outcome(T, d, H, start=1.0)
    assert out["final_state"] == "down" and not out["snapped"] and out["snap_time_s"] is None


def test_crossings_before_the_start_do_not_count():
    d = 300e-6 * np.tanh(T - 0.5)  # the preparation stage swung it from down to up
    out = snap_outcome(T, d, H, start=2.0)
    assert out["initial_state"] == "up" and not out["snapped"]


def test_flat_is_neither_state():
    assert classify_state(0.01 * H, H) == "flat"
    assert classify_state(-0.2 * H, H) == "down"
    assert classify_state(0.2 * H, H) == "up"
