"""Repeated snapping (sim/cycles.py) against a trajectory in closed form: a strip that snaps up
and back down with a known period, and an inversion front that starts on a known side."""

import numpy as np

from lcetaichi.sim.cycles import find_cycles

H = 30e-6


def _periodic(period=3.0, first=1.2, n_up=5, side=+1):
    """Up snaps at first, first + 1.1 (a transient), then every `period`; down snaps halfway;
    snapshots at each crossing with the flipped part on the left (side +1) or right (-1)."""
    ups = [first, first + 1.1] + [first + 1.1 + period * k for k in range(1, n_up - 1)]
    snaps, times = [], []
    for k, t_up in enumerate(ups):
        snaps.append({"time_s": t_up, "from": "down", "to": "up"})
        if k + 1 < len(ups):
            snaps.append({"time_s": 0.5 * (t_up + ups[k + 1]), "from": "up", "to": "down"})
    t = np.linspace(0.0, ups[-1] + 1.0, 20001)
    d = np.full_like(t, -300e-6)
    for s in snaps:  # the deflection follows the snaps: +300 um after an up snap, -300 after a down
        d[t >= s["time_s"]] = 300e-6 if s["to"] == "up" else -300e-6
    X = np.linspace(0.0, 700e-6, 41)
    snap_x = []
    for s in snaps:
        y = np.where(X < 350e-6, 1.0, -1.0) * side * (1 if s["to"] == "up" else -1) * 100e-6
        snap_x.append(np.stack([X, 0.5 * H + y], axis=1))
        times.append(s["time_s"])
    arrays = {"time": t, "mid_deflection": d, "snap_time": np.array(times),
              "snap_x": np.array(snap_x), "mid_surface": np.arange(41)}
    return snaps, arrays


def test_cycles_period_amplitude_and_direction_of_a_known_oscillation():
    snaps, arrays = _periodic(period=3.0, n_up=6, side=+1)
    found = find_cycles(snaps, arrays, H)
    assert found["cycles"] == 4  # 6 up snaps: 5 intervals, the first a transient
    assert abs(found["period_s"] - 3.0) < 1e-12
    assert abs(found["amplitude_um"] - 300.0) < 1e-9
    assert found["travel_direction"] == 1  # the flipped part on the left: it runs towards +x
    assert find_cycles(*_periodic(side=-1), H)["travel_direction"] == -1


def test_one_snap_is_no_cycle_and_mixed_directions_are_none():
    snaps, arrays = _periodic(n_up=2)
    found = find_cycles(snaps[:1], arrays, H)
    assert found["cycles"] == 0 and found["period_s"] is None and found["amplitude_um"] is None
    assert find_cycles([], arrays, H) == {"cycles": 0, "period_s": None, "amplitude_um": None,
                                          "travel_direction": 0}
    snaps, arrays = _periodic(n_up=5, side=+1)
    arrays["snap_x"][3][:, 1] = 0.5 * H - (arrays["snap_x"][3][:, 1] - 0.5 * H)  # one runs the other way
    assert find_cycles(snaps, arrays, H)["travel_direction"] == 0
