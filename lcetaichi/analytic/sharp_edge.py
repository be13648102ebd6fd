"""Discrete large-angle beam model with SHARP lab-frame light edges (the default model).

The strip is cut at the material points ``a_k`` that sit under the mask's lab edges ``x_k``
(``a_k`` are unknowns).  Region ``r`` (between consecutive cuts) has piecewise-constant
``l, b, kappa`` (lit or dark) and ``N_r`` rigid elements of equal reference length
``Delta_r = (A_{r+1} - A_r) / N_r`` (alpha units), angles ``theta_i``: no small-angle
approximation.  Constraints:

    X = sum_i l_i Delta_i cos(theta_i) = 1 - eps,     Y = sum_i l_i Delta_i sin(theta_i) = 0,
    E_k = sum_{i before cut k} l_i Delta_i cos(theta_i) = x_k     (the cut lies under its edge).

Bending lives in hinges between element centres.  A hinge spans half of each neighbouring
element; with a moment ``m`` uniform over that short span, ``theta' = kappa + m/b`` on each
half, so the hinge is two springs in series:

    e_h = (d_h - K_h)^2 / (2 C_h),   d_h = theta_+ - theta_-,
    K_h = sum_halves kappa Delta / 2,   C_h = sum_halves Delta / (2 b)

(an interior hinge in a uniform region gives the usual ``b (d - kappa Delta)^2 / (2 Delta)``;
a hinge on a cut joins the two materials exactly).  Clamped ends add a half hinge to the wall
(theta = 0); pinned ends have none (zero end moment).

Why sharp: the lit region is fixed in the lab, so the energy depends on where the boundary
falls on the material.  Here that dependence is carried exactly by the cut positions ``a_k``,
which the edge constraints tie to the shape; everything is smooth in the unknowns, so the
constrained Hessian contains the boundary terms exactly and converges at second order in
the element size.  Interpolating the properties of the elements that straddle an edge as
smooth functions of their lab x (``DiscreteModel``) gives the same equilibria but an
eigenvalue that converges only slowly with N and depends on the smoothing width (its
constrained Hessian sees the boundary through derivatives of the interpolation, ~1/width).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import qr

from lcetaichi.analytic.kkt import DiscreteState, KktModel, NoEquilibrium
from lcetaichi.analytic.problem import BeamProblem

__all__ = ["SharpEdgeModel", "DiscreteState", "NoEquilibrium"]


class SharpEdgeModel(KktModel):
    """Sharp-edge discrete model; unknowns ``z = (theta_0..theta_{N-1}, a_0..a_{n_e - 1})``.

    ``counts``: elements per region (one more than the number of lab edges inside the span).
    """

    def __init__(self, problem: BeamProblem, counts: tuple[int, ...]):
        self.problem = problem
        span = problem.span
        self.lab_edges = np.array(problem.mask.edges(span), float)
        ne = self.lab_edges.size
        if len(counts) != ne + 1 or min(counts) < 1:
            raise ValueError(f"need {ne + 1} positive element counts, got {counts}")
        self.counts = tuple(int(c) for c in counts)
        self.layout = self.counts
        self.ne = ne
        self.n = int(sum(self.counts))
        lab = np.concatenate([[0.0], self.lab_edges, [span]])
        lit = problem.mask.is_lit(0.5 * (lab[1:] + lab[:-1]))
        mats = [problem.lit if f else problem.dark for f in lit]
        self.region_lit = np.asarray(lit, bool)
        region = np.repeat(np.arange(ne + 1), self.counts)
        self.region = region
        self.l = np.array([mats[r].length_ratio for r in region])
        self.b = np.array([mats[r].stiffness for r in region])
        self.kappa = np.array([mats[r].kappa for r in region])
        n = self.n
        # dDelta_i / da_k (constant): region r spans [A_r, A_{r+1}], A_{k+1} = a_k
        D = np.zeros((n, ne))
        for i, r in enumerate(region):
            if r < ne:
                D[i, r] += 1.0 / self.counts[r]
            if r >= 1:
                D[i, r - 1] -= 1.0 / self.counts[r]
        self.dDelta = D
        self.const_delta = np.where(region == ne, 1.0 / self.counts[ne], 0.0)  # Delta = c + D a
        # hinges: d = G theta, K = Kc Delta, C = Cc Delta
        rows = []
        for i in range(n - 1):
            rows.append(((i, -1.0), (i + 1, 1.0), [i, i + 1]))
        if problem.ends == "clamped":
            rows.insert(0, ((0, 1.0), None, [0]))
            rows.append(((n - 1, -1.0), None, [n - 1]))
        nh = len(rows)
        G = np.zeros((nh, n))
        Kc = np.zeros((nh, n))
        Cc = np.zeros((nh, n))
        for h, (p1, p2, halves) in enumerate(rows):
            for p in (p1, p2):
                if p is not None:
                    G[h, p[0]] += p[1]
            for i in halves:
                Kc[h, i] += 0.5 * self.kappa[i]
                Cc[h, i] += 0.5 / self.b[i]
        self.G, self.Kc, self.Cc = G, Kc, Cc
        self.Ka = Kc @ D  # dK/da (nh, ne), constant
        self.Ca = Cc @ D
        # which elements lie before cut k (cos terms of E_k)
        self.before = np.array([[region[i] <= k for k in range(ne)] for i in range(n)], bool
                               ).reshape(n, ne)

    # ---------------------------------------------------------------- construction helpers
    @classmethod
    def from_profile(cls, problem: BeamProblem, n_elements: int, alpha: np.ndarray,
                     theta: np.ndarray) -> tuple["SharpEdgeModel", np.ndarray]:
        """Model with about ``n_elements`` elements shared out by region length, and the
        initial unknowns taken from the angle profile ``theta(alpha)``."""
        cuts = _cuts_of_profile(problem, alpha, theta)
        lengths = np.diff(np.concatenate([[0.0], cuts, [1.0]]))
        counts = tuple(max(2, int(round(n_elements * w))) for w in lengths)
        model = cls(problem, counts)
        return model, model.initial_guess(alpha, theta, cuts)

    def initial_guess(self, alpha: np.ndarray, theta: np.ndarray,
                      cuts: np.ndarray | None = None) -> np.ndarray:
        """Unknowns from an angle profile: cuts where its lab x crosses the edges."""
        if cuts is None:
            cuts = _cuts_of_profile(self.problem, alpha, theta)
        th = np.interp(self.element_alpha(cuts), alpha, theta)
        return np.concatenate([th, cuts])

    def element_alpha(self, cuts: np.ndarray) -> np.ndarray:
        """Material coordinate of each element centre for cut positions ``cuts``."""
        A = np.concatenate([[0.0], np.asarray(cuts, float), [1.0]])
        out = []
        for r, c in enumerate(self.counts):
            out.append(A[r] + (np.arange(c) + 0.5) * (A[r + 1] - A[r]) / c)
        return np.concatenate(out)

    # ---------------------------------------------------------------- bookkeeping
    @property
    def size(self) -> int:
        return self.n + self.ne

    def deltas(self, z: np.ndarray) -> np.ndarray:
        """Reference length of each element (alpha units)."""
        return self.const_delta + self.dDelta @ z[self.n:]

    def metric(self, z: np.ndarray) -> np.ndarray:
        return self.deltas(z)

    def end_force(self, lam: np.ndarray) -> float:
        """Compressive end force P = multiplier of the X constraint (B0/L0^2)."""
        return float(lam[0])

    def shape(self, z: np.ndarray):
        th, dl = z[: self.n], self.deltas(z)
        X = np.concatenate([[0.0], np.cumsum(self.l * dl * np.cos(th))])
        Y = np.concatenate([[0.0], np.cumsum(self.l * dl * np.sin(th))])
        return self.element_alpha(z[self.n:]), X, Y

    # ---------------------------------------------------------------- energy
    def energy(self, z: np.ndarray, order: int = 2):
        """Energy (B0/L0); with ``order >= 1`` its gradient, with 2 its Hessian."""
        th, dl = z[: self.n], self.deltas(z)
        u = self.G @ th - self.Kc @ dl
        C = self.Cc @ dl
        e = float(np.sum(0.5 * u * u / C))
        if order == 0:
            return e
        q = u / C
        g = np.concatenate([self.G.T @ q, -self.Ka.T @ q - 0.5 * self.Ca.T @ (q * q)])
        if order == 1:
            return e, g
        n = self.n
        H = np.empty((self.size, self.size))
        H[:n, :n] = self.G.T @ (self.G / C[:, None])
        Hta = -self.G.T @ (self.Ka / C[:, None] + self.Ca * (q / C)[:, None])
        H[:n, n:] = Hta
        H[n:, :n] = Hta.T
        cross = self.Ka.T @ (self.Ca * (q / C)[:, None])
        H[n:, n:] = (self.Ka.T @ (self.Ka / C[:, None]) + cross + cross.T
                     + self.Ca.T @ (self.Ca * (q * q / C)[:, None]))
        return e, g, H

    # ---------------------------------------------------------------- constraints
    def constraints(self, z: np.ndarray):
        """c = (X - span, Y, E_k - x_k) and the Jacobian ((2 + n_e), N + n_e)."""
        n, ne = self.n, self.ne
        th, dl = z[:n], self.deltas(z)
        co, si = np.cos(th), np.sin(th)
        seg = self.l * dl
        c = np.empty(2 + ne)
        c[0] = np.sum(seg * co) - self.problem.span
        c[1] = np.sum(seg * si)
        c[2:] = (seg * co) @ self.before - self.lab_edges
        J = np.zeros((2 + ne, self.size))
        J[0, :n] = -seg * si
        J[1, :n] = seg * co
        J[2:, :n] = (-seg * si)[None, :] * self.before.T
        lc = (self.l * co)[:, None] * self.dDelta  # (n, ne)
        ls = (self.l * si)[:, None] * self.dDelta
        J[0, n:] = lc.sum(axis=0)
        J[1, n:] = ls.sum(axis=0)
        J[2:, n:] = self.before.T.astype(float) @ lc
        return c, J

    def constraint_hessian(self, z: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``sum_k lam_k Hess(c_k)``."""
        n = self.n
        th, dl = z[:n], self.deltas(z)
        co, si = np.cos(th), np.sin(th)
        omega = lam[0] + self.before.astype(float) @ lam[2:]  # weight of each cos term
        upsilon = lam[1]
        H = np.zeros((self.size, self.size))
        seg = self.l * dl
        H[np.arange(n), np.arange(n)] = -omega * seg * co - upsilon * seg * si
        Hta = ((-omega * self.l * si + upsilon * self.l * co)[:, None]) * self.dDelta
        H[:n, n:] = Hta
        H[n:, :n] = Hta.T
        return H

    def tangent_basis(self, z: np.ndarray) -> np.ndarray:
        """Orthonormal basis of the null space of the constraint Jacobian."""
        _c, J = self.constraints(z)
        q, _r = qr(J.T, mode="full")
        return q[:, J.shape[0]:]


def _cuts_of_profile(problem: BeamProblem, alpha: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Material points under the lab edges for a profile theta(alpha), integrating x with the
    length factor of wherever each piece sits (lit or dark), rescaled onto the span."""
    edges = problem.mask.edges(problem.span)
    if not edges:
        return np.zeros(0)
    a = np.linspace(0.0, 1.0, 4001)
    th = np.interp(a, alpha, theta)
    da = a[1] - a[0]
    step = np.cos(0.5 * (th[1:] + th[:-1])) * da
    x = np.concatenate([[0.0], np.cumsum(step)])
    for _ in range(6):  # the length factor of a piece depends on where it sits
        mid = 0.5 * (x[1:] + x[:-1])
        l = np.where(problem.mask.is_lit(mid), problem.lit.length_ratio,
                     problem.dark.length_ratio)
        x = np.concatenate([[0.0], np.cumsum(l * step)])
    x *= problem.span / x[-1]
    cuts = []
    for e in edges:
        k = int(np.argmax(x >= e))
        f = (e - x[k - 1]) / (x[k] - x[k - 1])
        cuts.append(a[k - 1] + f * da)
    return np.array(cuts)
