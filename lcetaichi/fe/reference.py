"""A plain-numpy implementation of the engine's model and step: the benchmark's reference and
the tests' force oracle.

Written from SPEC section 2, independently of the Taichi kernels: whole-mesh array operations
over (element, quadrature point) instead of a loop per element (the kinematics of
fe/kinematics.py, which the tangent shares), the stress written through the cofactor
cof(F) = J F^-T, and the assembly by `np.bincount`.  Same model, to round-off:

  Q9 elements, 3 x 3 Gauss points g with weights w_g (mesh.qp_weight, sums to the area A_e).
  At each point, with F the in-plane deformation gradient (F_zz = 1), J = det F, C = F^T F,
  I1 = tr C + 1, I1bar = J^(-2/3) I1, c the cis fraction interpolated from the nodes:
      W_gent = -(mu Jm / 2) ln(1 - (I1bar - 3) / Jm)                    Gent, isochoric
      W_nem  = a mu c E : (n n - I/3),  E = (C - I) / 2 (3 x 3, E_zz = 0)  strain-nematic
  and per element, with the mean dilatation Jbar = (1 / A_e) sum_g w_g J_g,
      U_bulk = A_e (K / 2) (ln Jbar)^2.
  First Piola stresses (P = dW/dF):
      Gent:   (mu / slack) (J^(-2/3) F - (I1bar / 3) F^-T),  slack = 1 - (I1bar - 3) / Jm
      bulk:   (K ln Jbar / Jbar) cof(F)          (dJbar/dF_g = w_g cof(F_g) / A_e)
      nematic: a mu c F M,  M = (n n - I/3) restricted to the plane (E_zz = 0 drops M_zz)
      Kelvin-Voigt: 2 eta D cof(F),  D = sym(Fdot F^-1) (Cauchy 2 eta D pulled back)
  Nodal force f_a = -sum_e sum_g w_g P_g grad N_a(X_g).

The step is the engine's kick-drift-kick leapfrog with exact mass-proportional decay:
    v += dt/2 f/m;  x += dt v;  f = f(x, v);  v += dt/2 f/m;  v *= exp(-gamma dt)
(the viscous force uses the half-step velocity, as in the engine).  Valid for states with
J > 0 and I1bar - 3 < Jm everywhere: the reference has no status flags and no clamps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lcetaichi.fe.kinematics import ElementKinematics, cofactor, jacobian

if TYPE_CHECKING:  # numpy only at run time: the oracle does not import Taichi
    from lcetaichi.fe.material import MaterialParams
    from lcetaichi.fe.mesh import StripMesh


class ReferenceStrip:
    """The strip's forces, energies and leapfrog step in numpy (float64 unless `dtype`).

    Arrays over (element, point) are kept one per tensor component, shape (E, 9)
    (fe/kinematics.py)."""

    def __init__(self, mesh: StripMesh, material: MaterialParams, mass_scaling: float = 1.0,
                 dtype=np.float64):
        self.mesh = mesh
        self.material = material
        self.dtype = np.dtype(dtype)
        self.kinematics = kin = ElementKinematics(mesh, self.dtype)
        self.conn = kin.conn  # (E, 9)
        self._flat_conn = self.conn.ravel()
        self.node_count = mesh.node_count
        self.elem_count = mesh.elem_count
        self.weight = kin.weight  # (9,) w_g [m^2]
        self.elem_area = kin.area  # A_e, the same for every element
        # scatter: f_i[e, a] = -sum_(J, g) w_g P_iJ[e, g] grad[g, a, J], rows (J, g)
        grad = mesh.qp_grad.astype(self.dtype)  # (g, a, J): dN_a/dX_J at point g
        self._scatter = np.ascontiguousarray(grad.transpose(2, 0, 1).reshape(18, 9))
        self.mass = mesh.node_volume * material.density * mass_scaling
        n = np.array([np.cos(material.director_rad), np.sin(material.director_rad)])
        # M = n n - I/3 in the plane; its zz entry multiplies E_zz = 0
        self.nematic_tensor = np.outer(n, n) - np.eye(2) / 3.0

    # ---- constitutive law ----------------------------------------------------------------
    def _element_terms(self, x, cis, v=None, viscous=True):
        """Energy densities W_gent, W_nem (E, 9), the total Piola stress P[i][J] (E, 9) each,
        and the element log mean dilatation (E,)."""
        mat = self.material
        mu, jm, a, K = mat.shear_modulus, mat.gent_jm, mat.coupling, mat.bulk_modulus
        F = self.kinematics.gradient(x)
        (f11, f12), (f21, f22) = F
        c = self.kinematics.at_points(cis)
        J = jacobian(F)
        cof = cofactor(F)  # J F^-T
        trC = f11 * f11 + f12 * f12 + f21 * f21 + f22 * f22
        j23 = J ** (-2.0 / 3.0)
        I1bar = j23 * (trC + 1.0)  # F_zz = 1
        slack = 1.0 - (I1bar - 3.0) / jm
        W_gent = -0.5 * mu * jm * np.log(slack)
        # Gent: (mu / slack) (J^(-2/3) F - (I1bar / 3) F^-T)
        s_f = mu / slack * j23
        s_c = mu / slack * I1bar / (3.0 * J)
        # mean-dilatation bulk: (K ln Jbar / Jbar) cof(F)
        Jbar = (J @ self.weight) / self.elem_area
        lnJbar = np.log(Jbar)
        s_c = s_c - (K * lnJbar / Jbar)[:, None]
        # nematic: E : M with E = (C - I)/2, so dW/dF = a mu c F M
        (m11, m12), (_, m22) = self.nematic_tensor.tolist()  # Python floats keep the dtype
        C11 = f11 * f11 + f21 * f21
        C22 = f12 * f12 + f22 * f22
        C12 = f11 * f12 + f21 * f22
        EM = 0.5 * ((C11 - 1.0) * m11 + 2.0 * C12 * m12 + (C22 - 1.0) * m22)
        amc = a * mu * c
        W_nem = amc * EM
        P = [[s_f * F[i][j] - s_c * cof[i][j]
              + amc * (F[i][0] * (m11 if j == 0 else m12) + F[i][1] * (m12 if j == 0 else m22))
              for j in range(2)] for i in range(2)]
        eta = mat.viscosity
        if eta > 0.0 and viscous:
            if v is None:
                raise ValueError("a Kelvin-Voigt material needs the velocities v")
            Fd = self.kinematics.gradient(v)
            # L = Fdot F^-1 = Fdot cof^T / J;  D = sym L;  P_v = 2 eta D cof(F)
            L = [[(Fd[i][0] * cof[j][0] + Fd[i][1] * cof[j][1]) / J for j in range(2)]
                 for i in range(2)]
            D = [[0.5 * (L[i][j] + L[j][i]) for j in range(2)] for i in range(2)]
            Pv = [[2.0 * eta * (D[i][0] * cof[0][j] + D[i][1] * cof[1][j]) for j in range(2)]
                  for i in range(2)]
            P = [[P[i][j] + Pv[i][j] for j in range(2)] for i in range(2)]
        return W_gent, W_nem, P, lnJbar

    # ---- public API ----------------------------------------------------------------------
    def forces(self, x, cis, v=None) -> np.ndarray:
        """-dU/dx at the nodes, (N, 2) [N/m] (plus the Kelvin-Voigt force when eta > 0)."""
        P = self._element_terms(x, cis, v)[2]
        w = self.weight
        f = np.empty((self.node_count, 2), dtype=self.dtype)
        for i in range(2):
            wP = np.concatenate([P[i][0] * w, P[i][1] * w], axis=1)  # (E, 18), columns (J, g)
            fe = wP @ self._scatter  # (E, a)
            f[:, i] = -np.bincount(self._flat_conn, weights=fe.ravel(), minlength=self.node_count)
        return f

    def energy(self, x, cis) -> tuple[float, float]:
        """(elastic = Gent + bulk, nematic) energy per unit depth [J/m]."""
        W_gent, W_nem, _, lnJbar = self._element_terms(x, cis, viscous=False)
        K = self.material.bulk_modulus
        elastic = float((W_gent @ self.weight).sum() + self.elem_area * 0.5 * K * (lnJbar ** 2).sum())
        return elastic, float((W_nem @ self.weight).sum())

    def inverse_mass(self, prescribed=()) -> np.ndarray:
        """1/m per node with 0 at the prescribed nodes (the engine's node_inv_mass)."""
        inv = 1.0 / self.mass
        inv[np.asarray(prescribed, dtype=np.intp)] = 0.0
        return inv

    def step(self, x, v, cis, dt, gamma, inv_mass, f=None):
        """One leapfrog step; returns (x, v, f) with f the forces at the new state (pass it
        back in to avoid recomputing).  inv_mass (N,) is 0 for prescribed nodes."""
        x = np.asarray(x, dtype=self.dtype)
        v = np.asarray(v, dtype=self.dtype)
        if f is None:
            f = self.forces(x, cis, v)
        half = (0.5 * dt * np.asarray(inv_mass)).astype(self.dtype)[:, None]
        v = v + half * f  # kick half
        x = x + self.dtype.type(dt) * v  # drift
        f = self.forces(x, cis, v)
        v = (v + half * f) * self.dtype.type(np.exp(-gamma * dt))  # kick half, damp
        return x, v, f

    def advance(self, x, v, cis, nsteps, dt, gamma, inv_mass, f=None):
        """nsteps leapfrog steps; returns (x, v, f)."""
        for _ in range(int(nsteps)):
            x, v, f = self.step(x, v, cis, dt, gamma, inv_mass, f)
        return x, v, f
