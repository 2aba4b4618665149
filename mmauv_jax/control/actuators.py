"""Real actuators: moving-mass force limit, dive-plane servo, thruster limits and lag.

Each model is a static switch of `Options` (mma_force_limit, dp_servo, thrust_limit,
thrust_lag): off, its code is not traced and the thesis's program is compiled unchanged. The
limits themselves are `vehicle.*` leaves, so a sweep varies them in one program (inf is a valid
limit of jnp.clip). The rail speed limit acts on the plant state: `model/rail_drive.py`.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.control.saturation import saturate, smooth_saturation, smooth_saturation_range


class ActuatorState(NamedTuple):
    """States of the actuator models, each () per run; None where the model is off."""

    delta: jax.Array | None = None  # rad: dive-plane servo angle at the end of the last step
    thrust: jax.Array | None = None  # N: thruster output of the first-order lag
    delta_rudder: jax.Array | None = None  # rad: rudder servo angle at the end of the last step


class ActuatorLimits(NamedTuple):
    """Per-run constants of the actuator models (`limits`), each () per run."""

    force_max: jax.Array  # N: |tau_p,x| limit
    servo_gain: jax.Array  # -: 1 - exp(-dt / T_delta) (1: no lag)
    servo_step_max: jax.Array  # rad: rate limit times dt
    thrust_min: jax.Array  # N
    thrust_max: jax.Array  # N
    thrust_gain: jax.Array  # -: 1 - exp(-dt / T_thrust) (1: no lag)
    rudder_gain: jax.Array | None = None  # -: 1 - exp(-dt / T_rudder) (1: no lag)
    rudder_step_max: jax.Array | None = None  # rad: rudder rate limit times dt


def limits(vp, dt) -> ActuatorLimits:
    """The constants of `vehicle.*` for step dt; T = 0 gives gain 1 (exp(-inf) = 0)."""
    return ActuatorLimits(
        force_max=vp.mma_force_max,
        servo_gain=first_order_gain(vp.dp_time_constant, dt),
        servo_step_max=jnp.deg2rad(vp.dp_rate_max_deg) * dt,
        thrust_min=vp.thrust_min, thrust_max=vp.thrust_max,
        thrust_gain=first_order_gain(vp.thrust_time_constant, dt),
        rudder_gain=first_order_gain(vp.rudder_time_constant, dt),
        rudder_step_max=jnp.deg2rad(vp.rudder_rate_max_deg) * dt)


def first_order_gain(time_constant, dt):
    """1 - exp(-dt/T): the exact zero-order-hold discretisation of T y' = u - y over dt."""
    return 1.0 - jnp.exp(-dt / time_constant)


def any_on(opts) -> bool:
    """Whether any actuator model is switched on (then `Gains.act` holds `limits`)."""
    return opts.mma_force_limit or opts.dp_servo or opts.thrust_limit or opts.thrust_lag or rudder_servo_on(opts)


def has_state(opts) -> bool:
    """Whether the controller state carries an `ActuatorState` (servo or thruster lag on)."""
    return opts.dp_servo or opts.thrust_lag or rudder_servo_on(opts)


def rudder_servo_on(opts) -> bool:
    """The rudder servo runs where the vehicle has a rudder and its servo switch is on."""
    return opts.rudder and opts.rudder_servo


def next_state(servo_next, thrust_next, opts, rudder_next=None) -> ActuatorState | None:
    return ActuatorState(servo_next, thrust_next, rudder_next) if has_state(opts) else None


def rudder_servo(delta_cmd, state: ActuatorState | None, lim: ActuatorLimits | None, rudder_max, opts):
    """(rudder angle applied over [t_k, t_k + dt), servo angle at t_k+1): the planes' servo model
    (`servo_step`: first-order lag, rate limit, deflection limit) with the rudder's constants;
    off, the command and None."""
    if not rudder_servo_on(opts):
        return delta_cmd, None
    lim_r = lim._replace(servo_gain=lim.rudder_gain, servo_step_max=lim.rudder_step_max)
    nxt = servo_step(state.delta_rudder, delta_cmd, lim_r, rudder_max)
    return nxt, nxt


