"""One place that starts Taichi: no `ti.init` at import time anywhere else."""

from __future__ import annotations

import subprocess
import sys

import taichi as ti

from lcetaichi.errors import LceError

_state = {"arch": None, "float_bits": None}

_GPU_PROBE = ("import taichi as ti; ti.init(arch=ti.gpu, log_level=ti.ERROR); "
              "print(ti.lang.impl.current_cfg().arch.name)")


def gpu_arch() -> str | None:
    """The GPU backend Taichi would use here (cuda, vulkan, metal, ...), or None.  Probed in a
    subprocess: on some machines without a GPU, ti.init(arch=ti.gpu) crashes the process
    instead of falling back."""
    try:
        proc = subprocess.run([sys.executable, "-c", _GPU_PROBE], capture_output=True,
                              text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired):
        return None
    name = proc.stdout.strip().splitlines()[-1] if proc.returncode == 0 and proc.stdout.strip() else ""
    return name if name and name not in ("x64", "arm64") else None


def init(arch: str = "cpu", float_bits: int = 64, threads: int | None = None, **kwargs) -> None:
    """Start (or restart) the Taichi runtime.

    arch: "cpu" or "gpu" (the first GPU backend Taichi finds: CUDA, Vulkan, Metal, OpenGL).
    float_bits: 32 or 64, the precision of every real field and kernel.
    Restarting resets Taichi, which destroys all fields (taichi issue #4468): build engines
    after calling this.
    """
    archs = {"cpu": ti.cpu, "gpu": ti.gpu}
    if arch not in archs:
        raise ValueError(f"unknown arch {arch!r}: use 'cpu' or 'gpu'")
    if float_bits not in (32, 64):
        raise ValueError(f"float_bits must be 32 or 64, got {float_bits}")
    if arch == "gpu" and gpu_arch() is None:
        raise LceError("no GPU backend is available on this machine (Taichi found no CUDA, "
                       "Vulkan, Metal or OpenGL device): run with --arch cpu")
    if _state["arch"] is not None:
        ti.reset()
    options = dict(arch=archs[arch], default_fp=ti.f64 if float_bits == 64 else ti.f32,
                   random_seed=0, log_level=ti.WARN, offline_cache=True)
    if threads is not None and arch == "cpu":
        options["cpu_max_num_threads"] = int(threads)
    options.update(kwargs)
    ti.init(**options)
    _state.update(arch=arch, float_bits=float_bits)


def ensure(arch: str = "cpu", float_bits: int = 64) -> None:
    """Start Taichi unless it already runs with this arch and precision."""
    if _state["arch"] != arch or _state["float_bits"] != float_bits:
        init(arch, float_bits)


def fresh(arch: str = "cpu", float_bits: int = 64) -> None:
    """`ensure`, and restart Taichi if its runtime already holds fields: Taichi's offline cache
    keys a kernel by the ids of the fields it touches, ids only grow within one runtime, so
    every Engine after the first in a runtime compiles all its kernels again (~11 s for a tiny
    run against ~3 s from the cache).  For a process that runs scene after scene (sweep and
    threshold points; the test suite does the same in tests/conftest.py)."""
    from taichi.lang import impl
    if _state["arch"] == arch and _state["float_bits"] == float_bits and not impl.get_runtime().materialized:
        return
    init(arch, float_bits)


def real():
    """The Taichi real type in force."""
    return ti.f64 if _state["float_bits"] == 64 else ti.f32


def current_arch() -> str | None:
    return _state["arch"]
