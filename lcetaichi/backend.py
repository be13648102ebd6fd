"""One place that starts Taichi: no `ti.init` at import time anywhere else."""

from __future__ import annotations

import taichi as ti

_state = {"arch": None, "float_bits": None}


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


def real():
    """The Taichi real type in force."""
    return ti.f64 if _state["float_bits"] == 64 else ti.f32


def current_arch() -> str | None:
    return _state["arch"]
