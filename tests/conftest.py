"""Tests run on the CPU backend in float64; a test that needs float32 re-inits and restores.

Every test that follows one that ran Taichi starts on a fresh runtime (`ti.reset` + `ti.init`,
~0.3 s).  Taichi's offline cache keys a kernel by the SNode ids of the fields it touches, and
those ids only grow within one runtime: without the reset every Engine built late in the
suite got never-seen ids and compiled all its kernels from scratch (~11 s for a tiny run,
against ~3 s from the cache).  After a reset a test's fields get the same ids on every run
(and the same as any earlier test that built the same thing first), so they hit the cache."""

import pytest
from taichi.lang import impl

from lcetaichi import backend


@pytest.fixture(autouse=True, scope="session")
def taichi_cpu():
    backend.ensure("cpu", 64)
    yield


@pytest.fixture(autouse=True)
def fresh_taichi(request, taichi_cpu):
    """Restart Taichi (CPU, float64) before the test if the last one materialised any field.
    A test marked `shared_taichi` keeps the runtime: its module shares Taichi fields between
    tests (a module-scoped Engine, which starts its own runtime with backend.init)."""
    if request.node.get_closest_marker("shared_taichi") is not None:
        yield
        return
    if backend.current_arch() is None or impl.get_runtime().materialized:
        backend.init("cpu", 64)
    yield


@pytest.fixture
def cpu64():
    """Guarantee CPU float64 for this test (another test may have switched precision)."""
    backend.ensure("cpu", 64)
    yield
