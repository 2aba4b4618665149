"""REMUS 100 actuators and PVS's step inputs: rudder, stern planes and propeller rpm, each a
first-order lag integrated by forward Euler from its amplitude-saturated state, as
PythonVehicleSimulator's remus100.dynamics does (the state may overshoot the limit by one step;
the plant sees the clipped value).

Signs here are PVS's (delta_r > 0 nose to starboard, delta_s > 0 tail up); the plant's
`Controls` use the thesis's (delta > 0 tail down, delta_rudder > 0 tail to starboard): both negated.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import Reference
from mmauv_jax.model.dynamics import Controls

_DEG = jnp.pi / 180.0


class RemusActState(NamedTuple):
    """The actuator states (PVS's u_actual), each () per run."""

    delta_r: jax.Array  # rad, rudder (> 0: nose to starboard)
    delta_s: jax.Array  # rad, stern planes (> 0: tail up)
    n: jax.Array  # rpm, propeller


def initial_state(zero) -> RemusActState:
    return RemusActState(zero, zero, zero)


def step_input(t, rpm):
    """PVS's stepInput: rudder 5 deg until t = 100 s, stern planes -5 deg until 50 s, rpm (rad, rpm)."""
    zero = 0.0 * t
    return (jnp.where(t > 100.0, zero, 5.0 * _DEG), jnp.where(t > 50.0, zero, -5.0 * _DEG), rpm + zero)


def lag(state, command, limit, time_constant, dt):
    """(applied, next): applied = clip(state, +-limit); next = applied + dt (command - applied) / T."""
    applied = jnp.clip(state, -limit, limit)
    return applied, applied + dt * (command - applied) / time_constant


def remus_controls(t, u: Controls, act: RemusActState, params, delta_max, rudder_max, opts):
    """The Controls the REMUS plant sees over [t, t + dt) and the actuator states at t + dt.

    Commands: PVS's step inputs (scenario.reference = step_input), otherwise the thesis laws'
    plane and rudder angles (u.delta, u.delta_rudder) with control.rpm."""
    vp, cp = params.vehicle, params.control
    if opts.reference == Reference.STEP_INPUT:
        cmd_r, cmd_s, cmd_n = step_input(t, cp.rpm)
    else:
        cmd_r, cmd_s, cmd_n = -u.delta_rudder, -u.delta, cp.rpm + 0.0 * t
    dr, dr_next = lag(act.delta_r, cmd_r, rudder_max, vp.fin_time_constant, opts.dt)
    ds, ds_next = lag(act.delta_s, cmd_s, delta_max, vp.fin_time_constant, opts.dt)
    n, n_next = lag(act.n, cmd_n, vp.rpm_max, vp.rpm_time_constant, opts.dt)
    u = u._replace(thrust=0.0 * t, delta=-ds, delta_rudder=-dr, rpm=n)
    return u, RemusActState(dr_next, ds_next, n_next)
