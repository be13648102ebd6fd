"""Tests run on the CPU backend in float64; a test that needs float32 re-inits and restores."""

import pytest

from lcetaichi import backend


@pytest.fixture(autouse=True, scope="session")
def taichi_cpu():
    backend.ensure("cpu", 64)
    yield


@pytest.fixture
def cpu64():
    """Guarantee CPU float64 for this test (another test may have switched precision)."""
    backend.ensure("cpu", 64)
    yield
