"""One run from a config: compiled simulate, results as a DataFrame and a metrics dict."""
from __future__ import annotations

import functools

import jax
import numpy as np
import pandas as pd

from mmauv_jax.config.loading import Config
from mmauv_jax.sim.rollout import simulate
from mmauv_jax.sim.trace import TRACE_CHANNELS
from mmauv_jax.xla.setup import check_dtype


@functools.lru_cache(maxsize=None)
def simulate_jit(opts):
    """`simulate` compiled for the static options `opts` (cached per options value)."""
    check_dtype(opts)
    return jax.jit(functools.partial(simulate, opts=opts))


def run_single(cfg: Config):
    """Simulate the run described by `cfg`; returns (trace DataFrame, metrics dict; a replay's
    metrics include its errors against the log, `sim.replay.REPLAY_METRICS`)."""
    opts = cfg.options()
    trace, metrics = simulate_jit(opts)(cfg.params())
    trace = jax.device_get(trace)
    df = pd.DataFrame({k: np.asarray(trace[k], dtype=float) for k in TRACE_CHANNELS})
    out = {}
    for k, v in jax.device_get(metrics).items():
        v = np.asarray(v)
        out[k] = bool(v) if v.dtype == bool else float(v)
    if opts.reference == "replay":  # the errors against the log (sim/replay.py)
        from mmauv_jax.config.replay import replay_log
        from mmauv_jax.sim.replay import replay_errors

        errs = replay_errors({c: df[c].to_numpy() for c in df.columns}, replay_log(cfg.replay_file(), opts))
        out.update({k: float(v) for k, v in errs.items()})
    return df, out
