"""Test setup: the CLI's JAX configuration (XLA:CPU options, float64) before any computation,
Agg backend, a small CPU footprint."""
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

import mmauv_jax  # noqa: E402

mmauv_jax.configure_jax()  # importing changes nothing; this sets what the CLI sets


@pytest.fixture(autouse=True, scope="session")
def _isolated_session():
    """JAX's backend starts with the session (the device count is fixed before any test, so no
    test, nor the CLI's request_cpu_devices, changes it for the tests after it), and the CLI
    keeps no compilation cache (MMAUV_CACHE_DIR=off: none in the home folder, jax.config left
    alone) unless a test sets one."""
    jax.devices()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MMAUV_CACHE_DIR", "off")
        mp.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
        yield


@pytest.fixture(autouse=True)
def _isolated_jax_config(_isolated_session):
    """jax.config as before the test: a JAX option a test (or the CLI it calls) changes is
    restored."""
    before = dict(jax.config.values)
    yield
    for name, value in before.items():
        if jax.config.values.get(name) != value:
            jax.config.update(name, value)
