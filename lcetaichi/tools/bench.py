"""``lcetaichi bench``: element-steps per second of the engine's step, beside the numpy reference.

For every mesh size (rows), precision (float32/64) and CPU thread count the command times the
engine's leapfrog step on a clamped, buckled strip (cis fraction 0.3, mass damping on) and, in
the same process and interleaved with it, the plain-numpy implementation of the same step
(`lcetaichi.fe.reference`).  Taichi fixes precision and thread count at `ti.init`, so every
(float, threads) pair runs in a fresh worker process (``python -m lcetaichi.tools.bench --worker``);
the numpy reference in that worker gets the same thread count (OMP/OpenBLAS/MKL variables).

Timed paths:
  engine     `engine.advance(n, dt)`: on a CPU the serialised single-launch kernel
  parallel   `engine.advance(n, dt, serial=False)`: three parallel launches per step (threads >= 2)
  reference  n numpy steps, `ReferenceStrip.step`
  single     n x `engine.advance(1, dt)`: the same steps, one launch each (launch overhead)
Rates are element-steps per second (elements x steps / wall seconds), medians over the repeats;
process CPU times are kept beside them in the JSON (on a loaded machine they are the steadier
figure for one thread).

  chunk      the runner's whole chunk: the light pass (`LightModel.compute_beer` through the
             deformed strip, 45 mW/cm^2 uniform), `LightModel.isomerize`, `Engine.compute_forces`,
             `engine.advance(n, dt)` and `Engine.chunk_report`, with n the steps of one light-pass
             interval (scene default `light.pass_interval_rad`); its rate counts the steps only,
             so `light_overhead_pct` is what the light pass and the report add to a step.

Nothing here imports Taichi at module level: the CLI imports this module at every start.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lcetaichi.errors import LceError

DEFAULT_ROWS = (4, 8, 16)
DEFAULT_FLOATS = (32, 64)
DEFAULT_THREADS = (1, 2)
LENGTH = 1e-3  # the default strip [m]
THICKNESS = 30e-6
PRESTRAIN = 0.3
CIS = 0.3  # a uniform cis fraction: the nematic term is live (it costs the same at any value)
DT_FACTOR = 0.5  # dt = DT_FACTOR h_min / c, about 0.55 of the measured stability limit
TARGET_S = 0.25  # wall seconds per timed measurement when --steps is not given
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


# ---- command line ----------------------------------------------------------------------------
def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}")
    if not values:
        raise argparse.ArgumentTypeError("expected at least one value")
    return values


def _add_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rows", type=_int_list, default=list(DEFAULT_ROWS), metavar="LIST",
                   help="element rows through the thickness (default: 4,8,16)")
    p.add_argument("--float", dest="float_bits", type=_int_list, default=list(DEFAULT_FLOATS),
                   metavar="LIST", help="precisions, 32 and/or 64 (default: 32,64)")
    p.add_argument("--threads", type=_int_list, default=list(DEFAULT_THREADS), metavar="LIST",
                   help="CPU thread counts (default: 1,2; ignored with --arch gpu)")
    p.add_argument("--arch", choices=("cpu", "gpu"), default="cpu", help="Taichi backend (default: cpu)")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help=f"steps per timed measurement (default: about {TARGET_S:g} s worth, per path)")
    p.add_argument("--repeats", type=int, default=3, metavar="N",
                   help="timed repeats per configuration; the table shows medians (default: 3)")
    p.add_argument("--variant", metavar="PATH",
                   help="also time the Engine of PATH, a scratch copy of lcetaichi/fe/engine.py, "
                        "side by side with the engine")
    p.add_argument("--out", metavar="DIR", help="write DIR/bench.json")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bench", help="engine throughput beside the numpy reference",
        description="Element-steps per second of the engine's step at several mesh sizes, "
                    "precisions and thread counts, each beside the plain-numpy reference of the "
                    "same step, timed in the same process.")
    _add_options(p)
    p.set_defaults(func=_cmd_bench)


def _check(args) -> None:
    if any(r < 1 or r > 64 for r in args.rows):
        raise LceError("--rows: each value must be between 1 and 64")
    if any(b not in (32, 64) for b in args.float_bits):
        raise LceError("--float: use 32 and/or 64")
    if any(t < 1 for t in args.threads):
        raise LceError("--threads: each value must be >= 1")
    if args.steps is not None and args.steps < 1:
        raise LceError("--steps must be >= 1")
    if args.repeats < 1:
        raise LceError("--repeats must be >= 1")
    if args.variant is not None and not Path(args.variant).is_file():
        raise LceError(f"--variant {args.variant}: no such file")


# ---- the parent: one worker per (float, threads), then the table ---------------------------------
def machine_info() -> dict:
    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu_model": model, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "platform": platform.platform()}
    try:
        info["cores_available"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    try:
        from importlib.metadata import version
        info["taichi"] = version("taichi")
    except Exception:  # noqa: BLE001 - informative only
        info["taichi"] = None
    return info


def _load_average():
    try:
        return list(os.getloadavg())
    except OSError:
        return None


def _run_worker(args, bits: int, threads: int | None) -> dict:
    with tempfile.TemporaryDirectory(prefix="lcetaichi-bench-") as tmp:
        result = Path(tmp) / "result.json"
        cmd = [sys.executable, "-m", "lcetaichi.tools.bench", "--worker", "--result", str(result),
               "--rows", ",".join(map(str, args.rows)), "--float", str(bits),
               "--arch", args.arch, "--repeats", str(args.repeats)]
        env = dict(os.environ)
        if threads is not None:
            cmd += ["--threads", str(threads)]
            env.update({k: str(threads) for k in THREAD_VARIABLES})
        if args.steps is not None:
            cmd += ["--steps", str(args.steps)]
        if args.variant is not None:
            cmd += ["--variant", str(Path(args.variant).resolve())]
        # Taichi's compile warnings (float32 casts, loop_config) go to stderr: kept for failures
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if proc.returncode != 0 or not result.exists():
            what = f"the bench worker (float{bits}, threads={threads or '-'}, arch {args.arch})"
            if proc.returncode < 0:
                hint = (": Taichi crashed while looking for a GPU backend; is there a usable GPU?"
                        if args.arch == "gpu" else "")
                raise LceError(f"{what} was killed by signal {-proc.returncode}{hint}")
            sys.stderr.write(proc.stderr[-4000:])
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            raise LceError(f"{what} failed (exit code {proc.returncode}): {last}")
        return json.loads(result.read_text())


def _fmt(value, width: int, spec: str) -> str:
    return f"{value:{width}{spec}}" if value else f"{'-':>{width}s}"


def format_table(results: list[dict], machine: dict, repeats: int) -> str:
    """One line per configuration: rates in million element-steps/s, times in us per step."""
    variant = any(r.get("variant_elem_steps_per_s") for r in results)
    cols = [("rows", 4), ("elems", 6), ("float", 5), ("thr", 3), ("engine", 7), ("us/step", 8),
            ("cpu us", 7), ("par.", 6), ("us/step", 8), ("numpy", 6), ("us/step", 8), ("cpu us", 7),
            ("ratio", 5), ("launch", 6), ("+light", 7), ("w/light", 7), ("compile", 7)]
    if variant:
        cols += [("variant", 7), ("x wall", 6), ("x cpu", 5), ("x par", 5)]
    head = " ".join(f"{name:>{w}s}" for name, w in cols)
    arch = results[0].get("taichi_arch", results[0]["arch"]) if results else "?"
    lines = [f"Engine throughput (Taichi arch {arch}; {machine['cpu_model']}, "
             f"{machine['cores']} cores; median of {repeats} repeats; rates in million "
             f"element-steps/s, wall clock)", head, "-" * len(head)]
    for r in results:
        cells = [f"{r['rows']:4d}", f"{r['elements']:6d}", f"{r['float_bits']:5d}",
                 f"{str(r['threads'] or '-'):>3s}",
                 _fmt(r["engine_elem_steps_per_s"] / 1e6, 7, ".3f"),
                 _fmt(r["engine_us_per_step"], 8, ".0f"), _fmt(r["engine_cpu_us_per_step"], 7, ".0f"),
                 _fmt((r["engine_parallel_elem_steps_per_s"] or 0) / 1e6, 6, ".3f"),
                 _fmt(r["engine_parallel_us_per_step"], 8, ".0f"),
                 _fmt(r["reference_elem_steps_per_s"] / 1e6, 6, ".3f"),
                 _fmt(r["reference_us_per_step"], 8, ".0f"), _fmt(r["reference_cpu_us_per_step"], 7, ".0f"),
                 f"{r['ratio']:5.1f}", f"{r['launch_overhead_pct']:5.0f}%",
                 f"{r['light_overhead_pct']:6.0f}%", _fmt(r["engine_with_light_elem_steps_per_s"] / 1e6, 7, ".3f"),
                 f"{r['first_step_s']:6.1f}s"]
        if variant:
            cells += [_fmt((r.get("variant_elem_steps_per_s") or 0) / 1e6, 7, ".3f"),
                      _fmt(r.get("variant_speedup"), 6, ".2f"), _fmt(r.get("variant_cpu_speedup"), 5, ".2f"),
                      _fmt(r.get("variant_parallel_speedup"), 5, ".2f")]
        lines.append(" ".join(cells))
    lines += [
        "engine = advance(n, dt) (CPU: one serialised launch); par. = advance(n, dt, serial=False) "
        "(3 launches a step, threads >= 2 only);",
        "numpy = lcetaichi.fe.reference; ratio = engine rate / numpy rate; cpu us = process CPU time "
        "per step; launch = advance(1) x n over advance(n);",
        "+light = what the runner's light pass + isomerization + report add per light-pass interval; "
        "w/light = the rate with them (the runner's real chunk);",
        "compile = build + first step (Taichi front end + JIT, offline cache on)"
        + ("; x wall / x cpu / x par = variant speedup (serial wall, serial CPU time, parallel path)"
           if variant else ""),
    ]
    return "\n".join(lines)


def _cmd_bench(args) -> int:
    _check(args)
    threads_list = [None] if args.arch == "gpu" else list(dict.fromkeys(args.threads))
    machine = machine_info()
    machine["load_average_start"] = _load_average()
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    results = []
    for bits in dict.fromkeys(args.float_bits):
        for threads in threads_list:
            print(f"bench: float{bits}, threads={threads or '-'} ...", file=sys.stderr, flush=True)
            worker = _run_worker(args, bits, threads)
            machine.setdefault("taichi_build", worker.get("taichi_build"))
            results.extend(worker["results"])
    results.sort(key=lambda r: (r["rows"], r["float_bits"], r["threads"] or 0))
    machine["load_average_end"] = _load_average()
    table = format_table(results, machine, args.repeats)
    print(table)
    if args.out:
        from lcetaichi.io.output import write_json, write_text
        out = Path(args.out)
        data = {
            "benchmark": "engine throughput (mechanical step)",
            "command": "lcetaichi bench " + " ".join(_argv_of(args)),
            "created": started, "wall_s": time.perf_counter() - t0,
            "machine": machine,
            "settings": {"length_m": LENGTH, "thickness_m": THICKNESS, "aspect": default_aspect(),
                         "boundary": "clamped",
                         "prestrain": PRESTRAIN, "cis_fraction": CIS, "dt_factor_courant": DT_FACTOR,
                         "mass_damping_ratio": 1.0, "repeats": args.repeats, "steps": args.steps,
                         "arch": args.arch, "variant": args.variant,
                         "rate": "elements x steps / wall seconds, median over repeats",
                         "light": "chunk path: light pass + isomerization + report per light-pass interval"},
            "results": results,
        }
        write_json(out / "bench.json", data)
        write_text(out / "bench.txt", table + "\n")
        print(f"bench: wrote {out / 'bench.json'}", file=sys.stderr)
    return 0


def _argv_of(args) -> list[str]:
    argv = ["--rows", ",".join(map(str, args.rows)), "--float", ",".join(map(str, args.float_bits)),
            "--threads", ",".join(map(str, args.threads)), "--arch", args.arch,
            "--repeats", str(args.repeats)]
    if args.steps is not None:
        argv += ["--steps", str(args.steps)]
    if args.variant is not None:
        argv += ["--variant", str(args.variant)]
    if args.out is not None:
        argv += ["--out", str(args.out)]
    return argv


# ---- the worker: one Taichi runtime, every mesh size ---------------------------------------------
def load_variant(path):
    """The Engine class of a scratch copy of engine.py, imported inside the package (so its
    relative imports resolve)."""
    spec = importlib.util.spec_from_file_location("lcetaichi._engine_variant", path)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "lcetaichi"
    spec.loader.exec_module(module)
    return module.Engine


class _Timer:
    """Wall and process CPU seconds of a call, synchronised with the device."""

    def __init__(self, ti):
        self.ti = ti

    def __call__(self, fn) -> tuple[float, float]:
        self.ti.sync()
        w, c = time.perf_counter(), time.process_time()
        fn()
        self.ti.sync()
        return time.perf_counter() - w, time.process_time() - c


def _calibrate(timer, run, target_s: float) -> int:
    """Steps for about target_s wall seconds of run(n)."""
    n = 1
    while True:
        wall, _ = timer(lambda: run(n))
        if wall >= 0.04 or n >= 1 << 20:
            return max(1, int(math.ceil(n * target_s / max(wall, 1e-9))))
        n *= 4


def scene_default(section: str, attr: str) -> float:
    """A scene key's default, e.g. ("mesh", "aspect")."""
    from lcetaichi.scene.schema import SCHEMA
    return float(next(k.default for k in SCHEMA[section] if k.attr == attr))


