"""Test setup: float64 on (mmauv_jax does it at import), Agg backend, a small CPU footprint."""
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import mmauv_jax  # noqa: E402,F401


@pytest.fixture(autouse=True, scope="session")
def _backend_started():
    """JAX's backend starts with the session: the device count is fixed before any test, so no
    test (or the CLI's request_cpu_devices) changes it for the tests after it."""
    jax.devices()


@pytest.fixture(autouse=True)
def _isolated_jax_config(_backend_started, monkeypatch):
    """No compilation cache in the home folder (the CLI's MMAUV_CACHE_DIR is off unless a test
    sets it), and jax.config as before the test: a test (or the CLI it calls) that changes a
    JAX option has it restored."""
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    before = dict(jax.config.values)
    yield
    for name, value in before.items():
        if jax.config.values.get(name) != value:
            jax.config.update(name, value)
