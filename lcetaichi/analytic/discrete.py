"""Discrete large-angle beam model: equilibria and constrained stability (Korner et al. 2020 style).

The strip is ``N`` rigid elements of reference length ``Delta = 1/N`` (alpha units) with angles
``theta_i`` (no small-angle approximation).  Bending lives in hinges at the nodes:

    E = sum_h 1/2 (b_h / s_h) (theta_{h+} - theta_{h-} - kappa_h s_h)^2,

``s_h = Delta`` for interior hinges; clamped ends add half hinges (``s = Delta/2``) between each
wall (theta = 0) and its end element; pinned ends have none (zero end moment).

The light is fixed in the LAB frame, so the material properties depend on where each piece
of strip sits: the lab node positions ``X_1..X_{N-1}`` are unknowns too, tied to the angles by

    F_i = X_{i+1} - X_i - Delta l(m_i) cos(theta_i) = 0,   m_i = (X_i + X_{i+1}) / 2,

with ``X_0 = 0`` and ``X_N = 1 - eps`` fixed (their sum is the end-to-end constraint), and

    G = sum_i Delta l(m_i) sin(theta_i) = 0.

Every property is ``p(x) = p_dark + w(x) (p_lit - p_dark)`` with ``w`` the lit fraction
smoothed by a Gaussian of width ``sigma = smoothing * Delta`` (``LabMask.weight``): elements
crossing a light edge get an interpolated, twice-differentiable curvature, bending stiffness
and length factor as functions of their lab ``x``, so the energy's dependence on where the
boundary falls enters the Hessian.

Equilibria: Newton on the KKT system of ``L = E + mu . F + nu G``.  Stability: the Hessian of
``L`` projected on the tangent space of all constraints; its eigenvalues are taken in the
metric ``int dtheta^2 d alpha`` of the angle perturbations (``X`` follows the angles), so they
converge with ``N`` (units of B0/L0 per rad^2).  Negative lowest eigenvalue = unstable.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import qr, solve_triangular

from lcetaichi.analytic.kkt import DiscreteState, KktModel, NoEquilibrium
from lcetaichi.analytic.problem import BeamProblem

__all__ = ["DiscreteModel", "DiscreteState", "NoEquilibrium"]


class DiscreteModel(KktModel):
    """``N``-element large-angle model of one ``BeamProblem``.

    Unknown vector ``z = (theta_0..theta_{N-1}, X_1..X_{N-1})``.
    """

    def __init__(self, problem: BeamProblem, n_elements: int = 80, smoothing: float = 1.0):
        self.problem = problem
        self.n = int(n_elements)
        self.layout = (self.n,)
        self.delta = 1.0 / self.n
        self.sigma = smoothing * self.delta
        d, l = problem.dark, problem.lit
        self.l_dark, self.l_jump = d.length_ratio, l.length_ratio - d.length_ratio
        self.b_dark, self.b_jump = d.stiffness, l.stiffness - d.stiffness
        self.k_dark, self.k_jump = d.kappa, l.kappa - d.kappa
        n = self.n
        # hinges: (theta minus index, theta plus index, node index, spacing); -1 = wall
        minus = list(range(0, n - 1))
        plus = list(range(1, n))
        nodes = list(range(1, n))
        spacing = [self.delta] * (n - 1)
        if problem.ends == "clamped":
            minus = [-1] + minus + [n - 1]
            plus = [0] + plus + [-1]
            nodes = [0] + nodes + [n]
            spacing = [0.5 * self.delta] + spacing + [0.5 * self.delta]
        self.h_minus = np.array(minus)
        self.h_plus = np.array(plus)
        self.h_node = np.array(nodes)
        self.h_s = np.array(spacing)
        key = (n, problem.ends)
        if key not in _ASSEMBLERS:
            _ASSEMBLERS[key] = self._assemblers()
        self._grad_e, self._hess_e, self._hess_c, self._jac = _ASSEMBLERS[key]

    def _assemblers(self) -> tuple["_Assembler", ...]:
        n, size = self.n, self.size
        ip, im, ix = self.h_plus, self.h_minus, self._x_index(self.h_node)
        it = np.arange(n)
        left, right = self._x_index(np.arange(n)), self._x_index(np.arange(1, n + 1))
        g_row = np.full(n, n)
        return (
            _Assembler([(ip,), (im,), (ix,)], (size,)),
            _Assembler([(ip, ip), (im, im), (ip, im), (im, ip), (ip, ix), (ix, ip), (im, ix),
                        (ix, im), (ix, ix)], (size, size)),
            _Assembler([(it, it), (it, left), (left, it), (it, right), (right, it), (left, left),
                        (left, right), (right, left), (right, right)], (size, size)),
            _Assembler([(it, it), (it, right), (it, left), (g_row, it), (g_row, left),
                        (g_row, right)], (n + 1, size)),
        )

    # ---------------------------------------------------------------- bookkeeping
    @property
    def size(self) -> int:
        return 2 * self.n - 1

    def node_positions(self, z: np.ndarray) -> np.ndarray:
        """Lab x of all N+1 nodes."""
        return np.concatenate([[0.0], z[self.n:], [self.problem.span]])

    def _x_index(self, node: np.ndarray) -> np.ndarray:
        """Index in z of node X's, -1 for the fixed end nodes."""
        idx = self.n + node - 1
        return np.where((node == 0) | (node == self.n), -1, idx)

    def _w(self, x):
        return self.problem.mask.weight(x, self.sigma)

    # ---------------------------------------------------------------- energy
    def energy(self, z: np.ndarray, order: int = 2):
        """Energy (B0/L0); with ``order >= 1`` its gradient, with 2 its Hessian (dense)."""
        n = self.n
        th = np.concatenate([z[:n], [0.0]])  # index -1 -> wall angle 0
        X = self.node_positions(z)
        hx = X[self.h_node]
        w, w1, w2 = self._w(hx)
        B = self.b_dark + w * self.b_jump
        K = self.k_dark + w * self.k_jump
        B1, B2 = w1 * self.b_jump, w2 * self.b_jump
        K1, K2 = w1 * self.k_jump, w2 * self.k_jump
        s = self.h_s
        u = th[self.h_plus] - th[self.h_minus] - K * s
        e = float(np.sum(0.5 * B / s * u * u))
        if order == 0:
            return e
        ed = B / s * u
        ex = 0.5 * B1 / s * u * u - B * K1 * u
        g = self._grad_e.assemble([ed, -ed, ex])
        if order == 1:
            return e, g
        edd = B / s
        edx = B1 / s * u - B * K1
        exx = 0.5 * B2 / s * u * u - 2 * B1 * K1 * u - B * K2 * u + B * K1 * K1 * s
        H = self._hess_e.assemble([edd, edd, -edd, -edd, edx, edx, -edx, -edx, exx])
        return e, g, H

    # ---------------------------------------------------------------- constraints
    def constraints(self, z: np.ndarray):
        """Constraint values c (N+1,) = (F_0..F_{N-1}, G) and Jacobian (N+1, 2N-1)."""
        n, dl = self.n, self.delta
        th = z[:n]
        X = self.node_positions(z)
        m = 0.5 * (X[:-1] + X[1:])
        w, w1, _w2 = self._w(m)
        L = self.l_dark + w * self.l_jump
        L1 = w1 * self.l_jump
        c_, s_ = np.cos(th), np.sin(th)
        c = np.empty(n + 1)
        c[:n] = X[1:] - X[:-1] - dl * c_ * L
        c[n] = np.sum(dl * s_ * L)
        half = 0.5 * dl * L1
        J = self._jac.assemble([dl * s_ * L, 1.0 - half * c_, -1.0 - half * c_, dl * c_ * L,
                                half * s_, half * s_])
        return c, J

    def constraint_hessian(self, z: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``sum_k lam_k Hess(c_k)`` (dense, (2N-1)^2)."""
        n, dl = self.n, self.delta
        th = z[:n]
        X = self.node_positions(z)
        m = 0.5 * (X[:-1] + X[1:])
        w, w1, w2 = self._w(m)
        L = self.l_dark + w * self.l_jump
        L1, L2 = w1 * self.l_jump, w2 * self.l_jump
        c_, s_ = np.cos(th), np.sin(th)
        mu, nu = lam[:n], lam[n]
        tt = dl * L * (mu * c_ - nu * s_)
        tx = 0.5 * dl * L1 * (mu * s_ + nu * c_)
        xx = 0.25 * dl * L2 * (-mu * c_ + nu * s_)
        return self._hess_c.assemble([tt, tx, tx, tx, tx, xx, xx, xx, xx])

    # ---------------------------------------------------------------- KKT
    def initial_guess(self, alpha: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Unknown vector from an angle profile ``theta(alpha)``: element angles at midpoints,
        node x integrated with the dark/lit length factors and scaled onto the clamp span."""
        n = self.n
        mid = (np.arange(n) + 0.5) * self.delta
        th = np.interp(mid, alpha, theta)
        x = np.concatenate([[0.0], np.cumsum(self.delta * np.cos(th))])
        for _ in range(3):  # lengths depend on where the nodes sit
            w = self._w(0.5 * (x[:-1] + x[1:]))[0]
            L = self.l_dark + w * self.l_jump
            x = np.concatenate([[0.0], np.cumsum(self.delta * L * np.cos(th))])
            x *= self.problem.span / x[-1]
        return np.concatenate([th, x[1:-1]])

    def tangent_basis(self, z: np.ndarray) -> np.ndarray:
        """Basis (2N-1, N-2) of the constraints' tangent space, orthonormal in its angle part.

        The node rows ``F_0..F_{N-2}`` give ``dX = T dtheta`` (lower bidiagonal solve); the
        last node row and ``G`` leave two conditions ``C dtheta = 0`` on the angles.
        """
        n = self.n
        _c, J = self.constraints(z)
        A = J[: n - 1, n:]  # (N-1, N-1), lower bidiagonal
        T = -solve_triangular(A, J[: n - 1, :n], lower=True)
        rest = J[n - 1:, :n] + J[n - 1:, n:] @ T  # (2, N)
        q, _r = qr(rest.T, mode="full")
        Zc = q[:, 2:]
        return np.vstack([Zc, T @ Zc])

    def metric(self, z: np.ndarray) -> np.ndarray:
        """Material length of each element (alpha units): the eigenvalue metric weights."""
        return np.full(self.n, self.delta)

    def end_force(self, lam: np.ndarray) -> float:
        """Compressive end force P: minus the multiplier of the first node constraint."""
        return float(-lam[0])

    def shape(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Element centres in alpha (N,), lab node x and y (N+1,)."""
        th = z[: self.n]
        X = self.node_positions(z)
        w = self._w(0.5 * (X[:-1] + X[1:]))[0]
        L = self.l_dark + w * self.l_jump
        Y = np.concatenate([[0.0], np.cumsum(self.delta * L * np.sin(th))])
        return (np.arange(self.n) + 0.5) * self.delta, X, Y


_ASSEMBLERS: dict[tuple[int, str], tuple] = {}


class _Assembler:
    """Dense assembly of index/value triplets with one ``bincount``.

    ``pairs``: per term, a tuple of index arrays (one per dimension) where -1 marks a fixed
    (absent) unknown; ``assemble(values)`` takes one value array per term, same lengths.
    """

    def __init__(self, pairs: list[tuple[np.ndarray, ...]], shape: tuple[int, ...]):
        self.shape = shape
        self.masks = []
        flats = []
        for idx in pairs:
            ok = np.all([np.asarray(i) >= 0 for i in idx], axis=0)
            self.masks.append(ok)
            flat = np.ravel_multi_index(tuple(np.asarray(i)[ok] for i in idx), shape)
            flats.append(flat)
        self.flat = np.concatenate(flats)
        self.length = int(np.prod(shape))

    def assemble(self, values: list[np.ndarray]) -> np.ndarray:
        vals = np.concatenate([v[m] for v, m in zip(values, self.masks)])
        return np.bincount(self.flat, weights=vals, minlength=self.length).reshape(self.shape)
