"""The Q9 elements' kinematics in numpy, over (element, quadrature point): the deformation
gradient F, J = det F and cof(F) = J F^-T of a configuration, and nodal fields at the points.
The numpy side of the package (the tangent, fe/tangent.py; the reference, fe/reference.py) takes
them from here; the Taichi kernels have their own (fe/engine.py, fe/material.py).

Component form: F[i][J] = dx_i / dX_J, one (E, 9) array per component.  One matrix product per
component gathers every element's points (the nodal values of an element times the shape
gradients at its nine points), and the 2 x 2 algebra is then written out by components, which
numpy runs far faster than batched 2 x 2 products.  `as_tensor` stacks components into (E, 9,
2, 2) where a caller wants the tensor form.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # numpy only at run time
    from lcetaichi.fe.mesh import StripMesh


class ElementKinematics:
    """The kinematics of one mesh's elements, in `dtype` (float64 unless given).

    conn (E, 9) the element nodes; weight (9,) the quadrature weights w_g [m^2]; area the
    reference element area A_e = sum_g w_g [m^2] (the same for every element)."""

    def __init__(self, mesh: StripMesh, dtype=np.float64):
        self.dtype = real = np.dtype(dtype)
        self.conn = np.asarray(mesh.elem_nodes, dtype=np.intp)  # (E, 9)
        self.node_count = mesh.node_count
        self.weight = mesh.qp_weight.astype(real)  # (9,) w_g [m^2]
        self.area = float(mesh.qp_weight.sum())
        grad = mesh.qp_grad.astype(real)  # (g, a, J): dN_a/dX_J at point g
        # dx_i/dX_J at (e, g) = sum_a x_i[e, a] grad[g, a, J]  ->  x_i[conn] @ gather, columns (J, g)
        self.gather = np.ascontiguousarray(grad.transpose(1, 2, 0).reshape(9, 18))
        self._shape_t = np.ascontiguousarray(mesh.qp_shape.T.astype(real))  # (a, g)

    def gradient(self, x) -> list:
        """Components of F = dx/dX (or of Fdot, given velocities) at every point: F[i][J],
        each (E, 9)."""
        x = np.asarray(x, dtype=self.dtype)
        out = []
        for i in range(2):
            g = x[:, i][self.conn] @ self.gather  # (E, 18), columns (J, g)
            out.append([g[:, :9], g[:, 9:]])
        return out

    def at_points(self, values) -> np.ndarray:
        """A nodal field (N,) (or one number) interpolated at every point, (E, 9)."""
        c = np.broadcast_to(np.asarray(values, dtype=self.dtype), (self.node_count,))
        return c[self.conn] @ self._shape_t


def jacobian(F) -> np.ndarray:
    """J = det F of F's components."""
    (f11, f12), (f21, f22) = F
    return f11 * f22 - f12 * f21


def cofactor(F):
    """The components of cof(F) = J F^-T."""
    (f11, f12), (f21, f22) = F
    return (f22, -f21), (-f12, f11)


def as_tensor(F) -> np.ndarray:
    """2 x 2 components, each (E, 9), as one C-ordered (E, 9, 2, 2) array."""
    out = np.empty(F[0][0].shape + (2, 2), dtype=F[0][0].dtype)
    for i in range(2):
        for j in range(2):
            out[..., i, j] = F[i][j]
    return out
