"""A run's snaps from its trajectory (sim/snaps.py) against a snap written in closed form:
the mid-span goes from -D to +D as D tanh(u), u = (t - t0) / T, swinging sideways by
S sech(u) - S (it sets off from the symmetric state and leans one way as it goes over).
Then |deflection| < D / 2 for |u| < atanh(1/2) (the transit: 2 T atanh(1/2)), the peak speed is
that of the vertical motion at u = 0, D / T (the sideways motion is at rest there), and the
release is the stored-energy drop between the states at rest on either side."""

import numpy as np
import pytest

from lcetaichi.sim.snaps import find_snaps

D, T, T0, S = 250e-6, 2e-4, 1.0, -60e-6  # m, s, s, m
THICKNESS, VOLUME = 30e-6, 1e-3 * 30e-6
E_BEFORE, E_AFTER = 5.0e-3, 3.5e-3  # J/m: stored energy at rest before and after


def trajectory(times, snaps_at=(T0,), equilibria=True, back=False):
    t = np.asarray(times, dtype=float)
    d = -D * np.ones_like(t)
    x = np.zeros_like(t)
    stored = np.full_like(t, E_BEFORE)
    for k, t0 in enumerate(snaps_at):
        u = (t - t0) / T
        sign = 1.0 if k % 2 == 0 else -1.0
        d = d + sign * D * (np.tanh(u) + 1.0)
        x = x + S / np.cosh(np.clip(u, -700, 700))  # it leans over the top and back
        stored = stored - (E_BEFORE - E_AFTER) * 0.5 * (np.tanh(u) + 1.0)
    if back:  # over the top and straight back: a crossing that never arrives
        u = (t - T0) / T
        d = -D + 1.3 * D * np.exp(-u * u)  # to +0.3 D: over the clamp line, not into "up"
        stored = np.full_like(t, E_BEFORE)
    arrays = {"time": t, "mid_deflection": d, "mid_x": x, "mid_y": d,
              "energy_elastic": stored, "energy_nematic": np.zeros_like(t),
              "energy_kinetic": np.zeros_like(t)}
    if equilibria:  # a quasi-static run's: the path before, the settled states after
        far = np.abs(t[:, None] - np.asarray(snaps_at)[None, :]).min(axis=1) > 20 * T
        arrays["stability_time"] = t[far]
    return arrays


def _snaps(arrays, light_on=0.5):
    return find_snaps(arrays, THICKNESS, light_on, 1.0, 20 * T, VOLUME)


def test_a_snap_in_closed_form():
    t = np.concatenate([np.linspace(0.5, T0 - 50 * T, 200), T0 + T * np.linspace(-50, 50, 2001),
                        np.linspace(T0 + 51 * T, 1.5, 200)])
    (snap,) = _snaps(trajectory(t))
    assert snap["from"] == "down" and snap["to"] == "up"
    assert snap["time_s"] == pytest.approx(T0, abs=1e-9)
    assert snap["time_after_light_s"] == pytest.approx(T0 - 0.5, abs=1e-9)
    assert snap["transit_ms"] == pytest.approx(2 * T * np.arctanh(0.5) * 1e3, rel=1e-4)
    assert snap["peak_speed_mm_s"] == pytest.approx(D / T * 1e3, rel=2e-3)  # samples 0.05 T apart
    # rest to rest: the stored energy's drop, per volume (J/m^3 -> mJ/cm^3)
    assert snap["energy_release_mJ_cm3"] == pytest.approx((E_BEFORE - E_AFTER) / VOLUME * 1e-3,
                                                          rel=1e-6)
    assert snap["largest_swing_um"] == pytest.approx(S * 1e6, rel=1e-3)  # at the top, u = 0
    assert snap["mean_power_snap_W_cm3"] == pytest.approx(
        snap["energy_release_mJ_cm3"] / snap["transit_ms"])


def test_without_equilibria_the_states_at_rest_come_from_the_motion():
    """An explicit run: no equilibria; kinetic energy marks the rest before, the least stored
    energy of the ringing the rest after."""
    t = np.concatenate([np.linspace(0.5, T0 - 50 * T, 200), T0 + T * np.linspace(-50, 50, 2001),
                        np.linspace(T0 + 51 * T, 1.5, 200)])
    arrays = trajectory(t, equilibria=False)
    u = (t - T0) / T
    released = E_BEFORE - arrays["energy_elastic"]
    # energy conserved as it sets off (kinetic = released), damped out after the crossing
    arrays["energy_kinetic"] = released * np.exp(-np.clip(u, 0.0, None))
    (snap,) = _snaps(arrays)
    # the rest before: kinetic at most REST_KINETIC of the peak, so released to 1e-3 of it
    assert snap["energy_release_mJ_cm3"] == pytest.approx((E_BEFORE - E_AFTER) / VOLUME * 1e-3,
                                                          rel=2e-3)


def test_a_crossing_and_back_is_no_snap_and_two_snaps_are_two():
    t = np.linspace(0.5, 3.0, 200001)
    assert _snaps(trajectory(t, back=True)) == []
    two = _snaps(trajectory(t, snaps_at=(1.0, 2.0)))
    assert [(s["from"], s["to"]) for s in two] == [("down", "up"), ("up", "down")]
    assert [s["time_s"] for s in two] == pytest.approx([1.0, 2.0], abs=1e-7)
    assert [s["energy_release_mJ_cm3"] for s in two] == pytest.approx(
        [(E_BEFORE - E_AFTER) / VOLUME * 1e-3] * 2, rel=1e-6)
