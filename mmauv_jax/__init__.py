"""mmauv_jax: a JAX-vectorised batch simulator for AUVs with moving-mass actuation (MMA) and
stern dive-planes, after Løvdal (NTNU 2021) and Fossen's Handbook (2021) s9.9.

The library is pure functions of ONE run; batching over parameter sets happens in one place,
`batch.py` (through `rollout.simulate_batch`, equal to `jax.vmap(simulate)` to rounding), used by the sweeps.

    import mmauv_jax as mm
    params, opts = mm.default_params(), mm.default_options()
    trace, metrics = mm.simulate(params, opts)         # jittable, opts static
    df = mm.run_single(mm.load_config(None, ["control.u_ref=2"]))  # DataFrames
"""
from __future__ import annotations

__version__ = "0.1.0"

import jax as _jax

# Physics is checked in float64; float32 is an option per run (scenario.dtype).
_jax.config.update("jax_enable_x64", True)

from mmauv_jax.config.loading import Config, ConfigError, config_from_dict, load_config  # noqa: E402
from mmauv_jax.config.options import Options, default_options  # noqa: E402
from mmauv_jax.config.params import Params, default_params, replace  # noqa: E402
from mmauv_jax.sim.rollout import METRICS, TRACE_CHANNELS, simulate  # noqa: E402
from mmauv_jax.sim.single import run_single, simulate_jit  # noqa: E402

__all__ = [
    "Config", "ConfigError", "METRICS", "Options", "Params", "TRACE_CHANNELS",
    "config_from_dict", "default_options", "default_params", "load_config", "replace",
    "run_single", "simulate", "simulate_jit",
]


def __getattr__(name):
    # Lazily exposed so that importing the package stays light.
    if name == "load_sweep":
        from mmauv_jax.sweep.run import load_sweep

        return load_sweep
    if name == "run_sweep":
        from mmauv_jax.sweep.run import run_sweep

        return run_sweep
    raise AttributeError(name)
