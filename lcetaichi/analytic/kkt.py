"""Equality-constrained equilibria and their stability, shared by the discrete beam models.

A model supplies the energy ``E(z)`` (value, gradient, Hessian), the constraints ``c(z) = 0``
(values, Jacobian ``J``), the multiplier-weighted constraint Hessian, a basis ``Z`` of the
tangent space ``J Z = 0`` and the material length of each element (the metric of the angle
perturbations).  This module does the rest: Newton on the KKT system of
``L = E + lam . c``, and the constrained (projected) Hessian ``Z^T H_L Z`` whose eigenvalues,
taken in the metric ``int dtheta^2 d alpha``, decide stability (Korner et al., PNAS 2020):
a negative lowest eigenvalue is an unstable equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from lcetaichi.errors import LceError

__all__ = ["DiscreteState", "KktModel", "NoEquilibrium"]


class NoEquilibrium(LceError, RuntimeError):
    """Newton did not find an equilibrium of a discrete model."""


@dataclass
class DiscreteState:
    """Converged equilibrium of a discrete model.

    ``theta`` (N,) element angles (rad) at material points ``alpha`` (N,); ``node_x``,
    ``node_y`` (N+1,) lab node positions (units of L0); ``z`` the model's unknowns and
    ``multipliers`` its constraint multipliers; ``energy`` in B0/L0; ``lowest_eigenvalue`` of
    the constrained Hessian (B0/L0 per rad^2) and ``mode`` its angle pattern (N,);
    ``mid_deflection`` is y at lab x = (1 - eps)/2 (units of L0); ``force`` the compressive
    end force P (B0/L0^2).
    """

    theta: np.ndarray
    alpha: np.ndarray
    node_x: np.ndarray
    node_y: np.ndarray
    z: np.ndarray
    multipliers: np.ndarray
    energy: float
    lowest_eigenvalue: float
    mode: np.ndarray
    mid_deflection: float
    force: float
    iterations: int
    layout: tuple = ()  # the model's discretisation (elements per region), to rebuild it

    @property
    def branch(self) -> str:
        return "up" if self.mid_deflection > 0 else "down"

    @property
    def stable(self) -> bool:
        return self.lowest_eigenvalue > 0.0


class KktModel:
    """Newton/KKT and constrained stability on top of a model's energy and constraints."""

    size: int
    n: int
    layout: tuple = ()

    # --- supplied by the model -------------------------------------------------------------
    def energy(self, z: np.ndarray, order: int = 2):  # pragma: no cover - interface
        raise NotImplementedError

    def constraints(self, z: np.ndarray):  # pragma: no cover - interface
        raise NotImplementedError

    def constraint_hessian(self, z: np.ndarray, lam: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def tangent_basis(self, z: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def metric(self, z: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def shape(self, z: np.ndarray):  # pragma: no cover - interface
        raise NotImplementedError

    def end_force(self, lam: np.ndarray) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    # --- KKT -------------------------------------------------------------------------------
    def residual(self, z: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """KKT residual (grad E + J^T lam, c)."""
        _e, g = self.energy(z, order=1)
        c, J = self.constraints(z)
        return np.concatenate([g + J.T @ lam, c])

    def kkt(self, z: np.ndarray, lam: np.ndarray):
        """Residual and KKT matrix [[H_L, J^T], [J, 0]]."""
        _e, g, H = self.energy(z)
        c, J = self.constraints(z)
        HL = H + self.constraint_hessian(z, lam)
        m = J.shape[0]
        K = np.block([[HL, J.T], [J, np.zeros((m, m))]])
        return np.concatenate([g + J.T @ lam, c]), K

    def multipliers_for(self, z: np.ndarray) -> np.ndarray:
        """Least-squares multipliers for ``grad E + J^T lam = 0``."""
        _e, g = self.energy(z, order=1)
        _c, J = self.constraints(z)
        return np.linalg.lstsq(J.T, -g, rcond=None)[0]

    def solve(self, z0: np.ndarray, lam0: np.ndarray | None = None, tol: float = 1e-10,
              max_iter: int = 60, stability: bool = True) -> DiscreteState:
        """Newton (backtracking on the residual norm) from ``z0``; raises NoEquilibrium.

        Converged when the KKT residual is below ``tol`` times the multiplier scale
        (``max(1, |lam|)``: the forces), or when a full Newton step no longer changes the
        unknowns at round-off level while the residual is already small.
        """
        z = np.array(z0, dtype=float)
        lam = self.multipliers_for(z) if lam0 is None else np.array(lam0, dtype=float)
        r, K = self.kkt(z, lam)
        norm = np.linalg.norm(r)
        for it in range(1, max_iter + 1):
            scale = max(1.0, float(np.max(np.abs(lam))))
            if norm < tol * scale:
                return self.state(z, lam, it - 1, stability)
            try:
                step = np.linalg.solve(K, -r)
            except np.linalg.LinAlgError as exc:
                raise NoEquilibrium(f"singular KKT matrix: {exc}") from exc
            if norm < 1e-3 * tol ** 0.5 * scale and \
                    np.max(np.abs(step[: self.size])) < 1e-13 * (1.0 + np.max(np.abs(z))):
                return self.state(z, lam, it - 1, stability)  # round-off floor
            t = 1.0
            while True:  # residual only while backtracking: cheap
                zt, lt = z + t * step[: self.size], lam + t * step[self.size:]
                nt = np.linalg.norm(self.residual(zt, lt))
                if nt < norm or t < 1e-3:
                    break
                t *= 0.5
            if not np.isfinite(nt):
                break
            z, lam = zt, lt
            r, K = self.kkt(z, lam)
            norm = np.linalg.norm(r)
        if norm < tol * max(1.0, float(np.max(np.abs(lam)))):
            return self.state(z, lam, max_iter, stability)
        raise NoEquilibrium(f"Newton did not converge (residual {norm:.3g} after {max_iter} steps)")

    # --- stability ---------------------------------------------------------------------------
    def reduced_hessian(self, z: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A, B): ``A = Z^T H_L Z`` and the metric ``B = Z_theta^T diag(Delta_i) Z_theta``;
        the constrained eigenvalues solve ``A v = mu B v`` (B0/L0 per rad^2)."""
        _e, _g, H = self.energy(z)
        HL = H + self.constraint_hessian(z, lam)
        Z = self.tangent_basis(z)
        Zt = Z[: self.n]
        return Z.T @ HL @ Z, Zt.T @ (self.metric(z)[:, None] * Zt)

    def eigen(self, z: np.ndarray, lam: np.ndarray, count: int = 1):
        """Lowest ``count`` constrained eigenvalues and their angle modes (N, count)."""
        A, B = self.reduced_hessian(z, lam)
        try:
            vals, vecs = eigh(A, B, subset_by_index=[0, count - 1])
        except np.linalg.LinAlgError:  # degenerate metric (a cut under a vertical piece)
            vals, vecs = eigh(A, subset_by_index=[0, count - 1])
        return vals, self.tangent_basis(z)[: self.n] @ vecs

    def state(self, z: np.ndarray, lam: np.ndarray, iterations: int = 0,
              stability: bool = True) -> DiscreteState:
        """Package ``z, lam`` with energy, shape, mid-span deflection and (optionally) stability."""
        alpha, X, Y = self.shape(z)
        if stability:
            vals, modes = self.eigen(z, lam)
            low, mode = float(vals[0]), modes[:, 0]
        else:
            low, mode = float("nan"), np.zeros(self.n)
        span = X[-1]
        mid = float(np.interp(0.5 * span, X, Y)) if np.all(np.diff(X) > 0) else \
            float(Y[np.argmin(np.abs(X - 0.5 * span))])
        return DiscreteState(np.array(z[: self.n]), alpha, X, Y, np.array(z), np.array(lam),
                             self.energy(z, order=0), low, mode, mid, self.end_force(lam),
                             iterations, self.layout)

    @staticmethod
    def pack(state: DiscreteState) -> tuple[np.ndarray, np.ndarray]:
        """(z, lam) of a state, for warm starts and continuation."""
        return state.z.copy(), state.multipliers.copy()
