"""`host_devices`: how many CPU devices the CLI asks for, and that a started backend is kept."""
import os

import jax

from mmauv_jax.xla.host_devices import ENV, request_cpu_devices, wanted_cpu_devices


def test_wanted_count_from_argument_env_or_cores(monkeypatch):
    monkeypatch.setenv(ENV, "3")
    assert wanted_cpu_devices(2) == 2  # an explicit count wins
    assert wanted_cpu_devices() == 3
    assert wanted_cpu_devices(0) == 1
    for bad in ("0", "two", "-1", ""):
        monkeypatch.setenv(ENV, bad)
        assert wanted_cpu_devices() == (os.cpu_count() or 1), bad
    monkeypatch.delenv(ENV)
    assert wanted_cpu_devices() == (os.cpu_count() or 1)


def test_started_backend_keeps_its_devices():
    have = len(jax.devices("cpu"))  # the test process's backend is running
    assert request_cpu_devices(have + 3) == have
