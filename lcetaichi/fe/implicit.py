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
snap, which Newton would otherwise have to follow.  Each step is a Newton solve for x1
(fe/newton.py) with  J = M ((1 - am) / (beta dt^2) + gamma_d (1 - af) g / (beta dt)) + (1 - af) K,
the last step's matrix kept while it contracts the residual at least fourfold an iteration,
and refreshed where it does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lcetaichi.fe.equilibrium import Equilibrium
from lcetaichi.fe.ldl import Factor
from lcetaichi.fe.newton import LineSearch, Point, newton
from lcetaichi.fe.report import status_reason


# Newton's step may be halved this often; a shorter step than that means the tangent no longer
# describes the step (refresh it, or fail the step so that dt shrinks).
MAX_HALVINGS = 6


@dataclass
class AlphaState:
    """Positions (N, 2), velocities and accelerations over the free dofs."""
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray


@dataclass
class AlphaStep:
    """One step's outcome: the state at its end, or None and why Newton failed."""
    state: AlphaState | None
    reason: str = ""
    iterations: int = 0  # Newton iterations
    tangents: int = 0  # matrices factorised


@dataclass
class AlphaPoint(Point):
    """One candidate x1 of a step (Point.x, over the free dofs), with what follows from it;
    Point.residual is the balance R = L - f, Point.merit the step's potential Pi."""
    a1: np.ndarray
    v1: np.ndarray
    pos: np.ndarray  # the positions where the forces were taken, x_(1-af)


class GeneralizedAlpha:
    """Implicit steps of one strip.  eq: its Equilibrium (forces, tangent, free dofs, masses);
    damping: gamma_d [1/s]; tol: Newton converges when the largest free force imbalance is below
    tol * stress_scale.  The cis field is the caller's, as for Equilibrium.solve: on the engine
    (the forces) and the `cis` of `start` and `solve_step` (the tangent) the same field."""

    def __init__(self, eq: Equilibrium, damping: float, rho_inf: float = 0.5, tol: float = 1e-7,
                 max_iter: int = 12):
        self.eq, self.damping, self.tol, self.max_iter = eq, float(damping), float(tol), int(max_iter)
        r = float(rho_inf)
        self.am = (2.0 * r - 1.0) / (r + 1.0)
        self.af = r / (r + 1.0)
        self.g = 0.5 - self.am + self.af
        self.beta = 0.25 * (1.0 - self.am + self.af) ** 2
        self.iterations = 0  # Newton iterations of the converged steps
        self.factorisations = 0  # matrices factorised, every step
        self._kept: tuple[Factor, float] | None = None  # the last converged step's matrix, coef

    def start(self, x: np.ndarray, v_free: np.ndarray, cis: np.ndarray) -> AlphaState:
        """The state at rest or moving with v_free: its acceleration from the balance."""
        f, _, _ = self.eq.evaluate(x)
        a = f / self.eq.mass - self.damping * v_free
        return AlphaState(np.array(x, dtype=np.float64), np.array(v_free, dtype=np.float64), a)

    def solve_step(self, s: AlphaState, dt: float, cis: np.ndarray) -> AlphaStep:
        """One step of dt at the cis field `cis`.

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
            return AlphaPoint(x1, L - f, merit, status, a1, v1, pos)

        # predictor: the lowest Pi of x1 = x0, constant velocity and constant acceleration
        # (x0 near the fold; the others in the transit, where x0 is a step's move away)
        now = at(x0.copy())
        for guess in (x0 + dt * s.v, ua + dt * dt * beta * s.a):
            other = at(guess)
            if not other.status and other.merit < now.merit:
                now = other
        if now.status:  # the last step's matrix stays kept
            return AlphaStep(None, status_reason(now.status))
        # the last step's matrix, if its dt was this one's: kept while it contracts fast
        kept = self._kept[0] if self._kept is not None and self._kept[1] == coef else None
        self._kept = None
        search = LineSearch(eq.max_step, MAX_HALVINGS + 1, eq.stress_scale, "generalized-alpha",
                            "the step's potential")
        out = newton(now, at=at, tangent=lambda p: self._factor(p.pos, cis, coef),
                     direction=_newton_step, search=search, tol=self.tol, max_iter=self.max_iter,
                     factor=kept)
        if not out.converged:
            reason = out.reason or f"generalized-alpha: Newton did not converge in {self.max_iter} iterations"
            return AlphaStep(None, reason, out.iterations, out.tangents)
        full = full0.copy()
        full[eq.free.reshape(-1, 2)] = out.point.x
        self.iterations += out.iterations
        self._kept = (out.factor, coef) if out.factor is not None else None
        return AlphaStep(AlphaState(full, out.point.v1, out.point.a1), "", out.iterations,
                         out.tangents)

    def _factor(self, pos, cis, coef) -> Factor:
        """The step's matrix J = coef M + (1 - af) K(pos), factorised."""
        K = self.eq.tangent.matrix(pos, cis)
        K.data *= 1.0 - self.af
        self.factorisations += 1
        return self.eq.ldl.factorise(self.eq.add_to_diagonal(K, coef * self.eq.mass),
                                     x=np.array(pos, dtype=np.float64),
                                     cis=np.array(cis, dtype=np.float64))

    # ---- checkpoints -----------------------------------------------------------------------
    def get_state(self) -> dict:
        """What the next step takes from this one, as arrays: the kept matrix as where it was
        taken (positions, cis field, coef; empty when none) and the counters."""
        factor, coef = self._kept if self._kept is not None else (None, np.nan)
        return {"kept_x": factor.x if factor is not None else np.zeros(0),
                "kept_cis": factor.cis if factor is not None else np.zeros(0),
                "kept_coef": np.array(coef),
                "iterations": np.array(self.iterations), "factorisations": np.array(self.factorisations)}

    def set_state(self, state: dict) -> None:
        """Back to get_state's state: the kept matrix rebuilt from where it was taken (the same
        digits), so a resumed snap takes the same Newton iterations."""
        x = np.asarray(state["kept_x"])
        cis, coef = np.asarray(state["kept_cis"]), float(state["kept_coef"])
        self._kept = (self._factor(x, cis, coef), coef) if x.size else None
        self.iterations = int(state["iterations"])
        self.factorisations = int(state["factorisations"])


def _newton_step(factor: Factor, now: AlphaPoint) -> tuple[np.ndarray, float]:
    """J dx = -R, and Pi's slope along dx (R = grad Pi)."""
    dx = factor.solve(-now.residual)
    return dx, float(now.residual @ dx)
