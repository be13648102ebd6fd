"""Sparse symmetric factorisation of the tangent: `LDL` factorises, a `Factor` is the result.

P K P^T = L D L^T (QDLDL: AMD ordering, no pivoting).  The matrices factorised here share one
sparsity pattern (the tangent's), so the ordering and the symbolic analysis are done once and a
refactorisation is numeric only (benchmarks/quasistatic_costs.py times it).  By
Sylvester the signs of D are the inertia of K: the number of negative pivots is the number of
negative eigenvalues, which tells a stable equilibrium from a saddle.
"""

from __future__ import annotations

import weakref

import numpy as np
import qdldl
import scipy.sparse as sp


class SingularTangent(ArithmeticError):
    """The tangent could not be factorised (a zero pivot)."""


class Factor:
    """One factorised matrix: `solve`, its inertia (`negative` pivots), the matrix itself, and
    what it stands for.  For a free strip the matrix is K + sigma M (`shift` = sigma) and
    `project` removes the rigid modes from every solution; `x`, `cis`: the positions (N, 2)
    and the cis field (N,) of the tangent, where it is one (a checkpoint rebuilds it there)."""

    def __init__(self, matrix: sp.csr_matrix, solver, negative: int, shift: float = 0.0,
                 project=None, x: np.ndarray | None = None, cis: np.ndarray | None = None):
        self.matrix = matrix
        self._solver = solver
        self.negative = negative  # negative pivots = negative eigenvalues (of the constrained K)
        self.shift = shift
        self.project = project
        self.x = x
        self.cis = cis

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = self._solver.solve(np.ascontiguousarray(b, dtype=np.float64))
        return x if self.project is None else self.project(x)


class LDL:
    """The factoriser of the matrices of one sparsity pattern, with its pool of QDLDL solvers:
    every live Factor needs a solver of its own; it is taken from the pool (an update of a
    solver is numeric only) and goes back when the Factor is dropped."""

    def __init__(self):
        self._pool: list = []
        self._pattern = None  # (which CSR entries are the upper triangle, its CSC indptr)

    def factorise(self, K: sp.csr_matrix, shift: float = 0.0, project=None,
                  x: np.ndarray | None = None, cis: np.ndarray | None = None) -> Factor:
        """K (symmetric, CSR, sorted indices) factorised; shift, project, x, cis: what it stands
        for (see Factor)."""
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
        out = Factor(K, solver, int(np.count_nonzero(pivots < 0.0)), shift, project, x, cis)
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
