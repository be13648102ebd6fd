"""When a run's strip is "in transit" between its two buckled states, and which snapshots a
movie shows (numpy only).

In transit (the one definition the renderer and the tests use): from the last trajectory
sample before the snap's crossing at which the mid-span deflection is still at least
TRANSIT_FRACTION of the final state's |deflection| (the strip leaves its old state) to the
first sample after the crossing at which it is again (it arrives in the new one).  A snap from
-230 µm to +280 µm is in transit while |deflection| < 140 µm, about 25 ms at the draft preset.

`pick_frames` spreads a movie's frames evenly in time, except that at least
MIN_TRANSIT_FRAMES of them (or every snapshot in transit, when the run kept fewer) lie in
transit: the recorder (`sim.recorder`) keeps every chunk around a snap for this.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TRANSIT_FRACTION", "MIN_TRANSIT_FRAMES", "transit_interval", "in_transit",
           "pick_frames"]

TRANSIT_FRACTION = 0.5
MIN_TRANSIT_FRAMES = 12


def transit_interval(time, deflection, snap_time: float | None, depth: float | None = None,
                     exact: bool = False) -> tuple[float, float] | None:
    """(t_leave, t_arrive) [s] of the snap crossing at snap_time (None: no snap, no interval).

    time, deflection: the trajectory (every chunk; deflection [m] of the mid-span).  depth: the
    |deflection| of the state it arrives in (default the last sample's: a run's one snap).
    exact: the times at which |deflection| passes TRANSIT_FRACTION * depth, interpolated
    linearly between the samples (the duration a summary reports); else the samples themselves
    (the frames a movie shows)."""
    if snap_time is None:
        return None
    t = np.asarray(time, dtype=float)
    d = np.abs(np.asarray(deflection, dtype=float))
    if len(t) == 0:
        return None
    level = TRANSIT_FRACTION * (d[-1] if depth is None else depth)
    settled = d >= level
    before = np.nonzero(settled & (t <= snap_time))[0]
    after = np.nonzero(settled & (t >= snap_time))[0]
    t_leave = float(t[before[-1]]) if len(before) else float(t[0])
    t_arrive = float(t[after[0]]) if len(after) else float(t[-1])
    if exact:
        if len(before) and before[-1] + 1 < len(t):
            t_leave = _passes(t, d, before[-1], before[-1] + 1, level)
        if len(after) and after[0] > 0:
            t_arrive = _passes(t, d, after[0] - 1, after[0], level)
    return t_leave, t_arrive


def _passes(t: np.ndarray, d: np.ndarray, i: int, j: int, level: float) -> float:
    """When |deflection| passes `level` between samples i and j (linear in between)."""
    if d[j] == d[i]:
        return float(t[i])
    return float(t[i] + (t[j] - t[i]) * (level - d[i]) / (d[j] - d[i]))


def in_transit(times, interval: tuple[float, float] | None) -> np.ndarray:
    """Which of `times` [s] lie strictly inside the transit interval (all False without one)."""
    times = np.asarray(times, dtype=float)
    if interval is None:
        return np.zeros(times.shape, dtype=bool)
    return (times > interval[0]) & (times < interval[1])


def _evenly(t: np.ndarray, candidates: np.ndarray, count: int, lo: float, hi: float) -> list[int]:
    """Up to `count` of the candidate indices nearest to `count` equally spaced times."""
    if count <= 0 or len(candidates) == 0:
        return []
    targets = np.linspace(lo, hi, count)
    picked = list(dict.fromkeys(int(candidates[np.argmin(np.abs(t[candidates] - g))])
                                for g in targets))
    unused = np.setdiff1d(candidates, picked)
    short = min(count, len(candidates)) - len(picked)
    if short > 0:  # nearest-time picks repeated: add unused ones, evenly by index
        picked += [int(i) for i in unused[np.linspace(0, len(unused) - 1, short).round().astype(int)]]
    return picked


def pick_frames(snap_time, count: int, interval: tuple[float, float] | None = None,
                t_from: float | None = None, t_to: float | None = None) -> list[int]:
    """Snapshot indices of a movie of `count` frames (fewer when the run kept fewer distinct
    snapshots), in time order: evenly spread in time over [t_from, t_to] (default the whole
    run; the last snapshot in it always shown), and at least MIN_TRANSIT_FRAMES (or half the
    frames) in transit when the snap lies inside."""
    t = np.asarray(snap_time, dtype=float)
    if len(t) == 0 or count <= 0:
        return []
    lo = t[0] if t_from is None else t_from
    hi = t[-1] if t_to is None else t_to
    inside = np.nonzero((t >= lo) & (t <= hi))[0]
    if len(inside) == 0:
        return []
    moving = inside[in_transit(t[inside], interval)]
    n_moving = min(len(moving), max(MIN_TRANSIT_FRAMES, count // 2), count)
    picked = []
    if n_moving:
        picked += _evenly(t, moving, n_moving, t[moving[0]], t[moving[-1]])
    rest = np.setdiff1d(inside, moving)
    # the last snapshot is nearest the last target, so it is always among them
    picked += _evenly(t, rest, count - len(picked), t[inside[0]], t[inside[-1]])
    picked.append(int(inside[-1]))
    return sorted(set(picked))
