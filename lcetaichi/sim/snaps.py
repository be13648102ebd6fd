"""What each snap of a run was, read from its trajectory (numpy only): when it crossed, from
which state to which, the energy it released, how it moved and how fast.

A snap is a sign change of the mid-span deflection after light-on between two buckled states
(`fe.measure.classify_state`) of comparable depth: the deepest the strip gets on either side
is at least TRANSIT_FRACTION of the other's (over the top and straight back is no snap).

The two states a snap joins are taken at rest, so that the release is the snap's and not its
ringing's:
- **before**: the last equilibrium before the crossing (a quasi-static run: the fold, the last
  stable state on the path, from `stability_time`); an explicit run has no equilibria, so the
  last sample before the crossing whose kinetic energy is at most REST_KINETIC of the snap's
  peak (the strip still creeping with the light);
- **after**: the first equilibrium after it (quasi-static, once the snap has settled); an
  explicit run rings about the new state, so the least stored energy over the ringing window
  (the ringing passes through the equilibrium, where its potential part vanishes).

Times are on each quantity's own clock: the crossing on the light's (physical seconds, the
trajectory's `time`), the transit, speeds and the snap's power on the mechanics' (a quasi-static
run: the same; an explicit run: compressed, one physical second of light being
`mech_seconds_per_second` mechanical seconds, reported beside them).
"""

from __future__ import annotations

import numpy as np

from lcetaichi.fe.measure import classify_state
from lcetaichi.io.transit import TRANSIT_FRACTION, transit_interval

REST_KINETIC = 1e-3  # an explicit run's "at rest": kinetic energy over the snap's peak


def crossings(time: np.ndarray, deflection: np.ndarray, start: float) -> list[tuple[float, int, int]]:
    """(time, the last sample before it, the first past it) of each sign change of the
    deflection after `start` (samples at exactly 0 skipped), interpolated linearly."""
    t, d = np.asarray(time, dtype=float), np.asarray(deflection, dtype=float)
    nz = np.nonzero((np.sign(d) != 0) & (t >= start))[0]
    found = []
    for i0, i1 in zip(nz[:-1], nz[1:]):
        if np.sign(d[i0]) != np.sign(d[i1]):
            found.append((float(t[i0] + (t[i1] - t[i0]) * d[i0] / (d[i0] - d[i1])), int(i0), int(i1)))
    return found


def find_snaps(arrays: dict, thickness: float, light_on: float | None, mech_per_second: float,
               window_s: float, volume: float) -> list[dict]:
    """Each snap of a run (see the module's text), in time order.

    arrays: the trajectory (`Recorder.arrays`); thickness [m]; light_on [s] (None: never lit,
    crossings counted from 0); window_s [s]: the snap's duration scale on the light's clock (the ringing an
    explicit run's `after` is read over is twice it); volume [m^2]: the strip's per unit
    depth, for energy densities."""
    t, d = arrays["time"], arrays["mid_deflection"]
    stored = arrays["energy_elastic"] + arrays["energy_nematic"]
    kinetic = arrays["energy_kinetic"]
    equilibria = np.asarray(arrays.get("stability_time", np.zeros(0)), dtype=float)
    start = light_on if light_on is not None else 0.0
    found = crossings(t, d, start)
    snaps = []
    for k, (t_cross, i0, i1) in enumerate(found):
        i_prev = found[k - 1][2] if k else 0
        i_next = found[k + 1][2] if k + 1 < len(found) else len(t)
        new, old = np.abs(d[i1:i_next]), np.abs(d[i_prev:i1])
        # the depth of the state it arrives in: the last sample's for the run's last state
        # (the rule the movie's transit uses), else the segment's typical (at rest) value
        depth = float(new[-1] if i_next == len(t) else np.median(new))
        if (classify_state(depth, thickness) == "flat" or not len(old)
                or classify_state(float(old.max()), thickness) == "flat"
                or min(new.max(), old.max()) < TRANSIT_FRACTION * max(new.max(), old.max())):
            continue  # over the top and straight back: the two sides are not two states
        i_from = i_prev if k else int(np.searchsorted(t, start))
        snaps.append(_one_snap(arrays, stored, kinetic, equilibria, t_cross, i_from, i0, i1,
                               i_next, depth, mech_per_second, window_s, volume, light_on))
    return snaps


def _one_snap(arrays, stored, kinetic, equilibria, t_cross, i_from, i0, i1, i_next, depth,
              mps, window_s, volume, light_on) -> dict:
    t, d, mid_x = arrays["time"], arrays["mid_deflection"], arrays["mid_x"]
    eq_before = equilibria[equilibria < t_cross]
    eq_after = equilibria[(equilibria > t_cross) & (equilibria <= t[i_next - 1])]
    if len(eq_before):  # quasi-static: the last equilibrium, the first one after
        i_before = int(np.searchsorted(t, eq_before[-1]))
    else:
        lo = max(0, int(np.searchsorted(t, t_cross - window_s)))
        peak = float(kinetic[lo:i_next].max()) if i_next > lo else 0.0
        rest = np.nonzero(kinetic[:i1] <= REST_KINETIC * peak)[0]
        i_before = int(rest[-1]) if len(rest) else 0
    if len(eq_after):
        i_after = int(np.searchsorted(t, eq_after[0]))
    else:
        ring = np.nonzero((t >= t_cross) & (t <= t_cross + 2.0 * window_s))[0]
        ring = ring[ring < i_next]
        i_after = int(ring[np.argmin(stored[ring])]) if len(ring) else i_next - 1
    release = (stored[i_before] - stored[i_after]) / volume * 1e-3  # J/m^3 -> mJ/cm^3
    leave, arrive = transit_interval(t, d, t_cross, depth=depth, exact=True)
    transit_ms = (arrive - leave) * mps * 1e3
    # sideways: from the laid (symmetric) state's mid-span, over the path since the last
    # crossing (or light-on) up to this one
    swing = (mid_x[i_from:i1] - mid_x[0]) * 1e6
    largest = float(swing[np.argmax(np.abs(swing))]) if len(swing) else 0.0
    moving = slice(i_before, max(i_after, i1) + 1)
    dt = np.diff(t[moving]) * mps
    steps = np.hypot(np.diff(mid_x[moving]), np.diff(arrays["mid_y"][moving]))
    speed = float(np.max(steps[dt > 0] / dt[dt > 0])) if np.any(dt > 0) else 0.0
    after_light = t_cross - light_on if light_on is not None else None
    return {
        "time_s": t_cross, "time_after_light_s": after_light,
        "from": "up" if d[i0] > 0 else "down", "to": "up" if d[i1] > 0 else "down",
        "energy_release_mJ_cm3": float(release),
        "released_between_s": [float(t[i_before]), float(t[i_after])],
        "transit_ms": float(transit_ms),
        # the mid-span's sideways displacement at the state it set off from (the fold), and
        # the largest before the crossing (signed; + is +x)
        "swing_at_fold_um": float(mid_x[i_before] - mid_x[0]) * 1e6,
        "largest_swing_um": largest,
        "peak_speed_mm_s": speed * 1e3,
        # mJ/cm^3 per ms = W/cm^3: over the transit, and from light-on to the crossing
        "mean_power_snap_W_cm3": float(release / transit_ms) if transit_ms > 0 else None,
        "mean_power_from_light_W_cm3": (float(release / (after_light * 1e3))
                                        if after_light else None),
    }
