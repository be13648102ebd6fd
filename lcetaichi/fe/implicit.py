"""Implicit dynamics on the consistent tangent: the generalized-alpha method (Chung & Hulbert 1993).

    M a + gamma_d M v - f(x) = 0       f: the engine's forces, gamma_d = 2 zeta omega_1
(the explicit runs' mass-proportional damping, so both integrators solve the same equation).
Newmark updates
    x1 = x0 + dt v0 + dt^2 ((1/2 - beta) a0 + beta a1),   v1 = v0 + dt ((1 - g) a0 + g a1),
with the balance taken at the intermediate points a_(1-am) = (1 - am) a1 + am a0,
v_(1-af), x_(1-af) likewise.  From the spectral radius at infinity rho_inf:
    am = (2 rho - 1) / (rho + 1),  af = rho / (rho + 1),  g = 1/2 - am + af,
    beta = (1 - am + af)^2 / 4
- second order, unconditionally stable, high modes damped (rho_inf < 1); the trapezoidal rule
(rho_inf = 1) can go unstable on a nonlinear snap, so the default is 0.8.  Each step is a Newton
solve for x1 with  J = M ((1 - am) / (beta dt^2) + gamma_d (1 - af) g / (beta dt)) + (1 - af) K,
the tangent factorised at the step's start and refreshed where it contracts the residual
less than fourfold an iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from lcetaichi.fe.equilibrium import Equilibrium, _status_reason


@dataclass
class AlphaState:
    """Positions (N, 2), velocities and accelerations over the free dofs."""
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray


class GeneralizedAlpha:
    """Implicit steps of one strip.  eq: its Equilibrium (forces, tangent, free dofs, masses);
    damping: gamma_d [1/s]; tol: Newton converges when the largest free force imbalance is below
    tol * stress_scale."""

    def __init__(self, eq: Equilibrium, damping: float, rho_inf: float = 0.8, tol: float = 1e-7,
                 max_iter: int = 12):
        self.eq, self.damping, self.tol, self.max_iter = eq, float(damping), float(tol), int(max_iter)
        r = float(rho_inf)
        self.am = (2.0 * r - 1.0) / (r + 1.0)
        self.af = r / (r + 1.0)
        self.g = 0.5 - self.am + self.af
        self.beta = 0.25 * (1.0 - self.am + self.af) ** 2
        self.iterations = 0
        self.factorisations = 0
        self.reason = ""

    def start(self, x: np.ndarray, v_free: np.ndarray, cis: np.ndarray) -> AlphaState:
        """The state at rest or moving with v_free: its acceleration from the balance."""
        f, _, _ = self.eq.evaluate(x)
        a = f / self.eq.mass - self.damping * v_free
        return AlphaState(np.array(x, dtype=np.float64), np.array(v_free, dtype=np.float64), a)

    def _scatter(self, u_free: np.ndarray) -> np.ndarray:
        full = np.zeros(self.eq.free.size)
        full[self.eq.free] = u_free
        return full.reshape(-1, 2)

    def step(self, s: AlphaState, dt: float, cis: np.ndarray) -> AlphaState | None:
        """One step of dt at the cis field `cis`; None if Newton fails (self.reason says why)."""
        eq, m, am, af, g, beta, c = self.eq, self.eq.mass, self.am, self.af, self.g, self.beta, self.damping
        x0 = s.x.reshape(-1)[eq.free]
        ua = x0 + dt * s.v + dt * dt * (0.5 - beta) * s.a  # the part of x1 known before a1
        # predictor: x1 = x0 (not a1 = 0, nor x0 + dt v0: the stiff modes' share of a0 and v0,
        # times steps far beyond their period, would throw x1 off and invert elements)
        a1 = (x0 - ua) / (dt * dt * beta)

        def unknowns(a_new):
            x1 = ua + dt * dt * beta * a_new
            v1 = s.v + dt * ((1.0 - g) * s.a + g * a_new)
            return x1, v1

        full0 = s.x.copy()
        factor, prior, dx, norm_prior = None, np.inf, None, np.inf
        for it in range(self.max_iter + 1):
            # backtrack along the correction while an element inverts or the residual grows
            for _ in range(12):
                x1, v1 = unknowns(a1)
                xm = (1.0 - af) * x1 + af * x0
                pos = full0.copy()
                pos[eq.free.reshape(-1, 2)] = xm
                f, _, status = eq.evaluate(pos)
                R = m * ((1.0 - am) * a1 + am * s.a) + c * m * ((1.0 - af) * v1 + af * s.v) - f
                norm = float(np.linalg.norm(R)) if not status else np.inf
                if dx is None or norm < norm_prior:
                    break
                dx = 0.5 * dx
                a1 = a1 - dx / (dt * dt * beta)
            if status:
                self.reason = _status_reason(status)
                return None
            norm_prior = norm
            res = eq.residual_of(R)
            if res < self.tol:
                full = full0.copy()
                full[eq.free.reshape(-1, 2)] = x1
                self.iterations += it
                return AlphaState(full, v1, a1)
            if it == self.max_iter:
                break
            if factor is None or res > 0.25 * prior:  # a tangent kept while it contracts fast
                K = eq.tangent.matrix(pos, cis)
                coef = (1.0 - am) / (beta * dt * dt) + c * (1.0 - af) * g / (beta * dt)
                J = (1.0 - af) * K + sp.diags(coef * m)
                factor = splu(J.tocsc())
                self.factorisations += 1
            prior = res
            dx = factor.solve(-R)  # a change of x1
            a1 = a1 + dx / (dt * dt * beta)
        self.reason = f"generalized-alpha: Newton did not converge in {self.max_iter} iterations"
        return None
