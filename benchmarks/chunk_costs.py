"""What each call of the runner's chunk costs (issue 7): the launches and reads around the steps.

    python3 benchmarks/chunk_costs.py [--preset explicit-draft] [--repeats 200]

Builds the headline scene (aperture 300 um, 45 mW/cm^2) at the preset, lays its buckled state,
and times, each `--repeats` times after one warm-up call: one step (`advance(1)`), the forces,
the chunk report, the last-good copy, the light pass (`compute_beer`), the isomerization, and
the steps of one light-pass interval.  Prints microseconds per call (medians of 5 batches) and
the share of the per-chunk work in a chunk.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="explicit-draft")
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args(argv)

    from lcetaichi import backend
    backend.init("cpu", 64, threads=1)
    from lcetaichi.sim.drivers import LightDriver
    from lcetaichi.sim.simulation import Simulation
    from lcetaichi.scene.presets import apply_preset
    from lcetaichi.scene.schema import load_scene

    scene = load_scene(ROOT / "scenes" / "aperture-300um-45mW.toml", overrides=apply_preset(args.preset))
    sim = Simulation(scene)
    eng = sim.engine
    driver = LightDriver(sim, scene.stages[1])
    light = driver.model
    n = sim.record_steps

    def per_call(fn, repeats=args.repeats):
        fn()
        batches = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(repeats):
                fn()
            batches.append((time.perf_counter() - t0) / repeats * 1e6)
        return statistics.median(batches)

    costs = {
        "advance(1)": per_call(lambda: eng.advance(1, sim.dt)),
        "compute_forces": per_call(eng.compute_forces),
        "chunk_report": per_call(eng.chunk_report),
        "mark_good": per_call(eng.mark_good),
        "light pass (compute_beer)": per_call(
            lambda: light.compute_beer(eng.node_x, eng.node_cis, scene.stages[1].intensity, driver.depth)),
        "isomerize": per_call(lambda: light.isomerize(eng.node_cis, 1e-3, driver.tau, driver.saturation)),
    }
    eng.compute_forces()
    steps = per_call(lambda: eng.advance(n, sim.dt), repeats=max(3, args.repeats // 50))
    extra = sum(v for k, v in costs.items() if k != "advance(1)")
    print(f"preset {args.preset}: {sim.mesh.elem_count} elements, {n} steps per light-pass interval")
    for k, v in costs.items():
        print(f"  {k:28s} {v:8.1f} us")
    print(f"  {'steps of one chunk':28s} {steps:8.1f} us")
    print(f"per-chunk work (all but advance(1)): {extra:.0f} us = {100 * extra / (steps + extra):.1f} % of a chunk")


if __name__ == "__main__":
    main()
