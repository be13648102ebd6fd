"""What one quasi-static step costs, piece by piece (medians of repeated calls, one process):
a force evaluation through the engine, the exact tangent, its factorisation with inertia, the
lowest mode by inverse iteration, one light pass.  With --profile, the headline scene run
quasi-statically in this process, with the time spent in each piece and the snap's
generalized-alpha counts (steps, failures, iterations, factorisations, force evaluations).

    python benchmarks/quasistatic_costs.py [ROWS ...]
    python benchmarks/quasistatic_costs.py --profile ROWS [KEY=VALUE ...]   # scene overrides
"""

import collections
import functools
import shutil
import statistics
import sys
import tempfile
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
    eng.set_cis(cis)  # the field Newton balances is the engine's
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


def profile(rows: int, overrides=()) -> None:
    """The headline scene at `rows`, quasi-statically, with every piece timed (wrapped)."""
    from lcetaichi.fe import equilibrium, implicit, strips, tangent
    from lcetaichi.sim import drivers
    from lcetaichi.sim.runner import run_scene

    spent, calls, snap = collections.defaultdict(float), collections.Counter(), collections.Counter()
    in_snap = [False]

    def wrap(owner, name):
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def timed(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t
                calls[name] += 1
                if name == "evaluate" and in_snap[0]:
                    snap["evaluations"] += 1
        setattr(owner, name, timed)

    for owner, name in ((equilibrium.Equilibrium, "evaluate"), (equilibrium.Equilibrium, "factor"),
                        (equilibrium.Equilibrium, "solve"), (equilibrium.Equilibrium, "lowest_modes"),
                        (tangent.Tangent, "matrix"), (drivers.LightDriver, "before_chunk"),
                        (drivers.LightDriver, "correct"), (strips.StripAccess, "chunk_report")):
        wrap(owner, name)
    step = implicit.GeneralizedAlpha.solve_step

    def counted(self, state, dt, cis):
        in_snap[0] = True
        i0, f0 = self.iterations, self.factorisations
        out = step(self, state, dt, cis)
        in_snap[0] = False
        snap["steps"] += 1
        snap["failed"] += out.state is None
        snap["iterations (accepted steps)"] += self.iterations - i0
        snap["factorisations"] += self.factorisations - f0
        return out
    implicit.GeneralizedAlpha.solve_step = counted

    scene = load_scene("scenes/aperture-300um-45mW.toml",
                       [f"mesh.rows={rows}", "dynamics.solver=quasistatic", "output.render=false",
                        *overrides])
    out = tempfile.mkdtemp()
    try:
        t = time.perf_counter()
        summary = run_scene(scene, out, quiet=True)
        wall = time.perf_counter() - t
    finally:
        shutil.rmtree(out, ignore_errors=True)
    print(f"rows {rows}: {wall:.1f} s in this process; snap {summary['snap_time_after_light_s']:.6f} s "
          f"after light-on; {summary['quasistatic']}")
    for name, seconds in sorted(spent.items(), key=lambda kv: -kv[1]):
        print(f"  {name:14s} {seconds:7.2f} s  {calls[name]:6d} calls  {1e3 * seconds / calls[name]:7.2f} ms")
    print("  snap:", dict(snap))


if __name__ == "__main__":
    backend.ensure("cpu", 64)
    if sys.argv[1:2] == ["--profile"]:
        profile(int(sys.argv[2]), sys.argv[3:])
    else:
        for rows in [int(a) for a in sys.argv[1:]] or [2, 4]:
            print(costs(rows))
