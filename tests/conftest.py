"""Test setup: the CLI's JAX configuration (XLA:CPU options, float64) before any computation,
Agg backend, a small CPU footprint, and one persistent compilation cache for the test run.

The cache: the same programs compile again and again across tests, across the pytest-xdist
workers and in the CLI subprocesses the tests start; JAX's persistent compilation cache in a
temporary folder of this test run (made by the first process, inherited by the xdist workers and
the subprocesses through JAX_COMPILATION_CACHE_DIR, removed at the end) compiles each once. A
program loaded from the cache is the same executable as a fresh compile. MMAUV_TEST_XLA_CACHE=DIR
keeps the cache in DIR (not removed: a warm start for the next run); =off runs without one."""
import atexit
import os
import shutil
import tempfile

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

# compiles shorter than this are not worth a cache file (reading one costs ~ms)
CACHE_MIN_COMPILE_S = "0.2"
_cache = os.environ.get("MMAUV_TEST_XLA_CACHE", "")
if not _cache:  # the first process of this run (xdist controller, or the only one)
    _cache = tempfile.mkdtemp(prefix="mmauv-tests-xla-")
    os.environ["MMAUV_TEST_XLA_CACHE"] = _cache  # the xdist workers started later use it too
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)
if _cache.lower() == "off":
    os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
else:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache  # read by jax at import, here and in subprocesses
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = CACHE_MIN_COMPILE_S

import jax  # noqa: E402

import mmauv_jax  # noqa: E402

mmauv_jax.configure_jax()  # importing changes nothing; this sets what the CLI sets

# The slowest modules (most of a minute or more on 2 cores each), run first: with
# `-n 2 --dist worksteal` each xdist worker then ends on short tests, so neither waits long for
# the other. Only the order changes; the rest follow in their usual order. The first xdist
# worker takes the front of the list: modules that read the same quick study runs
# (tests/studies/conftest.py) follow each other, so that one process runs each study once.
SLOW_FIRST = (
    "studies/test_every_study_quick.py", "studies/test_remus_studies.py", "studies/test_report.py",
    "docs/test_doc_examples.py", "fit/test_fit_recovery.py",
    "fit/test_fit_objective.py", "sim/test_checkpointed.py", "tune/test_tune_actuators.py",
    "sim/test_batch_lanes.py", "tune/test_tune.py", "design/test_design.py", "docs/test_fit_doc.py",
    "studies/test_failsafe_stability.py", "cli/test_cli_trust.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}

    def key(item):
        path = item.nodeid.split("::", 1)[0].removeprefix("tests/")
        return rank.get(path, len(SLOW_FIRST))

    items.sort(key=key)  # stable: each module's tests stay together and in order


@pytest.fixture(autouse=True, scope="session")
def _isolated_session():
    """JAX's backend starts with the session (the device count is fixed before any test, so no
    test, nor the CLI's request_cpu_devices, changes it for the tests after it), and the CLI
    keeps no compilation cache of its own (MMAUV_CACHE_DIR=off: none in the home folder; the
    test run's cache, JAX_COMPILATION_CACHE_DIR, is the one it uses) unless a test sets one."""
    jax.devices()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MMAUV_CACHE_DIR", "off")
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
