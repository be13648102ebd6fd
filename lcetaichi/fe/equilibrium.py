"""Mechanical equilibrium at a frozen cis field, and its stability: Newton on the engine's energy.

The residual and the energy are the engine's own (its Taichi force kernel); the tangent is
fe/tangent.py's exact one, factorised by fe/ldl.py.  Newton is fe/newton.py's: its steps are
damped by a backtracking line search on the energy (so Newton does not climb to a saddle),
capped in size, and rejected where an element would invert.  The tangent's inertia (negative
pivots of its symmetric factorisation) and the lowest eigenvalue of K phi = lambda M phi
(shift-invert on the same factorisation) tell a stable equilibrium from a saddle; lambda is
omega^2 of the slowest mode [1/s^2].

Boundary conditions: prescribed nodes (clamped, pinned) drop out of the unknowns.  A free strip
has three rigid modes (two translations, a rotation); they are removed by the constraint that
each step be M-orthogonal to them: the factorised matrix is K + sigma M (sigma a 1e-9 of the
stiffest diagonal: regular, every mode lifted by sigma), and every solution is projected onto
the M-complement of R, the rigid modes M-orthonormal.  Deformation modes keep their
eigenvalues (reported with sigma taken off); the matrix stays sparse.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from lcetaichi.fe.ldl import LDL, Factor, SingularTangent
from lcetaichi.fe.newton import LineSearch, NewtonResult, Point, newton, scaled_residual
from lcetaichi.fe.report import STATUS_NONFINITE
from lcetaichi.fe.tangent import Tangent

__all__ = ["Equilibrium", "Factor", "NewtonResult", "SingularTangent", "NEAR_MOVE"]

# A tangent factorised within this fraction of h0 of an equilibrium stands for the one there:
# its lowest eigenvalue is off by about that fraction (the fold time by far less).
NEAR_MOVE = 1e-3
# Points the static line search tries (the step, then halvings: 2^-29 of it at the last)
STATIC_TRIES = 30
# Newton stalls when neither the residual nor the energy has moved over this many iterations
STALL_ITERATIONS = 6


class Equilibrium:
    """Newton equilibria and their stability for one strip of an Engine (StripAccess).

    stress_scale: mu * node spacing [N/m], the unit of the residual; tol: converged when the
    largest free force is below tol * stress_scale; max_step: the largest nodal move of one
    Newton step [m] (default a fifth of the thickness).

    The cis field is the caller's: it puts the field on the engine (whose forces Newton
    balances) and passes the same field to `solve` and `factor`, which build the tangent at it.
    Nothing here changes the engine's field (so no launch is spent on putting it back)."""

    def __init__(self, engine, boundary: str, stress_scale: float, tol: float = 1e-9,
                 max_iter: int = 40, max_step: float | None = None):
        self.engine = engine
        self.mesh = engine.mesh
        n = engine.node_count
        free_nodes = np.ones(n, dtype=bool)
        free_nodes[engine.prescribed] = False
        self.free = np.repeat(free_nodes, 2)
        self.tangent = Tangent(engine.mesh, engine.material, self.free)
        self.mass = np.repeat(engine.mass, 2)[self.free]
        self.stress_scale = float(stress_scale)
        self.tol, self.max_iter = float(tol), int(max_iter)
        self.max_step = float(max_step) if max_step is not None else 0.2 * engine.mesh.thickness
        self.rigid = boundary == "free"
        self.ldl = LDL()  # every matrix factorised here has the tangent's pattern
        self._diag = None  # the CSR slots of that pattern's diagonal
        self._shift_k = 0  # the last positive shift's exponent (least_positive_shift)

    # ---- the engine's energy and forces -------------------------------------------------
    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, float, int]:
        """(free forces, energy [J/m], status flags) at positions x (N, 2) and the engine's cis
        field; the engine is left there (velocities untouched, but zeroed with Kelvin-Voigt
        viscosity, whose forces see them)."""
        f, energy, status = self.engine.evaluate(x)
        status |= 0 if np.all(np.isfinite(x)) else STATUS_NONFINITE
        f = f.reshape(-1)[self.free]
        if not np.all(np.isfinite(f)) or not np.isfinite(energy):
            status |= STATUS_NONFINITE
        return f, energy, status

    def point(self, x: np.ndarray) -> Point:
        """Newton's view of positions x: the free forces, the energy, the status flags."""
        return Point(x, *self.evaluate(x))

    def residual_of(self, f: np.ndarray) -> float:
        return scaled_residual(f, self.stress_scale)

    # ---- the tangent ---------------------------------------------------------------------
    def rigid_modes(self, x: np.ndarray) -> np.ndarray:
        """(free dof, 3) the rigid modes at x, M-orthonormal."""
        m = self.engine.mass
        c = (m[:, None] * x).sum(0) / m.sum()
        d = x - c
        R = np.zeros((2 * len(x), 3))
        R[0::2, 0] = 1.0
        R[1::2, 1] = 1.0
        R[0::2, 2], R[1::2, 2] = -d[:, 1], d[:, 0]
        R = R[self.free]
        Q, _ = np.linalg.qr(np.sqrt(self.mass)[:, None] * R)
        return Q / np.sqrt(self.mass)[:, None]

    def factor(self, x: np.ndarray, cis: np.ndarray) -> Factor:
        """The (constrained) tangent at x and the cis field `cis`, factorised."""
        K = self.tangent.matrix(x, cis)
        shift, project = 0.0, None
        if self.rigid:
            # K + sigma M is regular (the rigid modes at sigma, every deformation mode lifted
            # by sigma, far below the lowest); solutions lose their rigid part by projection
            R, m = self.rigid_modes(x), self.mass
            shift = 1e-9 * float(np.max(K.diagonal() / m))
            K = self.add_to_diagonal(K, shift * m)
            project = lambda u: u - R @ (R.T @ (m * u))  # noqa: E731
        return self.ldl.factorise(K, shift, project, np.array(x, dtype=np.float64),
                                  np.array(cis, dtype=np.float64))

    def lowest_modes(self, factor: Factor, k: int = 1, v0: np.ndarray | None = None):
        """The k eigenpairs nearest zero (lambda [1/s^2], phi over the free dofs) of K phi =
        lambda M phi, by shift-invert about 0 on the factorisation: the lowest ones when the
        tangent is positive definite (the only states the path accepts).  phi is M-normalised."""
        if k == 1 and not factor.negative:
            start = v0 if v0 is not None else np.linspace(1.0, 2.0, factor.matrix.shape[0])
            found = self._inverse_iteration(factor, start if factor.project is None
                                            else factor.project(start))
            # from a guess, not the last mode: the pair found is the lowest if nothing lies
            # below it (Sylvester: K - 0.999 lambda M has no negative pivot)
            if found is not None and (v0 is not None or factor.project is not None
                                      or self._none_below(factor, 0.999 * found[0][0])):
                return found[0] - factor.shift, found[1]
        from scipy.sparse.linalg import LinearOperator, eigsh  # rarely needed, slow to import
        n = factor.matrix.shape[0]
        op = LinearOperator((n, n), matvec=factor.solve, dtype=np.float64)
        M = sp.diags(self.mass)
        k = min(k, n - 2)
        # a fixed start (ARPACK's default is random): the same run gives the same digits
        start = v0 if v0 is not None else np.linspace(1.0, 2.0, n)
        vals, vecs = eigsh(factor.matrix, k=k, M=M, sigma=0.0, OPinv=op, which="LM", v0=start,
                           tol=1e-8)
        order = np.argsort(vals)
        return vals[order] - factor.shift, vecs[:, order]

    def _none_below(self, factor: Factor, lam: float) -> bool:
        """Whether K phi = lambda' M phi has no eigenvalue below lam (K the factor's matrix)."""
        K = self.add_to_diagonal(factor.matrix, -lam * self.mass)
        try:
            return self.ldl.factorise(K).negative == 0
        except SingularTangent:
            return False

    def _inverse_iteration(self, factor: Factor, v0: np.ndarray, tol: float = 1e-9, max_iter: int = 40):
        """The eigenpair nearest 0 (the lowest, for a positive definite tangent) from a nearby
        guess: v <- K^-1 M v, a solve each; None if it does not settle."""
        v = v0 / np.sqrt(v0 @ (self.mass * v0))
        lam = np.inf
        for _ in range(max_iter):
            w = factor.solve(self.mass * v)
            norm = np.sqrt(w @ (self.mass * w))
            if not np.isfinite(norm) or norm == 0.0:
                return None
            new = float(v @ (self.mass * w)) ** -1 if v @ (self.mass * w) != 0 else np.inf
            v = w / norm
            if abs(new - lam) <= tol * abs(new):
                r = factor.matrix @ v - new * self.mass * v
                if np.linalg.norm(r) <= 1e-6 * abs(new) * np.linalg.norm(self.mass * v):
                    return np.array([new]), v[:, None]
            lam = new
        return None

    # ---- Newton -------------------------------------------------------------------------
    def solve(self, x0: np.ndarray, cis: np.ndarray, factor: Factor | None = None,
              modified: bool = True, max_iter: int | None = None,
              admissible=None) -> tuple[NewtonResult, Factor | None]:
        """Newton from x0 at the frozen cis field `cis` (the engine's: the caller has put it
        there).  `factor`: a tangent to start with.  With `modified`, a tangent is kept while it contracts the
        residual at least fourfold an iteration, else refreshed; without, every iteration has
        its own (full Newton).  Where the tangent is not positive definite the step is taken on
        K + sigma M (sigma raised until it is), a descent direction for the energy, so Newton
        heads for a minimum, not a saddle.  `admissible(x) -> bool`: the line search takes no
        point it refuses (a basin to stay in).  Returns the result and the last factorisation
        of the plain tangent."""
        max_iter = self.max_iter if max_iter is None else int(max_iter)
        search = LineSearch(self.max_step, STATIC_TRIES, self.stress_scale, "Newton", "the energy",
                            "the step is not a descent direction (the tangent is not positive "
                            "definite here)")
        out = newton(self.point(np.array(x0, dtype=np.float64)), at=self.point,
                     tangent=lambda p: self.factor(p.x, cis), direction=self._descent,
                     search=search, tol=self.tol, max_iter=max_iter, factor=factor,
                     modified=modified, admissible=admissible,
                     after_failed_search=lambda p: self.evaluate(p.x),  # the engine back at x
                     near_move=NEAR_MOVE * self.engine.mesh.thickness, stall=STALL_ITERATIONS)
        if not out.converged and not out.reason:
            out.reason = f"Newton did not converge in {max_iter} iterations (residual {out.residual:.3g})"
        return out, out.factor

    def _descent(self, factor: Factor, point: Point) -> tuple[np.ndarray, float]:
        """Newton's step (N, 2) on the tangent, or on its least positive shift where it is not
        positive definite, and the energy's slope along it (f = -grad U)."""
        step_factor = factor if not factor.negative else self.least_positive_shift(factor)
        du = step_factor.solve(point.residual)
        full = np.zeros(2 * self.engine.node_count)
        full[self.free] = du
        return full.reshape(-1, 2), -float(point.residual @ du)

    def add_to_diagonal(self, K: sp.csr_matrix, diagonal: np.ndarray) -> sp.csr_matrix:
        """K + diag(diagonal) in K's own pattern (every diagonal entry is in it)."""
        out = K.copy()
        out.data[self._diagonal_slots(K)] += diagonal
        return out

    def _diagonal_slots(self, K: sp.csr_matrix) -> np.ndarray:
        if self._diag is None:
            row = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
            self._diag = np.flatnonzero(K.indices == row)
        return self._diag

    def least_positive_shift(self, factor: Factor) -> Factor:
        """K + sigma M factorised for the least sigma = 1e-7 2^k of the largest diagonal K/M
        (k < 40) that makes it positive definite.  Definiteness only grows with sigma, so k is
        bracketed by strides 1, 2, 4, ... from the last call's k and bisected: the sigma of
        doubling from k = 0, in a few factorisations instead of k + 1."""
        d = float(np.max(factor.matrix.diagonal() / self.mass))
        tried: dict[int, Factor | None] = {}

        def at(k: int) -> Factor | None:
            if k not in tried:
                sigma = 1e-7 * d * 2.0 ** k
                K = self.add_to_diagonal(factor.matrix, sigma * self.mass)
                try:
                    shifted = self.ldl.factorise(K, factor.shift + sigma, factor.project)
                    tried[k] = None if shifted.negative else shifted
                except SingularTangent:
                    tried[k] = None
            return tried[k]

        # the least definite k lies in (lo, hi]: lo not definite (or -1), hi definite (or 40)
        k, stride = self._shift_k, 1
        if at(k) is not None:
            lo, hi = k - 1, k
            while lo >= 0 and at(lo) is not None:
                lo, hi, stride = max(lo - 2 * stride, -1), lo, 2 * stride
        else:
            lo, hi = k, k + 1
            while hi < 40 and at(hi) is None:
                lo, hi, stride = hi, min(hi + 2 * stride, 40), 2 * stride
        if hi == 40:
            raise SingularTangent("no positive shift of the tangent found")
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if at(mid) is not None else (mid, hi)
        self._shift_k = hi
        return tried[hi]
