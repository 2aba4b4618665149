"""Sensor models (issue 18): what the controllers read of depth, pitch, pitch rate and surge speed.

measured = true + bias + Gauss-Markov drift + white noise, sampled at the controller rate (every
step dt); the plant stays true. The noise of step k is drawn from jax.random with the key
fold_in(key(sensors.seed), k): the same seed gives the same bits, alone or in any batch, and runs
with different seeds get independent streams (runs of a batch that share a seed share the noise:
common random numbers). Static switch `Options.sensor_noise`: off, nothing here is traced.

First-order Gauss-Markov drift (Fossen 2021 s13.1, eq 13.9 discretised exactly over dt):
b_k+1 = exp(-dt/T_c) b_k + sigma_b sqrt(1 - exp(-2 dt/T_c)) w_k, w_k ~ N(0, 1); stationary
sigma sigma_b, autocorrelation exp(-|tau|/T_c).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

N_DRAWS = 6  # per step: white noise of depth, pitch, q, u; drift drives of depth and pitch


class SensorState(NamedTuple):
    """Gauss-Markov drift of the depth and pitch sensors, each () per run."""

    drift_z: jax.Array  # m
    drift_theta: jax.Array  # rad


class Measured(NamedTuple):
    """The sensor readings the controllers use, each () per run."""

    z: jax.Array  # m, depth
    theta: jax.Array  # rad, pitch
    q: jax.Array  # rad/s, pitch rate
    u: jax.Array  # m/s, surge speed


def initial_state(zero) -> SensorState:
    """Drift 0 at t = 0 (the sensor is calibrated at the start of the run)."""
    return SensorState(zero, zero)


def standard_normals(seed, k, dtype):
    """N_DRAWS standard normals of step k for each run: a tuple of arrays shaped like `seed`.

    seed is () per run ((B,) in a batch: every op of the step is elementwise, so the draw is a
    vmap over the flattened runs); k is the step index (an integer, the same for the batch)."""
    shape = jnp.shape(seed)
    flat = jnp.ravel(seed).astype(jnp.uint32)

    def one(s):
        key = jax.random.fold_in(jax.random.key(s), k)
        return jax.random.normal(key, (N_DRAWS,), dtype)

    draws = jax.vmap(one)(flat)
    return tuple(draws[:, j].reshape(shape) for j in range(N_DRAWS))


def measure(sp, s: SensorState, k, dt, z, theta, q, u, dtype):
    """(Measured, SensorState at k + 1) from the true values at step k and the `sensors` params."""
    w = standard_normals(sp.seed, k, dtype)
    deg = jnp.pi / 180.0
    phi = jnp.exp(-dt / sp.drift_time_constant)
    gain = jnp.sqrt(1.0 - phi * phi)
    meas = Measured(
        z=z + sp.depth_bias + s.drift_z + sp.depth_sigma * w[0],
        theta=theta + deg * (sp.pitch_bias_deg + sp.pitch_sigma_deg * w[1]) + s.drift_theta,
        q=q + deg * sp.q_sigma_deg * w[2],
        u=u + sp.u_sigma * w[3])
    nxt = SensorState(
        drift_z=phi * s.drift_z + gain * sp.depth_drift_sigma * w[4],
        drift_theta=phi * s.drift_theta + gain * deg * sp.pitch_drift_sigma_deg * w[5])
    return meas, nxt
