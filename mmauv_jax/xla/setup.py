"""The one call that configures JAX for the simulator; importing mmauv_jax changes nothing.

    import mmauv_jax as mm
    mm.configure_jax()                  # before the first computation: XLA:CPU options, float64
    mm.configure_jax(cpu_devices=2)     # ... and two CPU devices to shard batches over

The `mmauv` command calls it first (cli/main.py), then each command asks for its CPU devices
(`host_devices.request_cpu_devices`). Without it, everything still runs in float32
(scenario.dtype = "float32") and with XLA's default options (slower: `flags.py`); a float64
run raises `ConfigError` (`check_dtype`) instead of computing in float32.
"""
from __future__ import annotations

import os
import warnings

from mmauv_jax.config.loading import ConfigError
from mmauv_jax.xla import flags, host_devices

X64_MESSAGE = ("scenario.dtype = 'float64' needs JAX's 64-bit mode: call mmauv_jax.configure_jax() "
               "before the first computation, or set scenario.dtype = 'float32'")


def backend_started() -> bool:
    """True once jax has started a backend (the first computation, or `jax.devices()`)."""
    from jax._src import xla_bridge  # no public API for this in jax 0.10

    return xla_bridge.backends_are_initialized()


def configure_jax(x64: bool = True, xla_flags: bool = True, cpu_devices: int | None = None) -> None:
    """Configure this process's JAX for the simulator. Call it before the first computation.

    * `xla_flags`: add the simulator's XLA:CPU options (`flags.BACKEND_OPTIONS`: one compiled
      kernel per while loop, and how LLVM vectorises it) to the XLA_FLAGS environment variable;
      options the user set there are kept, MMAUV_XLA_DEFAULTS=0 leaves XLA_FLAGS alone. XLA
      reads XLA_FLAGS once, when the backend starts: if it has started already, XLA_FLAGS is
      not changed and a RuntimeWarning says so (results are the same, only slower). The options
      apply to every XLA:CPU compile of the process, the user's own JAX code included (they
      only change how loops are compiled, never results).
    * `x64`: turn on JAX's 64-bit mode (`jax_enable_x64`), needed by scenario.dtype = "float64"
      (the default). It may be turned on at any time; it applies to what is traced after it.
    * `cpu_devices`: make that many XLA:CPU devices (`jax_num_cpu_devices`; `os.cpu_count()`
      gives one per core), which starts the backend; nothing is changed when XLA_FLAGS already
      sets --xla_force_host_platform_device_count. If the backend has started with another
      count, it keeps its devices and a RuntimeWarning says so.

    False / None leaves the setting as it is. Calling it again is harmless.
    """
    import jax

    if xla_flags and os.environ.get("MMAUV_XLA_DEFAULTS", "1") != "0":
        old = os.environ.get("XLA_FLAGS", "")
        if flags.with_defaults(old) != old:
            if backend_started():
                warnings.warn("mmauv_jax.configure_jax: JAX's backend has already started, so the "
                              "XLA:CPU options (mmauv_jax.xla.flags) cannot take effect and XLA_FLAGS "
                              "is left unchanged; call configure_jax() before the first computation "
                              "(results are the same, compiled loops slower)",
                              RuntimeWarning, stacklevel=2)
            else:
                flags.set_xla_defaults()
    if x64:
        jax.config.update("jax_enable_x64", True)
    if cpu_devices is not None:
        want, started = host_devices.wanted_cpu_devices(cpu_devices), backend_started()
        have = host_devices.request_cpu_devices(want)
        if started and have != want and host_devices.HOST_FLAG not in os.environ.get("XLA_FLAGS", ""):
            warnings.warn(f"mmauv_jax.configure_jax: cpu_devices = {cpu_devices} but JAX's backend "
                          f"had already started with {have} CPU device(s), which are kept; call "
                          "configure_jax() before the first computation",
                          RuntimeWarning, stacklevel=2)


def check_dtype(opts) -> None:
    """ConfigError when opts.dtype is "float64" and JAX's 64-bit mode is off (JAX would compute
    in float32 without a word). Called by the entry points at trace time: no cost per step."""
    import jax

    if opts.dtype == "float64" and not jax.config.jax_enable_x64:
        raise ConfigError(X64_MESSAGE)