def servo(delta_cmd, state: ActuatorState | None, lim: ActuatorLimits | None, delta_max, opts):
    """(plane angle applied over [t_k, t_k + dt), servo angle at t_k+1): with the servo on both
    are the servo's angle at t_k+1 after the command of t_k (`servo_step`), so that T = 0 and an
    infinite rate give the command itself (to rounding) and a sweep may include the ideal
    servo; off, the command and None."""
    if not opts.dp_servo:
        return delta_cmd, None
    nxt = servo_step(state.delta, delta_cmd, lim, delta_max, opts.smooth)
    return nxt, nxt


def thruster(thrust_cmd, state: ActuatorState | None, lim: ActuatorLimits | None, opts):
    """(thrust applied over [t_k, t_k + dt), thruster state at t_k+1) from the command: limited
    (`limit_thrust`), then lagged (`thrust_lag_step`) when those models are on."""
    if opts.thrust_limit:
        thrust_cmd = limit_thrust(thrust_cmd, lim, opts.smooth)
    if not opts.thrust_lag:
        return thrust_cmd, None
    nxt = thrust_lag_step(state.thrust, thrust_cmd, lim)  # held over the step, as the servo's
    return nxt, nxt


def initial_state(opts, zero) -> ActuatorState:
    """Servo at 0 rad, thruster at 0 N (batched like `zero`), None for models that are off."""
    return ActuatorState(delta=zero if opts.dp_servo else None,
                         thrust=zero if opts.thrust_lag else None,
                         delta_rudder=zero if rudder_servo_on(opts) else None)


def limit_mass_force(tau_p: tuple, lim: ActuatorLimits, smooth: bool) -> tuple:
    """tau_p with its rail component limited to |tau_p,x| <= force_max (the motor; the y/z
    components are the rail's support, DESIGN.md)."""
    return (saturate(tau_p[0], lim.force_max, smooth),) + tuple(tau_p[1:])


def servo_step(delta, delta_cmd, lim: ActuatorLimits, delta_max, smooth: bool = False):
    """Next servo angle: first-order lag (exact over dt) with the step limited to the rate limit,
    inside the deflection limit, rad. `smooth` (tuning only, DESIGN.md choice 17): the rate
    limit is the smooth saturation of eq 4.39 (order 3) on the step, so a rate-limited servo
    still passes a gradient to its command."""
    move = lim.servo_gain * (delta_cmd - delta)
    if smooth:
        # no outer clip needed: the command is within the deflection limit and the step goes
        # towards it by at most |delta_cmd - delta|, so delta + move stays inside
        return delta + smooth_saturation(move, lim.servo_step_max, order=3)
    move = jnp.clip(move, -lim.servo_step_max, lim.servo_step_max)
    return jnp.clip(delta + move, -delta_max, delta_max)


def limit_thrust(thrust, lim: ActuatorLimits, smooth: bool):
    """The thruster force limited to [thrust_min, thrust_max], N."""
    if smooth:  # the hard clip where a limit is infinite; eq 4.41 between two finite ones
        both = jnp.isfinite(lim.thrust_min) & jnp.isfinite(lim.thrust_max)
        lo = jnp.where(both, lim.thrust_min, 0.0)
        hi = jnp.where(both, lim.thrust_max, 1.0)
        soft = smooth_saturation_range(thrust, lo, hi, order=3)
        return jnp.where(both, soft, jnp.clip(thrust, lim.thrust_min, lim.thrust_max))
    return jnp.clip(thrust, lim.thrust_min, lim.thrust_max)


def thrust_lag_step(thrust_state, thrust_cmd, lim: ActuatorLimits):
    """Next thruster output of the first-order lag, N (between the limits: a convex combination)."""
    return thrust_state + lim.thrust_gain * (thrust_cmd - thrust_state)
