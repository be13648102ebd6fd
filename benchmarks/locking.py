"""Why not linear triangles: the pure-bending check with plain linear (P1) triangles.

A small-strain, plane-strain linear FE (numpy/scipy, independent of the Taichi engine) of the
free strip with the nematic eigenstress a mu c (n n - I/3), c linear through the thickness,
solved directly; its curvature against beam theory at 4, 8 and 16 rows.  Compare with the
engine's Q9 elements in tests/test_statics.py::test_pure_bending_matches_beam_theory.

    python3 benchmarks/locking.py
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

MU, K, A = 570e3, 28e6, 1.27
LAM = K - 2 * MU / 3
L, H = 400e-6, 30e-6
BOTTOM, TOP = 0.01, 0.0
PATTERN = "uniform"  # diagonals all one way ("uniform") or alternating ("alternating")


def beam_theory():
    e_ps = 4 * MU * (LAM + MU) / (LAM + 2 * MU)
    return -A * MU * (2 / 3 + LAM / (3 * (LAM + 2 * MU))) / e_ps * (TOP - BOTTOM) / H


def p1_curvature(rows):
    ny, nx = rows, int(round(L / H * rows))
    gx = nx + 1
    X = np.array([(i * L / nx, j * H / ny) for j in range(ny + 1) for i in range(nx + 1)])
    tris = []
    for j in range(ny):
        for i in range(nx):
            a, b, c, d = i + gx * j, i + 1 + gx * j, i + 1 + gx * (j + 1), i + gx * (j + 1)
            tris += [(a, b, c), (a, c, d)] if PATTERN == "alternating" and (i + j) % 2 else [(a, b, d), (b, c, d)]
    D = np.array([[LAM + 2 * MU, LAM, 0], [LAM, LAM + 2 * MU, 0], [0, 0, MU]])
    rows_i, cols_i, vals, f = [], [], [], np.zeros(2 * len(X))
    for t in tris:
        p = X[list(t)]
        area = 0.5 * abs(np.linalg.det(np.c_[np.ones(3), p]))
        grads = np.linalg.inv(np.c_[np.ones(3), p])[1:].T  # dN/dx, dN/dy per node
        B = np.zeros((3, 6))
        B[0, 0::2], B[1, 1::2] = grads[:, 0], grads[:, 1]
        B[2, 0::2], B[2, 1::2] = grads[:, 1], grads[:, 0]
        c = BOTTOM + (TOP - BOTTOM) * p[:, 1].mean() / H
        s0 = A * MU * c * np.array([2 / 3, -1 / 3, 0.0])  # eigenstress, director along x
        dofs = np.ravel([[2 * n, 2 * n + 1] for n in t])
        ke = area * B.T @ D @ B
        for r in range(6):
            for q in range(6):
                rows_i.append(dofs[r]); cols_i.append(dofs[q]); vals.append(ke[r, q])
        f[dofs] -= area * B.T @ s0
    Km = sp.csr_matrix((vals, (rows_i, cols_i)), shape=(2 * len(X),) * 2)
    mid = gx * (ny // 2)
    fixed = [2 * mid, 2 * mid + 1, 2 * (mid + nx) + 1]  # remove rigid motions only
    free = np.setdiff1d(np.arange(2 * len(X)), fixed)
    u = np.zeros(2 * len(X))
    u[free] = spla.spsolve(Km[free][:, free].tocsc(), f[free])
    ids = np.arange(mid, mid + gx)
    x = X[ids, 0]
    w = u[2 * ids + 1]
    sel = (x > 0.2 * L) & (x < 0.8 * L)
    return -2 * np.polyfit(x[sel], w[sel], 2)[0]  # w'' of the deflection; towards light > 0


if __name__ == "__main__":
    exact = beam_theory()
    print(f"beam theory: {exact:.4g} 1/m")
    for PATTERN in ("uniform", "alternating"):
        for rows in (4, 8, 16):
            k = p1_curvature(rows)
            print(f"P1 ({PATTERN} diagonals) rows {rows:2d}: {k:.4g} 1/m  error {k / exact - 1:+.1%}")
