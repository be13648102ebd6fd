"""Batched runs: many scenes whose strips share one Engine, advanced by the same launches.

Scenes batch together when their Engines would be the same (`batch_key`: geometry, mesh,
precision, material, mass scaling, damping); the light, the stages, the initial shape and the
clocks may differ, as they do between the points of a sweep row.  Each strip keeps its own
Simulation, light model, time step, stage logic and outputs: `stages.StageLoop` runs it as a
generator that stops where its strip must advance, and the batch advances every waiting strip
in one `Engine.advance_strips` (one launch on a CPU, one launch a step on a GPU, over all the
strips' elements).  Per strip the arithmetic is that of a run on its own, so the results are the
same bit for bit (tests/test_batch.py).

On a CPU a batch saves the per-launch and per-process costs only (docs/performance.md,
"Batched runs"); on a GPU the batch is what fills the device.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from lcetaichi import backend
from lcetaichi.fe.engine import Engine
from lcetaichi.errors import RunError
from lcetaichi.sim.recorder import Recorder
from lcetaichi.sim.runner import LiveOutput, finish_run, prepare_out_dir
from lcetaichi.sim.simulation import Simulation, strip_model
from lcetaichi.sim.stages import StageLoop


def batch_key(scene) -> tuple:
    """What must be equal for two scenes to share an Engine."""
    _, material = strip_model(scene)  # the material as the engine sees it (bulk scaling applied)
    return (scene.strip.length, scene.strip.thickness, scene.mesh.rows, scene.mesh.aspect,
            scene.mesh.float_bits, material, scene.dynamics.mass_scaling,
            scene.dynamics.mass_damping_ratio)


def group_scenes(scenes, size: int) -> list[list[int]]:
    """Indices of `scenes` in batches of at most `size` that can share an Engine (in order)."""
    groups: dict[tuple, list[int]] = {}
    for i, scene in enumerate(scenes):
        groups.setdefault(batch_key(scene), []).append(i)
    out = []
    for members in groups.values():
        out += [members[k:k + size] for k in range(0, len(members), max(1, int(size)))]
    return sorted(out, key=lambda g: g[0])


@dataclass
class _Strip:
    """One scene of a batch and where its run stands."""

    sim: Simulation
    recorder: Recorder
    live: LiveOutput
    out_dir: Path
    loop: StageLoop | None = None
    chunks: object = None  # its stages as a generator (StageLoop.chunks)
    request: tuple | None = None  # (steps, dt) it waits for
    reports: list = field(default_factory=list)
    status: str = "running"
    message: str | None = None
    wall: float = 0.0

    def resume(self) -> None:
        """Run the strip's logic up to its next advance (or its end)."""
        try:
            self.request = next(self.chunks)
        except StopIteration as done:
            self.reports, self.request, self.status = done.value, None, "completed"
        except RunError as err:
            self.request, self.status, self.message = None, "failed", str(err)
        except Exception as err:  # anything else fails this strip, not the batch
            self.request, self.status = None, "failed"
            self.message = f"{type(err).__name__}: {err}"


def run_batch(scenes, out_dirs, arch: str = "cpu", force: bool = False,
              quiet: bool = False) -> list[dict]:
    """Run scenes that share a `batch_key` as one batch; writes each one's results to its
    out_dir as `run_scene` would (no checkpoints) and returns their summaries in order.  A strip
    that fails (a blow-up) gets a summary with status "failed" while the others go on.

    Summary fields added: batch = {"strips", "index", "wall_s" (the whole batch)}; wall_s is
    when this strip's answer was ready, counted from the start of the batch."""
    scenes, out_dirs = list(scenes), [Path(d) for d in out_dirs]
    if len(scenes) != len(out_dirs) or not scenes:
        raise ValueError("run_batch needs one out_dir per scene, and at least one scene")
    keys = {batch_key(s) for s in scenes}
    if len(keys) > 1:
        raise ValueError("these scenes cannot share an Engine (strip, mesh, material or dynamics "
                         "differ): group them with batch.group_scenes")
    for scene, out in zip(scenes, out_dirs):
        prepare_out_dir(out, scene, force)
    wall0 = time.perf_counter()
    first = scenes[0]
    backend.fresh(arch, first.mesh.float_bits)  # as run_scene: kernels from the offline cache
    mesh, material = strip_model(first)
    engine = Engine(mesh, material, mass_scaling=first.dynamics.mass_scaling, strips=len(scenes))
    strips = []
    for b, (scene, out) in enumerate(zip(scenes, out_dirs)):
        sim = Simulation(scene, arch=arch, engine=engine.strip(b))
        recorder = Recorder(sim, scene.output.snapshots)
        loop = StageLoop(sim, recorder)
        live = LiveOutput(out, scene, wall0, solver=loop.solver)
        loop.on_chunk = live
        strip = _Strip(sim, recorder, live, out, loop=loop)
        strip.chunks = loop.chunks()
        strips.append(strip)
    try:
        for strip in strips:
            strip.resume()
        while True:
            waiting = {b: s.request for b, s in enumerate(strips) if s.request is not None}
            if not waiting:
                break
            engine.advance_strips(waiting)
            now = time.perf_counter() - wall0
            for b in waiting:
                strips[b].resume()
                if strips[b].request is None:
                    strips[b].wall = now
    except KeyboardInterrupt:
        for strip in strips:
            if strip.status == "running":
                strip.status, strip.message = "interrupted", "interrupted by the user"
        raise
    finally:
        total = time.perf_counter() - wall0
        summaries = []
        for b, strip in enumerate(strips):
            strip.live.finish(strip.sim, strip.recorder)
            summaries.append(finish_run(
                strip.sim, strip.recorder, strip.live, strip.reports, strip.wall or total,
                strip.status, strip.message, strip.out_dir, quiet,
                extra={"batch": {"strips": len(strips), "index": b, "wall_s": total}},
                solver=strip.loop.solver))
    return summaries
