"""What one quasi-static step costs, piece by piece (medians of repeated calls, one process):
a force evaluation through the engine, the exact tangent, its factorisation with inertia, the
lowest mode by inverse iteration, one light pass.

    python benchmarks/quasistatic_costs.py [ROWS ...]
"""

import statistics
import sys
import time

import numpy as np

from lcetaichi import backend
from lcetaichi.fe.equilibrium import Equilibrium
from lcetaichi.scene.schema import load_scene
from lcetaichi.sim.drivers import light_model
from lcetaichi.sim.simulation import Simulation


def median_ms(fn, n=15):
    fn()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def costs(rows: int) -> dict:
    scene = load_scene("scenes/aperture-300um-45mW.toml",
                       [f"mesh.rows={rows}", "dynamics.solver=quasistatic"])
    sim = Simulation(scene)
    eng = sim.engine
    eq = Equilibrium(eng, "clamped", sim.stress_scale, tol=1e-6)
    cis = np.zeros(eng.node_count)
    x = eq.solve(eng.positions(), cis)[0].x
    factor = eq.factor(x, cis)
    _, mode = eq.lowest_modes(factor, 1)
    light = light_model(sim)
    return {
        "rows": rows, "free dof": int(eq.free.sum()), "nonzeros": factor.matrix.nnz,
        "evaluate ms": median_ms(lambda: eq.evaluate(x)),
        "tangent ms": median_ms(lambda: eq.tangent.matrix(x, cis)),
        "tangent + LU ms": median_ms(lambda: eq.factor(x, cis)),
        "solve ms": median_ms(lambda: factor.solve(np.ones(factor.matrix.shape[0]))),
        "lowest mode ms": median_ms(lambda: eq.lowest_modes(factor, 1, v0=mode[:, 0] + 1e-3)),
        "light pass ms": median_ms(lambda: light.compute_beer(eng.pool.node_x, eng.pool.node_cis,
                                                               450.0, scene.light.penetration_depth)),
    }


if __name__ == "__main__":
    backend.ensure("cpu", 64)
    for rows in [int(a) for a in sys.argv[1:]] or [2, 4]:
        print(costs(rows))