def default_aspect() -> float:
    """The scene default of mesh.aspect (element length over thickness)."""
    return scene_default("mesh", "aspect")


def _strip(rows: int):
    from lcetaichi.fe.material import MaterialParams, first_bending_frequency
    from lcetaichi.fe.mesh import build_strip_mesh, held_nodes
    from lcetaichi.fe.shapes import buckled_positions

    mat = MaterialParams()
    mesh = build_strip_mesh(LENGTH, THICKNESS, rows, aspect=default_aspect())
    poisson = mat.lame_lambda / (mat.lame_lambda + 2.0 * mat.shear_modulus)
    x0 = buckled_positions(mesh, "clamped", PRESTRAIN, "down", poisson=poisson)
    clamped = np.concatenate(held_nodes(mesh, "clamped"))
    dt = DT_FACTOR * mesh.node_spacing / np.sqrt(mat.dilatational_modulus / mat.density)
    gamma = 2.0 * first_bending_frequency(LENGTH, THICKNESS, mat)  # damping ratio 1 (the default)
    return mesh, mat, x0, clamped, float(dt), float(gamma)


def _engine(engine_cls, mesh, mat, x0, clamped, gamma):
    eng = engine_cls(mesh, mat)
    eng.set_cis(CIS)
    eng.set_positions(x0)
    eng.set_prescribed(clamped)
    eng.set_mass_damping(gamma)
    eng.compute_forces()
    return eng


