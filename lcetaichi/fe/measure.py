"""Observables of a deformed strip, from node positions alone (numpy; no Taichi)."""

from __future__ import annotations

import numpy as np

from lcetaichi.fe.mesh import StripMesh

# A strip is "flat" when its mid-span deflection is below this fraction of its thickness.
FLAT_FRACTION = 0.05


def largest_move(d) -> float:
    """The largest nodal distance of a displacement: (N, 2), or flat (x0, y0, x1, y1, ...)."""
    d = np.asarray(d, dtype=np.float64).reshape(-1, 2)
    return float(np.max(np.hypot(d[:, 0], d[:, 1]))) if d.size else 0.0


def midspan_deflection(mesh: StripMesh, x: np.ndarray) -> float:
    """Mid-surface height at mid-span above the reference mid-surface line y = h0/2 [m]."""
    return float(x[mesh.midspan_node, 1] - 0.5 * mesh.thickness)


def classify_state(deflection: float, thickness: float) -> str:
    """'up' (away from the light, +y), 'down' (towards it) or 'flat'."""
    if deflection > FLAT_FRACTION * thickness:
        return "up"
    if deflection < -FLAT_FRACTION * thickness:
        return "down"
    return "flat"


def mid_surface_angle(mesh: StripMesh, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference arc length S0, tangent angle theta and stretch ds/dS0 along the mid-surface.

    Second-order finite differences along the mid-surface row of nodes (one-sided at the ends,
    where they equal the end element's own quadratic interpolation).
    """
    ids = mesh.mid_surface
    X = mesh.node_X[ids, 0]
    p = x[ids]
    dp = np.gradient(p, X, axis=0, edge_order=2)
    theta = np.unwrap(np.arctan2(dp[:, 1], dp[:, 0]))
    stretch = np.hypot(dp[:, 0], dp[:, 1])
    return X, theta, stretch


def curvature(mesh: StripMesh, x: np.ndarray, central: float = 0.6) -> tuple[float, float]:
    """Mean curvature of the mid-surface over the central fraction of the strip.

    Returns (per reference length, per current length) in rad/m, positive when the strip bends
    towards the light (its centre of curvature below it, ends curling down: d theta / dS0 < 0).
    A straight-line fit of theta against S0 averages out the end boundary layers' influence.
    """
    S0, theta, stretch = mid_surface_angle(mesh, x)
    lo, hi = 0.5 * (1 - central) * mesh.length, 0.5 * (1 + central) * mesh.length
    sel = (S0 >= lo) & (S0 <= hi)
    slope = np.polyfit(S0[sel], theta[sel], 1)[0]
    per_ref = -slope
    per_current = per_ref / float(np.mean(stretch[sel]))
    return float(per_ref), float(per_current)


def length_ratio(mesh: StripMesh, x: np.ndarray) -> float:
    """Current mid-surface arc length over L0."""
    p = x[mesh.mid_surface]
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)) / mesh.length)


def thickness_ratio(mesh: StripMesh, x: np.ndarray) -> float:
    """Current thickness at mid-span (bottom-to-top along the node column) over h0."""
    col = x[mesh.column(mesh.nx)]
    return float(np.sum(np.hypot(*np.diff(col, axis=0).T)) / mesh.thickness)


def first_crossing(time: np.ndarray, deflection: np.ndarray, start: float = 0.0) -> float | None:
    """Time of the first sign change of the deflection after `start` (linear interpolation)."""
    t = np.asarray(time, dtype=float)
    d = np.asarray(deflection, dtype=float)
    sel = t >= start
    t, d = t[sel], d[sel]
    s = np.sign(d)
    nz = np.nonzero(s)[0]
    if len(nz) < 2:
        return None
    s_nz = s[nz]
    change = np.nonzero(s_nz[1:] != s_nz[:-1])[0]
    if len(change) == 0:
        return None
    i0, i1 = nz[change[0]], nz[change[0] + 1]
    return float(t[i0] + (t[i1] - t[i0]) * d[i0] / (d[i0] - d[i1]))


def snap_outcome(time: np.ndarray, deflection: np.ndarray, thickness: float,
                 start: float = 0.0) -> dict:
    """Outcome of a run from its mid-span deflection history.

    The initial state is the state at `start` (the end of the preparation stage), the final
    state the last sample's.  It snapped when both are buckled and differ; the snap time is the
    first sign change after `start`.  A crossing and back is not a snap.
    """
    t = np.asarray(time, dtype=float)
    d = np.asarray(deflection, dtype=float)
    i0 = int(np.searchsorted(t, start, side="left"))
    i0 = min(i0, len(t) - 1)
    initial = classify_state(float(d[i0]), thickness)
    final = classify_state(float(d[-1]), thickness)
    snapped = initial in ("up", "down") and final in ("up", "down") and initial != final
    return {"initial_state": initial, "final_state": final, "snapped": bool(snapped),
            "snap_time_s": first_crossing(t, d, start=t[i0]) if snapped else None}

