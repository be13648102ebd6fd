"""Repeated snapping, read from a run's snaps and trajectory (numpy only): how many cycles, how
long each, how large, and which way the snap travels.

The Poincaré section is the snap in the first snap's direction (down -> up, say): the strip
passes it once a cycle.  The interval from the first section to the second is the transient
(the strip starts from the dark state, not from the cycle); `cycles` counts the complete
cycles after it and `period_s` is their median length.  `amplitude_um` is half the mid-span
deflection's peak-to-peak over those cycles.  `travel_direction`: where a snap sets off along
the strip - the part of the mid-surface already past the clamp line at the crossing lies to one
side of the middle, and the inversion runs from there to the other side: +1 when it runs
towards +x (it started on the left), -1 towards -x, 0 for a snap that starts in the middle or
snaps that disagree.
"""

from __future__ import annotations

import numpy as np

# a snap sets off to one side when the flipped part's centroid is this far from the middle
# (a fraction of the span); nearer, it starts in the middle
SIDE_FRACTION = 0.05


def find_cycles(snaps: list[dict], arrays: dict, thickness: float) -> dict:
    """{cycles, period_s, amplitude_um, travel_direction} (see the module's text); 0 / None /
    None / 0 when the strip does not go round a cycle after the transient."""
    out = {"cycles": 0, "period_s": None, "amplitude_um": None, "travel_direction": 0}
    if not snaps:
        return out
    out["travel_direction"] = _direction([_side(s, arrays, thickness) for s in snaps])
    way = (snaps[0]["from"], snaps[0]["to"])
    section = np.array([s["time_s"] for s in snaps if (s["from"], s["to"]) == way])
    if len(section) < 3:
        return out
    intervals = np.diff(section)[1:]
    t, d = arrays["time"], arrays["mid_deflection"]
    within = (t >= section[1]) & (t <= section[-1])
    later = [s for s in snaps if section[1] <= s["time_s"] <= section[-1]]
    out.update(cycles=int(len(intervals)), period_s=float(np.median(intervals)),
               amplitude_um=float(0.5 * np.ptp(d[within]) * 1e6),
               travel_direction=_direction([_side(s, arrays, thickness) for s in later]))
    return out


def _side(snap: dict, arrays: dict, thickness: float) -> int:
    """+1 / -1 / 0: the direction this snap's inversion runs along the strip, from the snapshot
    nearest its crossing."""
    times = np.asarray(arrays.get("snap_time", ()), dtype=float)
    if not len(times):
        return 0
    k = int(np.argmin(np.abs(times - snap["time_s"])))
    x = np.asarray(arrays["snap_x"][k])[np.asarray(arrays["mid_surface"])]
    y = x[:, 1] - 0.5 * thickness  # the deflection from the clamp line
    flipped = (y > 0) if snap["to"] == "up" else (y < 0)
    if not flipped.any() or flipped.all():
        return 0
    middle = 0.5 * (x[0, 0] + x[-1, 0])
    offset = (float(x[flipped, 0].mean()) - middle) / max(abs(x[-1, 0] - x[0, 0]), 1e-30)
    if abs(offset) < SIDE_FRACTION:
        return 0
    return 1 if offset < 0 else -1  # it started left of the middle: it runs towards +x


def _direction(sides: list[int]) -> int:
    """The snaps' common direction, or 0 where they disagree (or there are none)."""
    return sides[0] if sides and all(s == sides[0] for s in sides) else 0