def _median(samples, k):
    return float(np.median([s[k] for s in samples]))


def _compiled_engines(ti, engine_cls, variant_cls, strip, parallel_distinct: bool):
    """The engine (and the variant's, or None) built and compiled on ``strip`` (the tuple of
    `_strip`), with the seconds of their first steps (build + compile + one step)."""
    mesh, mat, x0, clamped, dt, gamma = strip
    t0 = time.perf_counter()
    eng = _engine(engine_cls, mesh, mat, x0, clamped, gamma)
    eng.advance(1, dt)
    ti.sync()
    first = {"engine": time.perf_counter() - t0, "parallel": None, "variant": None}
    if parallel_distinct:
        t0 = time.perf_counter()
        eng.advance(1, dt, serial=False)
        ti.sync()
        first["parallel"] = time.perf_counter() - t0
    var = None
    if variant_cls is not None:
        t0 = time.perf_counter()
        var = _engine(variant_cls, mesh, mat, x0, clamped, gamma)
        var.advance(1, dt)
        ti.sync()
        first["variant"] = time.perf_counter() - t0
        if parallel_distinct:
            var.advance(1, dt, serial=False)  # compile outside the timed loops
    return eng, var, first


def _reference_run(ref, x0, clamped, dt: float, gamma: float):
    """run(n): n numpy steps carried on from the last call; and the state dict it advances."""
    inv_mass = ref.inverse_mass(clamped)
    state = {"x": x0, "v": np.zeros_like(x0), "f": None}

    def ref_run(n):
        s = state
        s["x"], s["v"], s["f"] = ref.advance(s["x"], s["v"], CIS, n, dt, gamma, inv_mass, s["f"])

    return ref_run, state


