"""The decimated trace: one `Sample` of named channels per output time, made from what the step saw.

The channel names are the columns of traces.parquet (`TRACE_CHANNELS = Sample._fields`, in
order); their units are in the names or in `Sample`. A channel is () for one run and (B,) in a
batch; the batch stacks them as ONE (B, len(TRACE_CHANNELS), n_samples + 1) array
(`rollout.simulate_batch`), which `trace_dict` names.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.control import diveplane
from mmauv_jax.control.controller import ControllerState, ControlOutput
from mmauv_jax.model.dynamics import Controls, Measurement, Plant
from mmauv_jax.model.state import PlantState

RAD2DEG = 180.0 / jnp.pi


class Observation(NamedTuple):
    """What the step saw at its pre-step time t: state, measurement, controller state, output."""

    t: jax.Array  # () s, the same for every run of a batch
    x: PlantState
    m: Measurement
    cs: ControllerState
    out: ControlOutput
    u: Controls


class Sample(NamedTuple):
    """The trace channels at one time, each () per run."""

    t: jax.Array  # s
    x_n: jax.Array  # m, north
    y_n: jax.Array  # m, east
    z: jax.Array  # m, depth
    z_ref: jax.Array  # m, raw depth reference
    z_d: jax.Array  # m, reference-model output
    e_z: jax.Array  # m, z_d - z
    zdot: jax.Array  # m/s, NED down velocity
    theta_deg: jax.Array  # deg, pitch
    theta_d_deg: jax.Array  # deg, pitch demand
    theta_max_deg: jax.Array  # deg, pitch limit of eq 3.34
    phi_deg: jax.Array  # deg, roll
    psi_deg: jax.Array  # deg, yaw
    u: jax.Array  # m/s, surge
    v: jax.Array  # m/s, sway
    w: jax.Array  # m/s, heave
    p: jax.Array  # rad/s, roll rate
    q: jax.Array  # rad/s, pitch rate
    r: jax.Array  # rad/s, yaw rate
    U_r: jax.Array  # m/s, speed relative to the water
    r_px: jax.Array  # m, mass position on the rail
    v_px: jax.Array  # m/s, mass velocity along the rail
    r_d: jax.Array  # m, mass position reference
    delta_dp_deg: jax.Array  # deg, dive-plane angle
    thrust_N: jax.Array  # N
    dp_drag_N: jax.Array  # N, dive-plane drag
    z_int: jax.Array  # depth integrator (control/depth.py)
    delta_rudder_deg: jax.Array  # deg, rudder angle (> 0: tail to starboard; 0 without rudder)
    psi_d_deg: jax.Array  # deg, heading demand of control.heading_law (0 without one)
    e_y: jax.Array  # m, cross-track error of los / ilos (> 0: right of the line; 0 otherwise)
    tau_p_N: jax.Array  # N, moving-mass motor force along the rail, tau_p,x
    z_meas: jax.Array  # m, depth the controllers read (control/sensors.py; = z with ideal sensors)
    phi_theta_deg: jax.Array  # deg, phase phi_theta of eq 3.24 (Fig 5.17)
    rpm: jax.Array  # rpm, REMUS propeller state (0 for the thesis vehicle)
    # the Seaglider's actuators (0 for the other vehicles, whose mass position is r_px)
    vbd_cc: jax.Array  # cc, buoyancy engine volume change applied (> 0: more buoyant)
    battery_x_cm: jax.Array  # cm, battery position on the rail (> 0 forward: nose down), 100 r_px
    battery_roll_deg: jax.Array  # deg, battery roll applied (> 0: its CG to starboard)


TRACE_CHANNELS = Sample._fields


def _zdot(m: Measurement):
    """Down velocity, the z row of eta' = J nu (eq 2.36)."""
    a, nu1 = m.att, m.vel.nu1
    return -a.sth * nu1[0] + a.cth * a.sphi * nu1[1] + a.cth * a.cphi * nu1[2]


def sample(obs: Observation, c: Plant) -> Sample:
    """The trace channels of one observation; `c` (the plant constants) for phi_theta."""
    t, x, m, cs, out, u = obs
    zdot = _zdot(m)
    nu1, nu2 = m.vel.nu1, m.vel.nu2
    s = Sample(
        t=t, x_n=x.x_n, y_n=x.y_n, z=x.z, z_ref=out.z_ref, z_d=out.z_d, e_z=out.e_z, zdot=zdot,
        theta_deg=x.theta * RAD2DEG, theta_d_deg=out.theta_d * RAD2DEG,
        theta_max_deg=out.theta_max * RAD2DEG, phi_deg=x.phi * RAD2DEG, psi_deg=x.psi * RAD2DEG,
        u=nu1[0], v=nu1[1], w=nu1[2], p=nu2[0], q=nu2[1], r=nu2[2], U_r=jnp.sqrt(m.flow.U2),
        r_px=x.r_px, v_px=m.vel.v_bp[0], r_d=out.r_d, delta_dp_deg=u.delta * RAD2DEG,
        thrust_N=u.thrust, dp_drag_N=out.q_dp * u.delta**2, z_int=cs.z_int,
        # Python zeros without rudder or heading law: constants, no work in the step
        delta_rudder_deg=0.0 if u.delta_rudder is None else u.delta_rudder * RAD2DEG,
        psi_d_deg=0.0 if out.heading is None else out.heading.psi_d * RAD2DEG,
        e_y=0.0 if out.heading is None else out.heading.e_y,
        tau_p_N=u.tau_p[0], z_meas=x.z if out.z_meas is None else out.z_meas,
        # here, not in the controller: an atan2 per sample instead of per step
        phi_theta_deg=diveplane.phase(x.r_px, c.m_v, c.m_p, c.r_bg[2]) * RAD2DEG,
        rpm=0.0 if cs.remus is None else cs.remus.n,
        vbd_cc=0.0 if u.vbd_cc is None else u.vbd_cc,
        battery_x_cm=0.0 if u.vbd_cc is None else 100.0 * x.r_px,
        battery_roll_deg=0.0 if u.battery_roll is None else u.battery_roll * RAD2DEG,
    )
    if cs.remus is not None:  # the REMUS actuator STATES (PVS's u_actual; applied: clipped)
        s = s._replace(delta_dp_deg=-cs.remus.delta_s * RAD2DEG,
                       delta_rudder_deg=-cs.remus.delta_r * RAD2DEG)
    return s


def trace_dict(samples) -> dict:
    """`simulate_batch`'s samples (B, len(TRACE_CHANNELS), n_samples + 1) as the trace of
    `simulate`: channel name -> (B, n_samples + 1) (views when samples is a NumPy array)."""
    return {name: samples[:, c] for c, name in enumerate(TRACE_CHANNELS)}
