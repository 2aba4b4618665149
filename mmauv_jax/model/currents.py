"""Ocean current: constant, or scaled by a depth profile (environment.current_profile).

The profile is a static tuple of (depth m, factor) points, depths strictly increasing: the
current at depth z is environment.current_ned times the piecewise-linear interpolation of the
factors, constant beyond the end points (Fossen 2021 s8.3: a current as a function of depth).
Without a profile the current is the constant vector (the program of a constant current).
`gauss_markov_step` varies its speed and direction slowly in time (static switch
Options.current_gm; the state lives in the rollout's carry, `rollout.Carry.env`).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.model import random_streams
from mmauv_jax.xla import vmath as vm


def depth_factor(z, profile):
    """The profile's factor at depth z (m): f_0 + sum_i slope_i (clip(z, z_i, z_i+1) - z_i), a
    branch-free piecewise-linear interpolation over the static points, constant outside them."""
    out = profile[0][1] + 0.0 * z
    for (za, fa), (zb, fb) in zip(profile[:-1], profile[1:]):
        out = out + (fb - fa) / (zb - za) * (jnp.clip(z, za, zb) - za)
    return out


def current_at(current_ned: tuple, z, profile):
    """The current (3 x (), NED, m/s) at depth z: current_ned, scaled by the profile if any."""
    if not profile:
        return current_ned
    s = depth_factor(z, profile)
    return tuple(s * v for v in current_ned)


class CurrentState(NamedTuple):
    """Gauss-Markov deviations of the current from environment.current_ned, each () per run."""

    speed: jax.Array  # m/s: added to the horizontal speed |v_c,n, v_c,e|
    direction: jax.Array  # rad: added to the direction the current flows towards


def initial_state(zero) -> CurrentState:
    """No deviation at t = 0: the run starts in the configured current."""
    return CurrentState(zero, zero)


def _normals(seed, k, dtype, scales):
    """Two standard normals of step k per run (shaped like `seed`), from the current's own stream
    (`random_streams.CURRENT`): independent of the sensors' streams; one whose sigma (`scales`)
    is 0 in every run is not drawn (0)."""
    return random_streams.normals(seed, k, 2, random_streams.CURRENT, dtype, scales)


def gauss_markov_step(ep, seed, s: CurrentState, k, dt, current_ned: tuple, dtype):
    """(current at step k, 3 x () NED m/s; CurrentState at k + 1). Speed and direction of the
    horizontal current are first-order Gauss-Markov processes (Fossen 2021 ch. 10, ocean
    currents; exact over dt: x_k+1 = exp(-dt/T) x_k + sigma sqrt(1 - exp(-2 dt/T)) w_k, stationary
    sigma `environment.current_speed_sigma` / `current_dir_sigma_deg`, correlation time
    `current_time_constant`); the vertical component stays as configured."""
    vn, ve, vd = current_ned
    speed0, dir0 = jnp.sqrt(vn * vn + ve * ve), vm.atan2(ve, vn)

    def polar(d_speed, d_dir):  # the current at the configured speed and direction plus deviations
        sb, cb = vm.sin_cos(dir0 + d_dir)
        return (speed0 + d_speed) * cb, (speed0 + d_speed) * sb

    # At sigma 0 in every run the deviations stay 0: the current is that of zero deviations, a
    # function of the parameters only, which XLA computes once outside the time loop.
    varies = jnp.any(ep.current_speed_sigma != 0) | jnp.any(ep.current_dir_sigma_deg != 0)
    still = polar(jnp.zeros_like(s.speed), jnp.zeros_like(s.direction))
    cur = jax.lax.cond(varies, lambda: polar(s.speed, s.direction), lambda: still) + (vd,)
    phi = jnp.exp(-dt / ep.current_time_constant)
    gain = jnp.sqrt(1.0 - phi * phi)
    w_s, w_d = _normals(seed, k, dtype, (ep.current_speed_sigma, ep.current_dir_sigma_deg))
    nxt = CurrentState(phi * s.speed + gain * ep.current_speed_sigma * w_s,
                       phi * s.direction + gain * jnp.deg2rad(ep.current_dir_sigma_deg) * w_d)
    return cur, nxt
