"""Initial shapes: the reference strip laid onto a buckled centreline.

A clamped strip compressed to end distance L0 (1 - eps) is started on its first buckling mode,
theta(s) = A sin(2 pi s / L0) (pinned: A cos(pi s / L0)), with A fixed by the end distance:
int_0^L0 cos(theta) ds = L0 J0(A) = L0 (1 - eps).  The sign of A picks "up" or "down"; this
is the removable imperfection of SPEC section 2 - it only chooses the basin, and the dark
relaxation that follows finds the true equilibrium (the exact elastica, not this sine).
An optional small antisymmetric component breaks the left-right symmetry.
"""

from __future__ import annotations

import numpy as np

from lcetaichi.fe.mesh import StripMesh


def bessel_j0_j1(a: float) -> tuple[float, float]:
    """J0(a) and J1(a) from Bessel's integrals over one period, (1/2 pi) int cos(a sin t) dt and
    (1/2 pi) int sin(a sin t) sin t dt, by the trapezoid rule: on a periodic analytic integrand
    its error falls like (a/2)^M / M!, below round-off at M = 32 for |a| < 3.  (Importing
    scipy.special for the one root below would add to every run's start.)"""
    t = np.arange(32) * (2.0 * np.pi / 32)
    s = np.sin(t)
    return float(np.mean(np.cos(a * s))), float(np.mean(np.sin(a * s) * s))


def mode_amplitude(prestrain: float) -> float:
    """Slope amplitude A with J0(A) = 1 - prestrain (first zero of J0 is at 2.405).

    Newton's method on J0 (J0' = -J1), from the small-angle root 2 sqrt(prestrain): J0 is
    decreasing and concave where it starts (A < 1.84) and its convex tail is short, so the
    iteration converges monotonically in a few steps.  Not scipy.optimize.brentq: importing
    scipy.optimize would add to every run's start (benchmarks/startup.py times the start)."""
    if prestrain <= 0.0:
        return 0.0
    if prestrain >= 1.0:
        raise ValueError(f"prestrain must be below 1, got {prestrain}")
    target = 1.0 - prestrain
    a = min(2.0 * np.sqrt(prestrain), 2.4048)
    for _ in range(50):
        j0, j1 = bessel_j0_j1(a)
        step = (j0 - target) / j1
        a = min(a + step, 2.4048)
        if abs(step) <= 1e-15 * a:
            break
    return float(a)


def buckled_positions(mesh: StripMesh, boundary: str, prestrain: float, initial: str,
                      asymmetry: float = 0.0, poisson: float = 0.5) -> np.ndarray:
    """Node positions of the strip laid onto the buckled centreline (mid-surface at y = h0/2).

    asymmetry: amplitude [m] of an added antisymmetric (full-sine) deflection, for breaking the
    left-right symmetry; 0 keeps the shape exactly symmetric.
    poisson: plane-strain Poisson ratio lambda / (lambda + 2 mu).  Bending strains fibres by
    -kappa z; letting the thickness follow (eps_yy = -poisson eps_xx, so a point at z sits at
    z + poisson kappa z^2 / 2 along the normal) starts the strip with no through-thickness
    stress.  Without it, 12/13 of the seed's energy is a thickness-wise strain that leaves as
    violent bulk waves.
    """
    L, h = mesh.length, mesh.thickness
    X, Y = mesh.node_X[:, 0], mesh.node_X[:, 1]
    if initial == "flat" or prestrain <= 0.0 or boundary == "free":
        scale = 1.0 if boundary == "free" else 1.0 - prestrain
        return np.stack([X * scale, Y], axis=1)
    sign = 1.0 if initial == "up" else -1.0
    A = sign * mode_amplitude(prestrain)
    s = np.linspace(0.0, L, 4001)
    if boundary == "clamped":
        theta = A * np.sin(2.0 * np.pi * s / L)
    else:  # pinned
        theta = A * np.cos(np.pi * s / L)
    # antisymmetric perturbation: clamped w = a (sin ks - sin 2ks / 2), k = 2 pi / L, whose
    # slope vanishes at both ends; pinned w = a sin ks
    if asymmetry:
        k = 2.0 * np.pi / L
        if boundary == "clamped":
            theta = theta + asymmetry * k * (np.cos(k * s) - np.cos(2.0 * k * s))
        else:
            theta = theta + asymmetry * k * np.cos(k * s)
    dx, dy = np.cos(theta), np.sin(theta)
    cx = np.concatenate([[0.0], np.cumsum(0.5 * (dx[1:] + dx[:-1]) * np.diff(s))])
    cy = np.concatenate([[0.0], np.cumsum(0.5 * (dy[1:] + dy[:-1]) * np.diff(s))])
    # rescale x so the ends sit exactly at the clamp distance despite the perturbation
    cx *= (1.0 - prestrain) * L / cx[-1]
    xc = np.interp(X, s, cx)
    yc = np.interp(X, s, cy)
    th = np.interp(X, s, theta)
    kappa = np.interp(X, s, np.gradient(theta, s))
    z = Y - 0.5 * h
    z = z + 0.5 * poisson * kappa * z * z
    return np.stack([xc - z * np.sin(th), 0.5 * h + yc + z * np.cos(th)], axis=1)
