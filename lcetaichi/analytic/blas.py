"""Single-threaded BLAS for the beam model's many small dense solves.

The discrete model factorises hundreds of ~100-300 square matrices per second.  Multi-threaded
OpenBLAS is slower than one thread at that size, and on a loaded machine its spinning threads
make it 30-100x slower (measured: N = 80 equilibrium 8 ms single-threaded, 0.2-0.5 s with two
threads on a busy two-core box).  ``blas_threads(1)`` sets the thread count of every OpenBLAS
that numpy/scipy have loaded, through its documented ``*_set_num_threads`` entry point, and
restores it afterwards.  Where that is not possible (no OpenBLAS, not Linux) it does nothing.
"""

from __future__ import annotations

import ctypes
from contextlib import contextmanager
from typing import Iterator

__all__ = ["blas_threads"]


def _openblas_handles() -> list[tuple[ctypes.CDLL, str, str]]:
    try:
        with open("/proc/self/maps") as maps:
            paths = {ln.split()[-1] for ln in maps if "openblas" in ln.lower() and ".so" in ln}
    except OSError:
        return []
    found = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for setter, getter in (("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
                               ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
                               ("openblas_set_num_threads", "openblas_get_num_threads")):
            if hasattr(lib, setter) and hasattr(lib, getter):
                found.append((lib, setter, getter))
                break
    return found


@contextmanager
def blas_threads(count: int = 1) -> Iterator[None]:
    """Run the block with ``count`` OpenBLAS threads (best effort; restored on exit)."""
    saved = []
    try:
        for lib, setter, getter in _openblas_handles():
            get = getattr(lib, getter)
            get.restype = ctypes.c_int
            saved.append((getattr(lib, setter), int(get())))
            getattr(lib, setter)(ctypes.c_int(count))
    except Exception:  # noqa: BLE001 - a speed hint must never break a computation
        pass
    try:
        yield
    finally:
        for set_, old in saved:
            try:
                set_(ctypes.c_int(old))
            except Exception:  # noqa: BLE001
                pass
