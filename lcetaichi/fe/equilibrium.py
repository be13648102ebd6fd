"""Mechanical equilibrium at a frozen cis field, and its stability: Newton on the engine's energy.

The residual and the energy are the engine's own (its Taichi force kernel); the tangent is
fe/tangent.py's exact one.  Newton steps are damped by a backtracking line search on the energy
(so Newton does not climb to a saddle), capped in size, and rejected where an element would
invert.  The tangent's inertia (negative pivots of its symmetric factorisation) and the lowest
eigenvalue of K phi = lambda M phi (shift-invert on the same factorisation) tell a stable
equilibrium from a saddle; lambda is omega^2 of the slowest mode [1/s^2].

Boundary conditions: prescribed nodes (clamped, pinned) drop out of the unknowns.  A free strip
has three rigid modes (two translations, a rotation); they are removed by the constraint that
each step be M-orthogonal to them: the factorised matrix is K + sigma M (sigma a 1e-9 of the
stiffest diagonal: regular, every mode lifted by sigma), and every solution is projected onto
the M-complement of R, the rigid modes M-orthonormal.  Deformation modes keep their
eigenvalues (reported with sigma taken off); the matrix stays sparse.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import weakref

import numpy as np
import qdldl
import scipy.sparse as sp

from lcetaichi.fe.measure import largest_move
from lcetaichi.fe.report import STATUS_INVERTED, STATUS_LOCKUP, STATUS_NONFINITE
from lcetaichi.fe.tangent import Tangent


# A tangent factorised within this fraction of h0 of an equilibrium stands for the one there:
# its lowest eigenvalue is off by about that fraction (the fold time by far less).
NEAR_MOVE = 1e-3


class SingularTangent(ArithmeticError):
    """The tangent could not be factorised (a zero pivot)."""


class LDL:
    """P K P^T = L D L^T of the matrices of one sparsity pattern (QDLDL: AMD ordering, no
    pivoting), the ordering and symbolic analysis done once: a refactorisation is numeric only
    (rows 4: 1.4 ms, against 6.2 ms for SuperLU; benchmarks/quasistatic_costs.py).  By Sylvester
    the signs of D are the inertia of K.  Every live factorisation needs a solver of its own:
    they are taken from a pool and go back to it when the factorisation is dropped."""

    def __init__(self):
        self._pool: list = []
        self._pattern = None  # (which CSR entries are the upper triangle, its CSC indptr)

    def factorise(self, K: sp.csr_matrix) -> "Factorisation":
        """K (symmetric, CSR, sorted indices) factorised."""
        upper = self._upper(K)
        solver = self._pool.pop() if self._pool else None
        try:
            if solver is None:
                solver = qdldl.Solver(upper, upper=True)
            else:
                solver.update(upper, upper=True)
        except (RuntimeError, ValueError) as error:  # a zero pivot (a fresh solver says so)
            raise SingularTangent(str(error)) from None
        pivots = solver.factors()[1]  # an update does not say so: read the pivots
        if not np.all(np.isfinite(pivots)) or np.any(pivots == 0.0):
            self._pool.append(solver)
            raise SingularTangent("the tangent has a zero or non-finite pivot")
        out = Factorisation(solver, int(np.count_nonzero(pivots < 0.0)))
        weakref.finalize(out, self._pool.append, solver)
        return out

    def _upper(self, K: sp.csr_matrix) -> sp.csc_matrix:
        """The upper triangle in CSC: by symmetry, the lower triangle of the CSR arrays (which
        entries those are is worked out once: the pattern is fixed)."""
        if self._pattern is None:
            row = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
            keep = K.indices <= row
            indptr = np.concatenate([[0], np.cumsum(np.bincount(row[keep], minlength=K.shape[0]))])
            self._pattern = (keep, K.indices[keep], indptr)
        keep, indices, indptr = self._pattern
        return sp.csc_matrix((K.data[keep], indices, indptr), shape=K.shape)


class Factorisation:
    """One factorised matrix: solve, and the number of its negative pivots."""

    def __init__(self, solver, negative: int):
        self._solver = solver
        self.negative = negative

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._solver.solve(np.ascontiguousarray(b, dtype=np.float64))


@dataclass
class Factor:
    """A factorised tangent: solve, its inertia, and the matrix itself (plus `shift` sigma M,
    with `project` removing the rigid modes from every solution, for a free strip)."""
    matrix: sp.csr_matrix
    lu: Factorisation
    shift: float = 0.0
    project: object = None
    x: np.ndarray | None = None  # the positions (N, 2) of the tangent

    @property
    def negative(self) -> int:
        """Negative pivots = negative eigenvalues of the (constrained) tangent."""
        return self.lu.negative

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = self.lu.solve(b)
        return x if self.project is None else self.project(x)


@dataclass
class NewtonResult:
    x: np.ndarray  # (N, 2) positions [m]
    converged: bool
    iterations: int
    residual: float  # largest free force over mu * node spacing
    energy: float  # elastic + nematic [J/m]
    reason: str = ""  # why it stopped, when not converged
    history: list = field(default_factory=list)  # residual after each iteration
    tangents: int = 0  # tangents assembled and factorised
    # the tangent factorised at the start of Newton's last step, when that step moved no node
    # more than NEAR_MOVE h0: it stands for the tangent at x (inertia, lowest mode)
    near_factor: Factor | None = None


class Equilibrium:
    """Newton equilibria and their stability for one strip of an Engine (StripAccess).

    stress_scale: mu * node spacing [N/m], the unit of the residual; tol: converged when the
    largest free force is below tol * stress_scale; max_step: the largest nodal move of one
    Newton step [m] (default a fifth of the thickness)."""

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
        self._shift_k = 0  # the last positive shift's exponent (_shifted)
        self.evaluations = 0
        self.last_reason: str | None = None  # why the caller's last attempt failed (its note)

    # ---- the engine's energy and forces -------------------------------------------------
    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, float, int]:
        """(free forces, energy [J/m], status flags) at positions x (N, 2); the engine is left
        there (velocities untouched, but zeroed with Kelvin-Voigt viscosity, whose forces see
        them)."""
        self.evaluations += 1
        f, energy, status = self.engine.evaluate(x)
        status |= 0 if np.all(np.isfinite(x)) else STATUS_NONFINITE
        f = f.reshape(-1)[self.free]
        if not np.all(np.isfinite(f)) or not np.isfinite(energy):
            status |= STATUS_NONFINITE
        return f, energy, status

    def residual_of(self, f: np.ndarray) -> float:
        return float(np.max(np.abs(f))) / self.stress_scale if f.size else 0.0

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
        """The (constrained) tangent at x, factorised."""
        K = self.tangent.matrix(x, cis)
        shift, project = 0.0, None
        if self.rigid:
            # K + sigma M is regular (the rigid modes at sigma, every deformation mode lifted
            # by sigma, far below the lowest); solutions lose their rigid part by projection
            R, m = self.rigid_modes(x), self.mass
            shift = 1e-9 * float(np.max(K.diagonal() / m))
            K = self.shifted(K, shift * m)
            project = lambda u: u - R @ (R.T @ (m * u))  # noqa: E731
        return Factor(K, self.ldl.factorise(K), shift, project, np.array(x, dtype=np.float64))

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
        from scipy.sparse.linalg import LinearOperator, eigsh  # rarely needed; ~0.1 s to import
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
        K = self.shifted(factor.matrix, -lam * self.mass)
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
        """Newton from x0 at the frozen cis field (set on the engine).  `factor`: a tangent to
        start with.  With `modified`, a tangent is kept while it contracts the residual at
        least fourfold an iteration (a factorisation costs several force evaluations), else
        refreshed; without, every iteration has its own (full Newton).  Where the tangent is
        not positive definite the step is taken on K + sigma M (sigma raised until it is), a
        descent direction for the energy, so Newton heads for a minimum, not a saddle.
        `admissible(x) -> bool`: the line search takes no point it refuses (a basin to stay in).
        Returns the result and the last factorisation of the plain tangent."""
        max_iter = self.max_iter if max_iter is None else int(max_iter)
        x = np.array(x0, dtype=np.float64)
        self.engine.set_cis(cis)  # the field the forces see is the tangent's
        f, energy, status = self.evaluate(x)
        if status:
            return NewtonResult(x, False, 0, np.inf, energy, _status_reason(status)), factor
        res = self.residual_of(f)
        out = NewtonResult(x, res < self.tol, 0, res, energy)
        fresh = False  # whether `factor` is the tangent at the current iterate
        energies = [energy]
        prior = res
        while not out.converged and out.iterations < max_iter:
            if factor is None or (not modified and not fresh) or (
                    not fresh and out.history and out.history[-1] > 0.25 * prior):
                factor = self.factor(x, cis)
                out.tangents += 1
                fresh = True
            prior = res
            step_factor = factor if not factor.negative else self._shifted(factor)
            du = step_factor.solve(f)
            step = self._line_search(x, du, f, energy, admissible)
            if step is None:
                if not fresh:  # an old tangent: refresh it and try again
                    factor = self.factor(x, cis)
                    out.tangents += 1
                    fresh = True
                    continue
                out.reason = self._failed_reason
                break
            moved = largest_move(step[0] - x)
            near = factor if fresh and moved <= NEAR_MOVE * self.engine.mesh.thickness else None
            x, f, energy = step
            res = self.residual_of(f)
            fresh = False
            out.iterations += 1
            out.history.append(res)
            energies.append(energy)
            out.x, out.residual, out.energy = x, res, energy
            out.converged = res < self.tol
            # stalled: neither the residual nor the energy has moved over six iterations
            if (len(out.history) >= 6 and res > 0.9 * out.history[-6]
                    and energies[-7] - energy <= 1e-12 * abs(energy)):
                out.reason = (f"Newton stalled: the largest free force stays at {res:.3g} x mu h "
                              f"after {out.iterations} iterations")
                break
        if not out.converged and not out.reason:
            out.reason = f"Newton did not converge in {max_iter} iterations (residual {res:.3g})"
        if out.converged and out.iterations:
            out.near_factor = near
        return out, factor

    def shifted(self, K: sp.csr_matrix, diagonal: np.ndarray) -> sp.csr_matrix:
        """K + diag(diagonal) in K's own pattern (every diagonal entry is in it)."""
        out = K.copy()
        out.data[self._diagonal_slots(K)] += diagonal
        return out

    def _diagonal_slots(self, K: sp.csr_matrix) -> np.ndarray:
        if self._diag is None:
            row = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
            self._diag = np.flatnonzero(K.indices == row)
        return self._diag

    def _shifted(self, factor: Factor) -> Factor:
        """K + sigma M factorised for the least sigma = 1e-7 2^k of the largest diagonal K/M
        (k < 40) that makes it positive definite.  Definiteness only grows with sigma, so k is
        bracketed by strides 1, 2, 4, ... from the last call's k and bisected: the sigma of
        doubling from k = 0, in a few factorisations instead of k + 1."""
        d = float(np.max(factor.matrix.diagonal() / self.mass))
        tried: dict[int, Factor | None] = {}

        def at(k: int) -> Factor | None:
            if k not in tried:
                sigma = 1e-7 * d * 2.0 ** k
                K = self.shifted(factor.matrix, sigma * self.mass)
                try:
                    shifted = Factor(K, self.ldl.factorise(K), factor.shift + sigma, factor.project)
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

    def _line_search(self, x, du, f, energy, admissible=None):
        """Backtrack along du until the energy decreases (Armijo) or, near round-off, the
        residual does; the step is capped at max_step per node.  Returns (x, f, energy) or None
        (with self._failed_reason)."""
        full = np.zeros(2 * self.engine.node_count)
        full[self.free] = du
        move = largest_move(full)
        alpha = min(1.0, self.max_step / move) if move > 0 else 1.0
        slope = -float(f @ du)  # dU/dalpha at 0 (f = -grad U)
        res0 = self.residual_of(f)
        noise = 1e-12 * max(abs(energy), 1e-30)
        self._failed_reason = "Newton: no step along the Newton direction lowers the energy"
        if slope >= 0.0:
            self._failed_reason = ("Newton: the step is not a descent direction (the tangent is "
                                   "not positive definite here)")
        for _ in range(30):
            trial = x + alpha * full.reshape(-1, 2)
            ft, et, status = self.evaluate(trial)
            if status:
                self._failed_reason = "Newton: " + _status_reason(status) + " along every step tried"
            elif admissible is not None and not admissible(trial):
                self._failed_reason = "Newton: every step tried leaves the basin of the initial state"
            elif _accept_step(et, energy, 1e-4 * alpha * slope, noise, self.residual_of(ft) < res0):
                return trial, ft, et
            alpha *= 0.5
        self.evaluate(x)  # leave the engine where Newton stood
        return None


def _accept_step(new: float, old: float, armijo: float, noise: float, residual_fell: bool) -> bool:
    """A line-search point: it lowers the merit by Armijo's share (armijo < 0) of the slope,
    by more than the merit's round-off; within round-off the merit cannot tell (near a
    converged state the decrement is far below it, and a step that "lowers" it by noise may
    walk along a soft mode to another equilibrium), so the residual must fall instead."""
    if abs(new - old) <= noise:
        return residual_fell
    return new <= old + armijo


def _status_reason(status: int) -> str:
    if status & STATUS_NONFINITE:
        return "the forces are NaN or infinite"
    if status & STATUS_INVERTED:
        return "an element inverts (J <= 0)"
    if status & STATUS_LOCKUP:
        return "the Gent chain limit is reached"
    return f"status {status}"