def _chunk_run(eng, mesh, mat, dt: float):
    """run(n): the runner's chunks (light pass + isomerization + forces + steps + report) for
    about n steps; and n_chunk, the steps of one light-pass interval."""
    from lcetaichi.fe.material import first_bending_frequency
    from lcetaichi.light.model import LightModel
    pass_rad = scene_default("light", "pass_interval_rad")
    n_chunk = max(32, int(round(pass_rad / (first_bending_frequency(LENGTH, THICKNESS, mat) * dt))))
    light = LightModel(mesh)
    light.set_lab_intervals(None)

    def chunk_run(n):
        for _ in range(max(1, n // n_chunk)):
            eng.mark_good()
            light.compute_beer(eng.node_x, eng.node_cis, 450.0, 4.56e-6)
            light.isomerize(eng.node_cis, 1e-4, 1.0, 164.0)
            eng.compute_forces()
            eng.advance(n_chunk, dt)
            eng.chunk_report()

    return chunk_run, n_chunk


def _step_counts(timer, steps, eng, var, ref_run, dt: float, parallel_distinct: bool) -> dict:
    """Steps per timed measurement of each path: ``steps``, or calibrated to TARGET_S (0 for
    a path not timed)."""
    var_parallel = var is not None and parallel_distinct
    return {
        "engine": steps or _calibrate(timer, lambda n: eng.advance(n, dt), TARGET_S),
        "parallel": steps or (_calibrate(timer, lambda n: eng.advance(n, dt, serial=False), TARGET_S)
                              if parallel_distinct else 0),
        "reference": steps or _calibrate(timer, ref_run, TARGET_S),
        "variant": steps or (_calibrate(timer, lambda n: var.advance(n, dt), TARGET_S) if var else 0),
        "variant_parallel": steps or (_calibrate(timer, lambda n: var.advance(n, dt, serial=False),
                                                 TARGET_S) if var_parallel else 0),
        "empty": 2000,
    }


def _sample_paths(timer, repeats: int, paths) -> dict:
    """Interleaved repeats (every path sees the same machine load): per path the (wall, CPU)
    seconds per step of each repeat.  ``paths``: (key, steps, run(steps)) in timing order."""
    samples = {"engine": [], "parallel": [], "reference": [], "single": [], "variant": [],
               "variant_parallel": [], "empty": [], "chunk": []}
    for _ in range(repeats):
        for key, n, run in paths:
            w, c = timer(lambda: run(n))
            samples[key].append((w / n, c / n))
    return samples


def _timed_paths(eng, var, ref_run, chunk, empty_kernel, counts: dict, dt: float,
                 parallel_distinct: bool) -> list:
    """(sample key, steps, run(steps)) of every timed path, in the order of one repeat."""
    chunk_run, n_chunk, n_chunks_timed = chunk

    def single_run(n):
        for _ in range(n):
            eng.advance(1, dt)

    def empties(n):
        for _ in range(n):
            empty_kernel()

    paths = [("engine", counts["engine"], lambda n: eng.advance(n, dt)),
             ("single", counts["engine"], single_run),
             ("chunk", n_chunks_timed * n_chunk, chunk_run)]
    if parallel_distinct:
        paths.append(("parallel", counts["parallel"], lambda n: eng.advance(n, dt, serial=False)))
    paths.append(("reference", counts["reference"], ref_run))
    if var is not None:
        paths.append(("variant", counts["variant"], lambda n: var.advance(n, dt)))
        if parallel_distinct:
            paths.append(("variant_parallel", counts["variant_parallel"],
                          lambda n: var.advance(n, dt, serial=False)))
    paths.append(("empty", counts["empty"], empties))
    return paths


def bench_rows(ti, rows: int, bits: int, threads, arch: str, steps, repeats: int,
               variant_cls=None) -> dict:
    """One configuration: every timed path on the strip of ``rows`` rows; the row of the JSON."""
    from lcetaichi.fe.engine import Engine
    from lcetaichi.fe.reference import ReferenceStrip

    timer = _Timer(ti)
    strip = _strip(rows)
    mesh, mat, x0, clamped, dt, gamma = strip
    parallel_distinct = arch == "cpu" and (threads or 1) >= 2
    eng, var, first = _compiled_engines(ti, Engine, variant_cls, strip, parallel_distinct)
    ref = ReferenceStrip(mesh, mat, dtype=np.float32 if bits == 32 else np.float64)
    ref_run, state = _reference_run(ref, x0, clamped, dt, gamma)

    @ti.kernel
    def empty_kernel():
        pass

    empty_kernel()
    counts = _step_counts(timer, steps, eng, var, ref_run, dt, parallel_distinct)
    chunk_run, n_chunk = _chunk_run(eng, mesh, mat, dt)
    chunk_run(n_chunk)  # compile
    n_chunks_timed = max(1, (steps or counts["engine"]) // n_chunk)
    paths = _timed_paths(eng, var, ref_run, (chunk_run, n_chunk, n_chunks_timed), empty_kernel,
                         counts, dt, parallel_distinct)
    samples = _sample_paths(timer, repeats, paths)

    status = eng.take_status()
    if status or not np.all(np.isfinite(state["x"])):
        raise RuntimeError(f"the benchmark strip went bad (status {status}) at rows={rows}")
    result = {"rows": rows, "elements": mesh.elem_count, "nodes": mesh.node_count,
              "float_bits": bits, "threads": threads, "arch": arch,
              "engine_path": "serial (one launch)" if arch == "cpu" else "parallel (3 launches a step)",
              "dt_s": dt, "steps_engine": counts["engine"], "steps_parallel": counts["parallel"] or None,
              "steps_reference": counts["reference"], "repeats": repeats}
    result.update(_rates(samples, mesh.elem_count, parallel_distinct, n_chunk, first))
    if var is not None:
        result.update(_variant_rates(samples, mesh.elem_count, parallel_distinct, first, var, ref))
    return result


def _rates(samples: dict, E: int, parallel_distinct: bool, n_chunk: int, first: dict) -> dict:
    """The engine's, the reference's, the launch and light overheads' figures of one row."""
    t_eng, t_ref = _median(samples["engine"], 0), _median(samples["reference"], 0)
    t_single = _median(samples["single"], 0)
    t_par = _median(samples["parallel"], 0) if parallel_distinct else None
    return {
        "engine_elem_steps_per_s": E / t_eng,
        "engine_us_per_step": t_eng * 1e6,
        "engine_cpu_us_per_step": _median(samples["engine"], 1) * 1e6,
        "engine_parallel_elem_steps_per_s": E / t_par if t_par else None,
        "engine_parallel_us_per_step": t_par * 1e6 if t_par else None,
        "engine_parallel_cpu_us_per_step": _median(samples["parallel"], 1) * 1e6 if t_par else None,
        "reference_elem_steps_per_s": E / t_ref,
        "reference_us_per_step": t_ref * 1e6,
        "reference_cpu_us_per_step": _median(samples["reference"], 1) * 1e6,
        "ratio": t_ref / t_eng,
        "parallel_ratio": t_ref / t_par if t_par else None,
        "single_launch_us_per_step": t_single * 1e6,
        "single_launch_cpu_us_per_step": _median(samples["single"], 1) * 1e6,
        "launch_overhead_pct": 100.0 * (t_single - t_eng) / t_eng,
        "launch_overhead_cpu_pct": 100.0 * (_median(samples["single"], 1) - _median(samples["engine"], 1))
                                   / _median(samples["engine"], 1),
        "empty_kernel_launch_us": _median(samples["empty"], 0) * 1e6,
        "chunk_steps": n_chunk,
        "engine_with_light_elem_steps_per_s": E / _median(samples["chunk"], 0),
        "engine_with_light_us_per_step": _median(samples["chunk"], 0) * 1e6,
        "light_overhead_pct": 100.0 * (_median(samples["chunk"], 0) - t_eng) / t_eng,
        "first_step_s": first["engine"],
        "parallel_first_step_s": first["parallel"],
        "samples_s_per_step": {k: [s[0] for s in v] for k, v in samples.items() if v},
    }


def _variant_rates(samples: dict, E: int, parallel_distinct: bool, first: dict, var, ref) -> dict:
    """The variant's figures beside the engine's, and its force difference from the reference."""
    t_eng, t_var = _median(samples["engine"], 0), _median(samples["variant"], 0)
    out = {}
    if parallel_distinct:
        t_par, t_vp = _median(samples["parallel"], 0), _median(samples["variant_parallel"], 0)
        out.update({"variant_parallel_elem_steps_per_s": E / t_vp,
                    "variant_parallel_us_per_step": t_vp * 1e6,
                    "variant_parallel_cpu_us_per_step": _median(samples["variant_parallel"], 1) * 1e6,
                    "variant_parallel_speedup": t_par / t_vp})
    out.update({
        "variant_elem_steps_per_s": E / t_var, "variant_us_per_step": t_var * 1e6,
        "variant_cpu_us_per_step": _median(samples["variant"], 1) * 1e6,
        "variant_speedup": t_eng / t_var, "variant_first_step_s": first["variant"],
        "variant_cpu_speedup": _median(samples["engine"], 1) / _median(samples["variant"], 1),
        "variant_force_difference": float(
            np.abs(var.forces() - ref.forces(var.positions(), CIS, var.velocities())).max()
            / np.abs(ref.forces(var.positions(), CIS, var.velocities())).max()),
    })
    return out


def _worker(args) -> int:
    import taichi as ti

    from lcetaichi import backend

    threads = args.threads[0] if args.arch == "cpu" and args.threads else None
    backend.init(args.arch, args.float_bits[0], threads=threads)
    arch_name = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    variant_cls = load_variant(args.variant) if args.variant else None
    results = []
    for rows in args.rows:
        r = bench_rows(ti, rows, args.float_bits[0], threads, args.arch, args.steps, args.repeats,
                       variant_cls)
        r["taichi_arch"] = arch_name
        results.append(r)
        print(f"rows={rows}: engine {r['engine_elem_steps_per_s']:.3g}, reference "
              f"{r['reference_elem_steps_per_s']:.3g} element-steps/s", file=sys.stderr, flush=True)
    from lcetaichi.io.output import write_json
    write_json(args.result, {"results": results, "taichi_build": ".".join(map(str, ti.__version__))})
    return 0


def main(argv=None) -> int:
    """``python -m lcetaichi.tools.bench``: the command without the lcetaichi CLI (and the worker)."""
    parser = argparse.ArgumentParser(prog="python -m lcetaichi.tools.bench")
    _add_options(parser)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--result", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return _worker(args)
    try:
        return _cmd_bench(args)
    except LceError as e:
        print(f"lcetaichi bench: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
