"""CPU devices for the CLI commands: one XLA:CPU device per core, asked for before jax starts.

Splitting a batch over host devices is how the time-step scan uses several cores: XLA's own
threading does not help it (DESIGN.md "Numerics and speed"; figures in benchmarks/RESULTS.md).
`mmauv sweep`, `mmauv report` and `mmauv tune` call `request_cpu_devices` first; library users
choose for themselves
(`mmauv_jax.configure_jax(cpu_devices=n)`, `jax_num_cpu_devices` or XLA_FLAGS). The count is `n`, else
MMAUV_HOST_DEVICES, else one per core. Nothing is changed when XLA_FLAGS already sets the host
device count, or when jax's backend has started (e.g. inside a test process or a notebook): then
the devices that exist are used.
"""
from __future__ import annotations

import os

HOST_FLAG = "--xla_force_host_platform_device_count"
ENV = "MMAUV_HOST_DEVICES"


def wanted_cpu_devices(n: int | None = None) -> int:
    """n, else MMAUV_HOST_DEVICES (a whole number >= 1), else os.cpu_count()."""
    if n is not None:
        return max(1, int(n))
    want = os.environ.get(ENV, "").strip()
    return int(want) if want.isdigit() and int(want) >= 1 else (os.cpu_count() or 1)


def request_cpu_devices(n: int | None = None, start: bool = True) -> int | None:
    """Ask jax for `wanted_cpu_devices(n)` CPU devices; returns how many CPU devices there are.

    `start=False` leaves jax's backend unstarted (returns None): a multi-host sweep joins
    `jax.distributed` first, which must come before the backend starts."""
    import jax

    want = wanted_cpu_devices(n)
    if want > 1 and HOST_FLAG not in os.environ.get("XLA_FLAGS", ""):
        try:
            jax.config.update("jax_num_cpu_devices", want)
        except RuntimeError:  # the backend has started: keep its devices
            pass
    return len(jax.devices("cpu")) if start else None
