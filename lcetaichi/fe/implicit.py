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
(rho_inf = 1) can go unstable on a nonlinear snap; the default 0.5 damps the stiff modes of the
snap (fewer failed Newton solves at rows 4 than 0.8, the same crossing).  Each step is a Newton
solve for x1 with  J = M ((1 - am) / (beta dt^2) + gamma_d (1 - af) g / (beta dt)) + (1 - af) K,
the tangent factorised at the step's start and refreshed where it contracts the residual
less than fourfold an iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lcetaichi.fe.equilibrium import Equilibrium, _accept_step, _status_reason
from lcetaichi.fe.measure import largest_move


# Newton's step may be halved this often; a shorter step than that means the tangent no longer
# describes the step (refresh it, or fail the step so that dt shrinks).
MAX_HALVINGS = 6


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

    def __init__(self, eq: Equilibrium, damping: float, rho_inf: float = 0.5, tol: float = 1e-7,
                 max_iter: int = 12):
        self.eq, self.damping, self.tol, self.max_iter = eq, float(damping), float(tol), int(max_iter)
        r = float(rho_inf)
        self.am = (2.0 * r - 1.0) / (r + 1.0)
        self.af = r / (r + 1.0)
        self.g = 0.5 - self.am + self.af
        self.beta = 0.25 * (1.0 - self.am + self.af) ** 2
        self.iterations = 0
        self.factorisations = 0
        self._kept = None  # (the last converged step's factorised matrix, its coef)
        self.reason = ""

    def start(self, x: np.ndarray, v_free: np.ndarray, cis: np.ndarray) -> AlphaState:
        """The state at rest or moving with v_free: its acceleration from the balance."""
        f, _, _ = self.eq.evaluate(x)
        a = f / self.eq.mass - self.damping * v_free
        return AlphaState(np.array(x, dtype=np.float64), np.array(v_free, dtype=np.float64), a)

    def step(self, s: AlphaState, dt: float, cis: np.ndarray) -> AlphaState | None:
        """One step of dt at the cis field `cis`; None if Newton fails (self.reason says why).

        The balance R(x1) = 0 is the stationarity of the step's incremental potential
            Pi(x1) = L^T (coef M)^-1 L / 2 + U(x_(1-af)) / (1 - af),
        L the inertia and damping terms (affine in x1, slope coef M): Newton's steps are damped
        by an Armijo backtracking on Pi, as the static ones on the energy.  A line search on
        |R| stalls in a snap: the straight Newton step of a rotating element stretches it, and
        the bulk modulus makes |R| grow along nearly every straight step."""
        eq, m, am, af, g, beta, c = self.eq, self.eq.mass, self.am, self.af, self.g, self.beta, self.damping
        x0 = s.x.reshape(-1)[eq.free]
        ua = x0 + dt * s.v + dt * dt * (0.5 - beta) * s.a  # the part of x1 known before a1
        coef = (1.0 - am) / (beta * dt * dt) + c * (1.0 - af) * g / (beta * dt)
        full0 = s.x.copy()

        def at(x1):
            a1 = (x1 - ua) / (dt * dt * beta)
            v1 = s.v + dt * ((1.0 - g) * s.a + g * a1)
            pos = full0.copy()
            pos[eq.free.reshape(-1, 2)] = (1.0 - af) * x1 + af * x0
            f, energy, status = eq.evaluate(pos)
            L = m * ((1.0 - am) * a1 + am * s.a) + c * m * ((1.0 - af) * v1 + af * s.v)
            merit = 0.5 * float(L @ (L / (coef * m))) + energy / (1.0 - af)
            return _Trial(x1, a1, v1, pos, L - f, merit, status)

        # predictor: the lowest Pi of x1 = x0, constant velocity and constant acceleration
        # (x0 near the fold; the others in the transit, where x0 is a step's move away)
        now = at(x0.copy())
        for guess in (x0 + dt * s.v, ua + dt * dt * beta * s.a):
            other = at(guess)
            if not other.status and other.merit < now.merit:
                now = other
        if now.status:
            self.reason = _status_reason(now.status)
            return None
        # the last step's matrix, if its dt was this one's: kept while it contracts fast
        factor = self._kept[0] if self._kept is not None and self._kept[1] == coef else None
        self._kept = None
        fresh, prior = False, np.inf
        for it in range(self.max_iter + 1):
            res = eq.residual_of(now.R)
            if res < self.tol:
                full = full0.copy()
                full[eq.free.reshape(-1, 2)] = now.x1
                self.iterations += it
                self._kept = (factor, coef) if factor is not None else None
                return AlphaState(full, now.v1, now.a1)
            if it == self.max_iter:
                break
            if factor is None or res > 0.25 * prior:  # a tangent kept while it contracts fast
                factor, fresh = self._factor(now.pos, cis, coef), True
            prior = res
            dx = factor.solve(-now.R)
            trial = self._line_search(now, dx, at)
            if trial is None and not fresh:  # an old tangent: refresh it and try again
                factor, fresh = self._factor(now.pos, cis, coef), True
                dx = factor.solve(-now.R)
                trial = self._line_search(now, dx, at)
            if trial is None:
                break
            now, fresh = trial, False
        if not self.reason:
            self.reason = f"generalized-alpha: Newton did not converge in {self.max_iter} iterations"
        return None

    def _factor(self, pos, cis, coef):
        K = self.eq.tangent.matrix(pos, cis)
        K.data *= 1.0 - self.af
        self.factorisations += 1
        return self.eq.ldl.factorise(self.eq.shifted(K, coef * self.eq.mass))

    def _line_search(self, now, dx, at):
        """Backtrack along dx (capped at the equilibrium's largest nodal move) until Pi falls
        (Armijo) or, near round-off, the residual does; the new trial or None (self.reason)."""
        eq = self.eq
        move = largest_move(dx)  # free dofs come in (x, y) pairs: held nodes drop both
        alpha = min(1.0, eq.max_step / move) if move > 0 else 1.0
        slope = float(now.R @ dx)
        res0 = eq.residual_of(now.R)
        noise = 1e-12 * max(abs(now.merit), 1e-30)
        self.reason = "generalized-alpha: no step along the Newton direction lowers the step's potential"
        for _ in range(MAX_HALVINGS + 1):
            trial = at(now.x1 + alpha * dx)
            if trial.status:
                self.reason = "generalized-alpha: " + _status_reason(trial.status) + " along every step tried"
            elif _accept_step(trial.merit, now.merit, 1e-4 * alpha * slope, noise,
                              eq.residual_of(trial.R) < res0):
                self.reason = ""
                return trial
            alpha *= 0.5
        return None


@dataclass
class _Trial:
    """One candidate x1 of a step, with what follows from it."""
    x1: np.ndarray
    a1: np.ndarray
    v1: np.ndarray
    pos: np.ndarray  # the positions where the forces were taken, x_(1-af)
    R: np.ndarray
    merit: float
    status: int
