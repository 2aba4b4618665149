"""The Seaglider dive cycle (`scenario.reference = "glide"`, vehicle.preset = "seaglider"): dive with
the battery forward and the buoyancy engine (VBD) bled, turn at the target depth (apogee), climb
with the battery aft and the VBD pumped, turn at the surface depth into the next dive; the
heading by rolling the battery (the roll reversed in the climb, where the lift is). After
Eriksen et al. (2001) §II-III and the Seaglider's $D_TGT, $D_SURF, $ROLL_DEG parameters.

The actuators: the battery's rail position is the moving mass (plant state r_px, driven by the
mass PD of eq 3.19 to the cycle's position, its speed limited by vehicle.mma_speed_max); the VBD
volume and the battery roll are controller states moved towards their targets at the pump,
bleed and roll-motor rates, applied over the step (zero-order hold) and clipped to their ranges.
Scalars are () per run, (B,) in a batch.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.control import mma
from mmauv_jax.model.dynamics import Controls, Measurement, Plant
from mmauv_jax.model.kinematics import gravity_direction_body
from mmauv_jax.model.state import PlantState


class GlideGains(NamedTuple):
    """Per-run constants of the dive cycle (`glide_gains`), each () per run."""

    z_target: jax.Array  # m: apogee depth
    z_surface: jax.Array  # m: surface depth of the turn into the next dive
    battery_dive: jax.Array  # m: battery position in the dive (> 0 forward)
    battery_climb: jax.Array  # m
    vbd_dive: jax.Array  # cc, inside the VBD range
    vbd_climb: jax.Array  # cc
    vbd_min: jax.Array  # cc
    vbd_max: jax.Array  # cc
    pump_step: jax.Array  # cc per step: pump rate dt
    bleed_step: jax.Array  # cc per step: bleed rate dt
    roll_max: jax.Array  # rad: the battery's roll limit
    roll_step: jax.Array  # rad per step: roll motor rate dt
    roll_gain: jax.Array  # rad of battery roll per rad of heading error
    roll_cmd_max: jax.Array  # rad: largest roll of the heading law
    psi_cmd: jax.Array  # rad: heading command


class GlideState(NamedTuple):
    """The cycle's states, each () per run."""

    climbing: jax.Array  # bool: in the climb (after the apogee, until the surface depth)
    vbd_cc: jax.Array  # cc: the VBD's volume change
    roll: jax.Array  # rad: the battery's roll


def glide_gains(params, dt) -> GlideGains:
    vp, cp, sp = params.vehicle, params.control, params.scenario
    lo, hi = vp.vbd_min_cc, vp.vbd_max_cc
    return GlideGains(
        z_target=sp.glide_depth, z_surface=sp.glide_surface_depth,
        battery_dive=0.01 * cp.battery_dive_cm, battery_climb=0.01 * cp.battery_climb_cm,
        vbd_dive=jnp.clip(cp.vbd_dive_cc, lo, hi), vbd_climb=jnp.clip(cp.vbd_climb_cc, lo, hi),
        vbd_min=lo, vbd_max=hi, pump_step=vp.vbd_pump_rate * dt, bleed_step=vp.vbd_bleed_rate * dt,
        roll_max=jnp.deg2rad(vp.battery_roll_max_deg), roll_step=jnp.deg2rad(vp.battery_roll_rate_deg) * dt,
        roll_gain=cp.glide_roll_gain, roll_cmd_max=jnp.deg2rad(cp.glide_roll_deg),
        psi_cmd=jnp.deg2rad(sp.heading_cmd_deg))


def initial_state(zero) -> GlideState:
    """At rest and neutral: VBD at 0 cc, battery roll 0, in the dive (the first step turns to the
    climb if the run starts at or below the target depth)."""
    return GlideState(zero > 1.0, zero, zero)


def rate_limited(state, target, down_step, up_step):
    """The state moved towards target by at most up_step (increase) or down_step (decrease)."""
    return state + jnp.clip(target - state, -down_step, up_step)


def ssa(a):
    """Smallest signed angle, rad, in [-pi, pi)."""
    return jnp.mod(a + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def glider_controls(r_d, vbd_cc, roll, x: PlantState, m: Measurement, c: Plant, kp_mm, kd_mm) -> Controls:
    """The glider's Controls over a step: the battery driven to rail position r_d (m) by the mass
    PD (eq 3.19), the VBD volume change vbd_cc (cc) and the battery roll (rad) applied as given;
    no thrust, planes or rudder."""
    tau_p = mma.mass_force(jnp.clip(r_d, -c.r_max, c.r_max), x.r_px, m.vel.v_bp[0], kp_mm, kd_mm,
                           c.m_p, c.g, gravity_direction_body(m.att))
    zero = 0.0 * vbd_cc
    return Controls(tau_p, zero, zero, None, None, vbd_cc=vbd_cc, battery_roll=roll)


def glide_step(x: PlantState, gs: GlideState, k: GlideGains):
    """(battery position m, VBD cc, battery roll rad applied over the step, z_ref m, the state at
    t + dt) of the dive cycle at the state x."""
    climbing = jnp.where(gs.climbing, x.z > k.z_surface, x.z >= k.z_target)
    r_d = jnp.where(climbing, k.battery_climb, k.battery_dive)
    vbd_t = jnp.where(climbing, k.vbd_climb, k.vbd_dive)
    e_psi = ssa(k.psi_cmd - x.psi)
    roll_t = jnp.clip(k.roll_gain * e_psi, -k.roll_cmd_max, k.roll_cmd_max)
    roll_t = jnp.clip(jnp.where(climbing, -roll_t, roll_t), -k.roll_max, k.roll_max)
    vbd_next = jnp.clip(rate_limited(gs.vbd_cc, vbd_t, k.bleed_step, k.pump_step), k.vbd_min, k.vbd_max)
    roll_next = rate_limited(gs.roll, roll_t, k.roll_step, k.roll_step)
    z_ref = jnp.where(climbing, k.z_surface, k.z_target)
    return r_d, gs.vbd_cc, gs.roll, z_ref, GlideState(climbing, vbd_next, roll_next)
