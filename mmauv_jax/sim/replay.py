"""Replays compared with their logs: per-channel errors as metrics, and batches of replays.

    files = [replay.read_replay_file(p) for p in paths]         # config/replay.py
    opts = replay.options_for(files, base_opts)                  # t_end: the longest log
    trace, log, metrics = run_replays(files, params, opts)       # trace: channel -> (B, samples)

The errors are over the samples within each log (`ReplayLog.valid`) where the log has the
channel; a heading error is wrapped to [-180, 180) deg. jnp throughout, so a fit can
differentiate them.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config import replay as rpl
from mmauv_jax.sim.trace import TRACE_CHANNELS

# metric -> (trace channel, ReplayLog field, wrapped angle)
REPLAY_METRICS = {
    "rms_replay_depth_m": ("z", "z", False),
    "rms_replay_pitch_deg": ("theta_deg", "theta_deg", False),
    "rms_replay_roll_deg": ("phi_deg", "phi_deg", False),
    "rms_replay_heading_deg": ("psi_deg", "psi_deg", True),
    "rms_replay_zdot": ("zdot", "zdot", False),
}


def replay_errors(trace, log: rpl.ReplayLog) -> dict:
    """RMS of simulated minus logged per channel (`REPLAY_METRICS`), over the valid samples
    where the log is finite (and the run: a diverged run's frozen samples count); NaN where none.
    `trace`: channel -> (..., n_samples + 1); `log` the same shape (one run or a batch)."""
    out = {}
    for name, (chan, field, wrapped) in REPLAY_METRICS.items():
        sim, ref = jnp.asarray(trace[chan]), jnp.asarray(getattr(log, field))
        d = sim - ref
        if wrapped:
            d = jnp.mod(d + 180.0, 360.0) - 180.0
        ok = (jnp.asarray(log.valid) > 0) & jnp.isfinite(d)
        n = jnp.sum(ok, axis=-1)
        s = jnp.sum(jnp.where(ok, d * d, 0.0), axis=-1)
        out[name] = jnp.where(n > 0, jnp.sqrt(s / jnp.maximum(n, 1)), jnp.nan)
    return out


def run_replays(files, params, opts, varying=None):
    """Replay `files` (config.replay.ReplayFile) in one batch with `params` (one run's, or a
    batch with a leading axis of len(files)): (trace: channel -> (B, n_samples + 1) numpy,
    ReplayLog (B, ...), metrics: the run metrics and `REPLAY_METRICS`, each (B,))."""
    from mmauv_jax.sim.rollout import simulate_batch
    from mmauv_jax.sim.trace import trace_dict

    inputs, log = rpl.replay_batch(files, opts, opts.jnp_dtype)
    n = len(files)
    if jnp.ndim(params.scenario.z0) == 0:
        params = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), params)
    params = rpl.with_replay(params, inputs)
    run = jax.jit(lambda p: simulate_batch(p, opts, varying))
    samples, metrics = run(params)
    trace = trace_dict(np.asarray(samples))
    metrics = {k: np.asarray(v) for k, v in metrics.items()}
    metrics.update({k: np.asarray(v) for k, v in replay_errors(trace, log).items()})
    return trace, log, metrics


def trace_as_replay(trace) -> dict:
    """The columns of a replay file from a trace (channel -> array): t, the actuator channels the
    trace has and the logged outputs (a trace.parquet is already one; this selects its columns)."""
    keep = ("t",) + rpl.ACTUATOR_COLUMNS + rpl.LOGGED_COLUMNS
    return {c: np.asarray(trace[c]) for c in keep if c in trace and c in TRACE_CHANNELS}
