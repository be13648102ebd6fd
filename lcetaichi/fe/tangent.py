"""The consistent tangent K = d^2 U / dx^2 of the engine's energy, assembled sparse (numpy).

The same energy as fe/material.py (Gent, isochoric + strain-nematic coupling at each of the 9
Gauss points, mean-dilatation bulk per element), differentiated twice by hand; the forces that
Newton balances stay the engine's own (Taichi), and tests/test_equilibrium.py holds this matrix
against finite differences of those forces.  Vectorised over elements and points (the
kinematics from fe/kinematics.py), so a tangent is a few whole-mesh array operations, where a
finite-difference one would take a force evaluation per colour of the dofs
(benchmarks/quasistatic_costs.py times it).

Per point (F 2x2, F_zz = 1, J = det F, I1 = |F|^2 + 1, j = J^(-2/3), Ib = j I1,
s = 1 - (Ib - 3)/Jm, H = F^-T):
    W_gent = -(mu Jm / 2) ln s        dW/dIb = mu / (2 s),   d2W/dIb2 = mu / (2 Jm s^2)
    dIb/dF_ik = j (2 F_ik - (2/3) I1 H_ik)
    d2Ib/dF_ik dF_jl = -(2/3) H_jl dIb_ik - (4/3) j F_jl H_ik + 2 j d_ij d_kl + (2/3) j I1 H_il H_jk
    W_nem = a mu c E:(n n - I/3)     d2W/dF_ik dF_jl = a mu c d_ij (n n - I/3)_kl
Per element (A its reference area, area(x) = int J dA, exact with 3 x 3 Gauss, Jb = area / A):
    U_bulk = A (K/2) (ln Jb)^2,  d area / dx_ai = sum_g w_g cof(F)_ik G_ak,
    d2 area / dx_ai dx_bj = sum_g w_g e_ij e_kl G_ak G_bl   (constant: J is quadratic in F).
The Kelvin-Voigt stress is a rate term: it has no place in a static tangent.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from lcetaichi.fe.kinematics import ElementKinematics, as_tensor, cofactor, jacobian
from lcetaichi.fe.material import MaterialParams
from lcetaichi.fe.mesh import StripMesh

EPS2 = np.array([[0.0, 1.0], [-1.0, 0.0]])  # the 2-D permutation symbol e_ij


class Tangent:
    """Sparse tangent of one strip's energy over its free degrees of freedom.

    `free`: boolean mask over the 2 N degrees of freedom (2 i + component) that the assembled
    matrix keeps (prescribed nodes' rows and columns dropped); the sparsity is built once."""

    def __init__(self, mesh: StripMesh, material: MaterialParams, free: np.ndarray):
        self.mesh, self.material = mesh, material
        self.kinematics = ElementKinematics(mesh)
        self.G = np.asarray(mesh.qp_grad, dtype=np.float64)  # (9 points, 9 nodes, 2)
        self.w = np.asarray(mesh.qp_weight, dtype=np.float64)
        self.area = float(self.w.sum())
        self.elem = np.asarray(mesh.elem_nodes, dtype=np.int64)
        n = np.array([np.cos(material.director_rad), np.sin(material.director_rad)])
        nematic_kl = np.outer(n, n) - np.eye(2) / 3.0
        self.nematic_4 = np.einsum("ij,kl->ikjl", np.eye(2), nematic_kl).reshape(4, 4)
        # B[g, p = 2 i + k, q = 2 a + j] = dF_ik / dx_aj = d_ij G[g, a, k]
        B = np.einsum("ij,gak->gikaj", np.eye(2), self.G).reshape(9, 4, 18)
        self.B = B
        # sum_g w_g B_g^T (.) as one matrix product over (g, p): (18, 36)
        self.wBt = (self.w[:, None, None] * B).transpose(2, 0, 1).reshape(18, 36)
        self.G_flat = self.G.transpose(1, 0, 2).reshape(9, 18)  # [a, (g, k)]
        # H_il H_jk at (p = 2 i + k, q = 2 j + l): the flat indices of both factors
        i, k, j, l = np.unravel_index(np.arange(16), (2, 2, 2, 2))
        self.hh_left = (2 * i + l).reshape(4, 4)
        self.hh_right = (2 * j + k).reshape(4, 4)
        # d2 area / dx dx, (9, 2, 9, 2), the same for every element of the uniform mesh
        self.area_hessian = np.einsum("g,ij,gak,gbl,kl->aibj", self.w, EPS2, self.G, self.G,
                                      EPS2).reshape(18, 18)
        self._build_structure(np.asarray(free, dtype=bool))

    def _build_structure(self, free: np.ndarray) -> None:
        """CSR pattern of the free-free block and, per element entry, its slot (or -1)."""
        self.free = free
        index = np.full(free.size, -1, dtype=np.int64)
        index[free] = np.arange(int(free.sum()))
        self.size = int(free.sum())
        dof = (2 * self.elem[:, :, None] + np.arange(2)[None, None, :]).reshape(len(self.elem), 18)
        rows = np.repeat(index[dof], 18, axis=1).ravel()
        cols = np.tile(index[dof], (1, 18)).ravel()
        keep = (rows >= 0) & (cols >= 0)
        key = rows[keep] * self.size + cols[keep]
        unique, slot = np.unique(key, return_inverse=True)
        self.keep = keep
        self.slot = slot
        self.nnz = len(unique)
        self.indices = (unique % self.size).astype(np.int32)
        counts = np.bincount(unique // self.size, minlength=self.size)
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)

    def element_matrices(self, x: np.ndarray, cis: np.ndarray) -> np.ndarray:
        """(E, 18, 18) element stiffness matrices [N/m^2 per unit depth] at positions x (N, 2)
        and nodal cis fractions (N,); degree of freedom 2 a + i of node a."""
        mat = self.material
        mu, jm, K, a = mat.shear_modulus, mat.gent_jm, mat.bulk_modulus, mat.coupling
        components = self.kinematics.gradient(x)
        F = as_tensor(components)  # (E, 9, 2, 2): F_ik
        c = self.kinematics.at_points(cis)  # (E, 9)
        J = jacobian(components)
        cof = as_tensor(cofactor(components))
        E = len(F)
        Jc = np.maximum(J, 1e-12)
        H = cof / Jc[..., None, None]
        I1 = (F * F).sum(axis=(-2, -1)) + 1.0
        j = Jc ** (-2.0 / 3.0)
        slack = np.maximum(1.0 - (j * I1 - 3.0) / jm, 1e-9)
        d1 = mu / (2.0 * slack)
        d2 = mu / (2.0 * jm * slack ** 2)
        # the 4 x 4 point tangents d2W/dF_p dF_q, p = 2 i + k, flattened
        Fv, Hv = F.reshape(F.shape[:2] + (4,)), H.reshape(H.shape[:2] + (4,))
        dI = j[..., None] * (2.0 * Fv - (2.0 / 3.0) * I1[..., None] * Hv)
        # H_il H_jk as a (p = ik, q = jl) matrix: the swap of k and l in H (x) H
        HH = Hv[..., self.hh_left] * Hv[..., self.hh_right]
        # A4 = d2 dI dI + d1 ddI + a mu c (n n - I/3), with
        # ddI = -(2/3) dI H - (4/3) j H F + 2 j I + (2/3) j I1 HH, summed in place (the
        # scalars folded into the smaller factor first: fewer passes over the 4 x 4 arrays)
        d1j = d1 * j
        u = np.sqrt(d2)[..., None] * dI
        A4 = u[..., :, None] * u[..., None, :]
        A4 -= ((2.0 / 3.0) * d1[..., None] * dI)[..., :, None] * Hv[..., None, :]
        A4 -= ((4.0 / 3.0) * d1j[..., None] * Hv)[..., :, None] * Fv[..., None, :]
        A4 += ((2.0 / 3.0) * d1j * I1)[..., None, None] * HH
        A4[..., range(4), range(4)] += (2.0 * d1j)[..., None]
        A4 += (a * mu * c)[..., None, None] * self.nematic_4
        # element matrices: sum_g w_g B_g^T A_g B_g, B_g[p, q] = dF_p / dx_q (18 dofs q = 2 a + j)
        AB = A4 @ self.B  # (E, 9, 4, 18)
        Ke = self.wBt @ AB.reshape(E, 36, 18)  # (E, 18, 18)
        # mean-dilatation bulk: U = A (K/2) (ln Jb)^2 through the element's deformed area
        cof_w = (cof * self.w[None, :, None, None]).transpose(0, 2, 1, 3).reshape(E, 2, 18)
        g_area = self.G_flat @ cof_w.transpose(0, 2, 1)  # (E, 9, 2): d area / dx_ai
        Jb = np.maximum((J @ self.w) / self.area, 1e-12)  # int J dA, exact for the bicubic J
        lnJ = np.log(Jb)
        dU = K * lnJ / Jb  # dU/d area  (= A K ln Jb / Jb / A)
        ddU = K * (1.0 - lnJ) / (Jb ** 2 * self.area)  # d2U / d area^2
        ga = g_area.reshape(E, 18)
        Ke += (ddU[:, None] * ga)[:, :, None] * ga[:, None, :]
        Ke += dU[:, None, None] * self.area_hessian
        return Ke

    def matrix(self, x: np.ndarray, cis: np.ndarray) -> sp.csr_matrix:
        """The tangent over the free degrees of freedom, CSR (size x size), symmetric."""
        Ke = self.element_matrices(x, cis).reshape(-1)[self.keep]
        data = np.bincount(self.slot, weights=Ke, minlength=self.nnz)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))
