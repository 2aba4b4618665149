"""Standard manoeuvres (`scenario.reference`): turning circle, zig-zag and a 3-D survey.

* turning_circle: rudder amidships until `scenario.t_manoeuvre`, then a constant yaw-rate
  command r_c = `scenario.turn_rate_deg_s`: the heading PD of the autopilot on the ramp
  psi_c' = r_c, tau_N = -k_p (psi - psi_c) - k_d (r - r_c) (Fossen 2021 eq 16.9 with the ramp as
  reference; the P term on the ramp holds r = r_c in the steady turn against the Munk yaw
  moment, a pure rate loop did not: 0.19 rad/s for 0.087). Why not a fixed rudder angle: this
  hull has no lateral lift, its sway/yaw block is unstable and any open-loop rudder angle ends
  in the same spin (DESIGN choice 23).
* zigzag: the same law with r_c = +-|turn_rate_deg_s|, reversed each time the heading change
  from the execute heading reaches +-`zigzag_heading_deg` (the ramp restarts at the heading of
  the reversal): the 10/10 zig-zag of the IMO standards for ship manoeuvrability
  (MSC.137(76)), yaw-rate commanded for the same reason (open loop, 10 deg of rudder cannot
  stop the turn after the first reversal: it spins); the rudder is bounded by
  vehicle.rudder_max_deg, so a sweep over it shows where the reversal is lost.
* survey: the heading loop (los / ilos) follows `scenario.waypoints`; the depth reference runs
  along each leg from its start point's z to its end point's z (a yo-yo / lawn-mower).

The figures (advance, transfer, tactical diameter, overshoot angles, track error) are taken
from `ManoeuvreOutput` by `sim/metrics.py`. Scalars are () per run.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import Reference, unknown
from mmauv_jax.control import heading
from mmauv_jax.control.saturation import saturate
from mmauv_jax.xla import vmath as vm


class ManoeuvreGains(NamedTuple):
    """Per-run constants of the manoeuvres (computed once, outside the time loop)."""

    t_start: jax.Array  # s: scenario.t_manoeuvre
    turn_rate: jax.Array  # rad/s: commanded yaw rate of the turning circle
    zz_heading: jax.Array  # rad: zig-zag switching heading


class ManoeuvreState(NamedTuple):
    """States of the turning circle / zig-zag, each () per run."""

    x0: jax.Array  # m: north position at the execute (tracks the vehicle before it)
    y0: jax.Array  # m: east
    psi0: jax.Array  # rad: heading at the execute
    psi_c: jax.Array  # rad: the ramp heading command (tracks psi before the execute)
    sign: jax.Array  # -: turn direction of the zig-zag (+1: to starboard)
    n_switch: jax.Array  # -: zig-zag reversals so far


class ManoeuvreOutput(NamedTuple):
    """What the figures need at t_k, each () per run; None where the manoeuvre does not define it."""

    started: jax.Array | None = None  # bool: past the execute
    dpsi: jax.Array | None = None  # rad: heading change since the execute, in the turn direction
    advance: jax.Array | None = None  # m: displacement along the execute heading
    transfer: jax.Array | None = None  # m: displacement across it, to the turn side
    n_switch: jax.Array | None = None  # -: zig-zag rudder reversals so far
    track_error: jax.Array | None = None  # m: survey, 3-D distance from the leg (e_y, z_path - z)


def manoeuvre_gains(params) -> ManoeuvreGains:
    sp = params.scenario
    return ManoeuvreGains(t_start=sp.t_manoeuvre, turn_rate=jnp.deg2rad(sp.turn_rate_deg_s),
                          zz_heading=jnp.deg2rad(sp.zigzag_heading_deg))


def has_state(reference) -> bool:
    return reference in (Reference.TURNING_CIRCLE, Reference.ZIGZAG)


def initial_state(zero) -> ManoeuvreState:
    return ManoeuvreState(zero, zero, zero, zero, zero + 1.0, zero)


def rudder_step(reference, t, x, r, yaw_authority, kp, kd, rudder_max, ms: ManoeuvreState,
                mk: ManoeuvreGains, dt, smooth=False):
    """Rudder angle (rad), next ManoeuvreState and ManoeuvreOutput of the turning circle or the
    zig-zag at t_k; `yaw_authority` N m/rad (heading.yaw_authority), kp N m/rad, kd N m s/rad
    (the heading PID's, heading.heading_gains)."""
    started = t >= mk.t_start
    # the execute point follows the vehicle until t_manoeuvre, then stays
    x0 = jnp.where(started, ms.x0, x.x_n)
    y0 = jnp.where(started, ms.y0, x.y_n)
    psi0 = jnp.where(started, ms.psi0, x.psi)
    dpsi = x.psi - psi0  # psi is not wrapped: a continuous heading change
    if reference == Reference.TURNING_CIRCLE:
        side = jnp.where(mk.turn_rate < 0.0, -1.0, 1.0)
        r_c, sign, n_switch, flip = mk.turn_rate, ms.sign, None, None
    elif reference == Reference.ZIGZAG:
        side = 1.0 + 0.0 * r
        flip = started & (((ms.sign > 0.0) & (dpsi >= mk.zz_heading))
                          | ((ms.sign < 0.0) & (dpsi <= -mk.zz_heading)))
        sign = jnp.where(flip, -ms.sign, ms.sign)
        r_c, n_switch = sign * jnp.abs(mk.turn_rate), ms.n_switch
    else:
        raise unknown("scenario.reference", reference)
    # the ramp starts at the heading of the execute (and of each reversal)
    psi_c = jnp.where(started, ms.psi_c, x.psi)
    if flip is not None:
        psi_c = jnp.where(flip, x.psi, psi_c)
    delta_raw = (-kp * (x.psi - psi_c) - kd * (r - r_c)) / yaw_authority
    delta_r = jnp.where(started, saturate(delta_raw, rudder_max, smooth), 0.0 * r)
    ms_next = ManoeuvreState(x0, y0, psi0, psi_c + jnp.where(started, dt * r_c, 0.0 * r), sign,
                             ms.n_switch if flip is None else ms.n_switch + jnp.where(flip, 1.0, 0.0))
    dx, dy = x.x_n - x0, x.y_n - y0
    s0, c0 = vm.sin_cos(psi0)
    out = ManoeuvreOutput(started=started, dpsi=side * dpsi, advance=dx * c0 + dy * s0,
                          transfer=side * (-dx * s0 + dy * c0), n_switch=n_switch)
    return delta_r, ms_next, out


def leg_depth(x_n, y_n, seg, waypoints):
    """Depth of the survey path at the vehicle's along-track position on the active leg: from the
    leg's start z to its end z, clipped to the leg (m)."""
    along, e_y, _, length = heading.line_errors(x_n, y_n, seg, waypoints)
    z0 = heading.select_by_segment(seg, [p[2] for p in waypoints[:-1]], x_n)
    z1 = heading.select_by_segment(seg, [p[2] for p in waypoints[1:]], x_n)
    return z0 + (z1 - z0) * jnp.clip(along / length, 0.0, 1.0), e_y


def survey_output(z, z_path, e_y) -> ManoeuvreOutput:
    """The survey's 3-D track error sqrt(e_y^2 + (z_path - z)^2), m."""
    return ManoeuvreOutput(track_error=jnp.sqrt(e_y * e_y + (z_path - z) ** 2))
