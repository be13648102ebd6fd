"""The explicit time step's stability limit, measured on the mesh itself.

Leapfrog is stable for dt < 2 / omega_max, omega_max the highest frequency of the lumped-mass
system linearised at the current state.  We find omega_max with a Lanczos iteration (scipy
eigsh) on M^-1/2 K M^-1/2, each product K u a central difference of the engine's own forces, so
the limit accounts for the element type, the mass lumping, mass scaling and the material
exactly.  (The textbook estimate C h_min / c with c = sqrt((K + 4 mu / 3) / rho) is printed
beside it for orientation.)  Kelvin-Voigt viscosity damps the top mode with ratio
zeta = eta omega_max / (K + 4 mu / 3) and lowers the limit to (2 / omega)(sqrt(1 + zeta^2) - zeta).
"""

from __future__ import annotations

import numpy as np

from lcetaichi.fe.engine import Engine


def max_frequency(engine: Engine, relative_step: float = 1e-6) -> float:
    """omega_max [rad/s] of the engine linearised at its current positions (free nodes only)."""
    return top_mode(engine, relative_step)[0]


def top_mode(engine: Engine, relative_step: float = 1e-6, start: np.ndarray | None = None):
    """(omega_max [rad/s], its mode over the dofs) of the engine linearised at its current
    positions; `start`: the last measurement's mode, where Lanczos begins."""
    from scipy.sparse.linalg import LinearOperator, eigsh  # here: a quasi-static run needs none
    x0 = engine.positions()
    v0 = engine.velocities()
    free = np.ones(engine.node_count, dtype=bool)
    free[engine.prescribed] = False
    m = np.repeat(engine.mass, 2).reshape(-1, 2)
    inv_sqrt_m = np.where(free[:, None], 1.0 / np.sqrt(m), 0.0)
    eps = relative_step * engine.mesh.node_spacing

    def matvec(u):
        du = u.reshape(-1, 2) * inv_sqrt_m
        scale = np.max(np.abs(du)) or 1.0
        du = du / scale
        engine.set_positions(x0 + eps * du)
        fp = engine.forces()
        engine.set_positions(x0 - eps * du)
        fm = engine.forces()
        ku = -(fp - fm) / (2.0 * eps) * scale
        return (ku * inv_sqrt_m).ravel()

    n = 2 * engine.node_count
    op = LinearOperator((n, n), matvec=matvec, dtype=np.float64)
    # Start from the last measurement's top mode when there is one (it moves little between
    # measurements, so Lanczos converges in a fraction of the products), else a fixed random
    # vector (reproducible runs).
    if start is not None and start.shape == (n,) and np.any(start):
        v_start = start
    else:
        v_start = np.random.default_rng(0).standard_normal(n) * np.repeat(free, 2)
    try:
        lam, vec = eigsh(op, k=1, which="LA", tol=1e-4, v0=v_start, maxiter=400, ncv=24)
    finally:
        engine.set_positions(x0, v0)
    return float(np.sqrt(max(lam[0], 0.0))), vec[:, 0].copy()


def stable_time_step(engine: Engine, start: np.ndarray | None = None) -> dict:
    """The stability limit and the quantities behind it (SI), and under "top_mode" the mode
    of omega_max (pass it as `start` to the next measurement of the same strip)."""
    omega, mode = top_mode(engine, start=start)
    mat = engine.material
    modulus = mat.dilatational_modulus
    zeta = mat.viscosity * omega / modulus
    dt_limit = 2.0 / omega * (np.sqrt(1.0 + zeta * zeta) - zeta)
    wave_speed = np.sqrt(modulus / (mat.density * engine.mass_scaling))
    return {
        "omega_max": omega,
        "dt_limit": float(dt_limit),
        "viscous_zeta": float(zeta),
        "wave_speed": float(wave_speed),
        "courant_estimate": float(engine.mesh.node_spacing / wave_speed),
        "top_mode": mode,
    }
