"""Sensor models: what the controllers read of depth, pitch, pitch rate and surge speed.

measured = true + bias + Gauss-Markov drift + white noise, sampled at the controller rate (every
step dt); the plant stays true. The noise of step k is drawn from jax.random with the key
fold_in(key(sensors.seed), k) (model/random_streams.py, where every stream's key is written): the same seed gives the same bits, alone or in any batch, and runs
with different seeds get independent streams (runs of a batch that share a seed share the noise:
common random numbers). Static switch `Options.sensor_noise`: off, nothing here is traced.

First-order Gauss-Markov drift (Fossen 2021 s13.1, eq 13.9 discretised exactly over dt):
b_k+1 = exp(-dt/T_c) b_k + sigma_b sqrt(1 - exp(-2 dt/T_c)) w_k, w_k ~ N(0, 1); stationary
sigma sigma_b, autocorrelation exp(-|tau|/T_c). The pitch-rate and surge-speed sensors have the
same bias model (the standard IMU / DVL bias drift), static switch `Options.imu_drift`: on, the
state carries their drifts and their drives are drawn from a key of their own,
fold_in(step key, random_streams.IMU_DRIFT), so the draws of the other sensors (and the results of runs without it) stay bit for bit.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.model import random_streams

N_DRAWS = 6  # per step: white noise of depth, pitch, q, u; drift drives of depth and pitch


class SensorState(NamedTuple):
    """Gauss-Markov drift of the depth and pitch (and with `Options.imu_drift` the pitch-rate and
    surge-speed) sensors, each () per run; None where off."""

    drift_z: jax.Array  # m
    drift_theta: jax.Array  # rad
    drift_q: jax.Array | None = None  # rad/s
    drift_u: jax.Array | None = None  # m/s


class Measured(NamedTuple):
    """The sensor readings the controllers use, each () per run."""

    z: jax.Array  # m, depth
    theta: jax.Array  # rad, pitch
    q: jax.Array  # rad/s, pitch rate
    u: jax.Array  # m/s, surge speed


def initial_state(zero, imu_drift: bool = False) -> SensorState:
    """Drift 0 at t = 0 (the sensor is calibrated at the start of the run)."""
    return SensorState(zero, zero, zero, zero) if imu_drift else SensorState(zero, zero)


def standard_normals(seed, k, dtype, scales=None):
    """N_DRAWS standard normals of step k for each run (a tuple of arrays shaped like `seed`),
    from the sensors' stream (`random_streams.SENSORS`: the step key itself); with `scales`
    (their sigmas) a draw whose sigma is 0 in every run is not drawn (0)."""
    return random_streams.normals(seed, k, N_DRAWS, random_streams.SENSORS, dtype, scales)


def imu_drift_normals(seed, k, dtype, scales=None):
    """The 2 standard normals that drive the pitch-rate and surge-speed drifts at step k, from
    their own stream (`random_streams.IMU_DRIFT`): independent of `standard_normals` and of the
    current's stream (`random_streams.CURRENT`); `scales` as in `standard_normals`."""
    return random_streams.normals(seed, k, 2, random_streams.IMU_DRIFT, dtype, scales)


def measure(sp, s: SensorState, k, dt, z, theta, q, u, dtype):
    """(Measured, SensorState at k + 1) from the true values at step k and the `sensors` params;
    the pitch-rate and surge-speed drifts where `s` carries them (Options.imu_drift)."""
    w = standard_normals(sp.seed, k, dtype, (sp.depth_sigma, sp.pitch_sigma_deg, sp.q_sigma_deg,
                                             sp.u_sigma, sp.depth_drift_sigma, sp.pitch_drift_sigma_deg))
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
    if s.drift_q is not None:  # Fossen 2021 eq 13.9 (exact over dt), as the depth and pitch drifts
        w_q, w_u = imu_drift_normals(sp.seed, k, dtype, (sp.q_drift_sigma_deg, sp.u_drift_sigma))
        meas = meas._replace(q=meas.q + s.drift_q, u=meas.u + s.drift_u)
        nxt = nxt._replace(drift_q=phi * s.drift_q + gain * deg * sp.q_drift_sigma_deg * w_q,
                           drift_u=phi * s.drift_u + gain * sp.u_drift_sigma * w_u)
    return meas, nxt
