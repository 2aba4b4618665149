"""The REMUS 100 depth and heading autopilot of Fossen's PythonVehicleSimulator (PVS), as written.

`control.depth_law = "pvs"` with `control.heading_law = "pvs"` (DESIGN choice 26). Written from
Fossen (2021): depth by successive loop closure (s16.2.3), an exponential low-pass reference
z_d' = w_z (z_cmd - z_d) discretised exactly, a PI on the depth error giving the pitch demand,
a PID on ssa(theta - theta_d) with heave-velocity feedback giving the stern-plane angle; heading
by the integral sliding-mode law of eq 16.479 on a first-order Nomoto model with the
third-order reference model of eq 12.14 (Fossen's refModel3, `reference.reference_step`). The
gains are the `control.pvs_*` keys (`pvs_gains`), PVS's values by default (`PVS_GAINS`). Commands are in PVS's signs (delta_s > 0 and delta_r > 0
give a negative heave and sway force at the tail, so nose down and nose to starboard); no
saturation here (the plant limits the actual angles). Scalars are () per run.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.control.reference import reference_step


class PvsGains(NamedTuple):
    """The autopilot's constants, each () per run (or a float)."""

    wn_z: float  # rad/s: depth low-pass reference bandwidth
    kp_z: float  # rad/m: outer depth PI, proportional
    t_z: float  # s: outer depth PI, integral time
    kp_theta: float  # -: pitch PID (rad of plane per rad of pitch error)
    kd_theta: float  # s
    ki_theta: float  # 1/s
    k_w: float  # s/m: heave-velocity feedback
    wn_psi: float  # rad/s: heading reference model
    zeta_psi: float  # -
    r_max: float  # rad/s: reference yaw-rate bound
    lam: float  # rad/s: sliding-surface bandwidth lambda
    phi_b: float  # rad/s: boundary-layer thickness
    k_d: float  # -: sliding-surface feedback gain
    k_sigma: float  # rad/s: switching gain
    k_nomoto: float  # 1/s: Nomoto gain (r_max / delta_max)
    t_nomoto: float  # s: Nomoto time constant


PVS_GAINS = PvsGains(wn_z=0.02, kp_z=0.1, t_z=100.0, kp_theta=5.0, kd_theta=2.0, ki_theta=0.3,
                     k_w=5.0, wn_psi=0.1, zeta_psi=1.0, r_max=5.0 * math.pi / 180.0, lam=0.1,
                     phi_b=0.1, k_d=0.5, k_sigma=0.05, k_nomoto=5.0 / 20.0, t_nomoto=1.0)


def pvs_gains(cp) -> PvsGains:
    """The gains of the `control.pvs_*` keys (cp = params.control), r_max in rad/s."""
    return PvsGains(wn_z=cp.pvs_wn_z, kp_z=cp.pvs_kp_z, t_z=cp.pvs_t_z, kp_theta=cp.pvs_kp_theta,
                    kd_theta=cp.pvs_kd_theta, ki_theta=cp.pvs_ki_theta, k_w=cp.pvs_k_w,
                    wn_psi=cp.pvs_wn_psi, zeta_psi=cp.pvs_zeta_psi, r_max=jnp.deg2rad(cp.pvs_r_max_deg),
                    lam=cp.pvs_lambda, phi_b=cp.pvs_phi_b, k_d=cp.pvs_k_d, k_sigma=cp.pvs_k_sigma,
                    k_nomoto=cp.pvs_k_nomoto, t_nomoto=cp.pvs_t_nomoto)


class PvsDepthState(NamedTuple):
    """Depth loop states, each () per run."""

    z_d: jax.Array  # m: low-pass depth reference
    z_int: jax.Array  # m s: integral of z - z_d
    theta_int: jax.Array  # rad s: integral of ssa(theta - theta_d)


class PvsHeadingState(NamedTuple):
    """Heading loop states, each () per run."""

    psi_d: jax.Array  # rad: reference-model heading (not wrapped)
    r_d: jax.Array  # rad/s: reference-model yaw rate
    a_d: jax.Array  # rad/s^2: reference-model yaw acceleration
    e_int: jax.Array  # rad s: integral of ssa(psi - psi_d)


class PvsState(NamedTuple):
    depth: PvsDepthState
    heading: PvsHeadingState


def ssa(angle):
    """Smallest signed angle in [-pi, pi) by the modulo (Fossen 2021 eq 12.112 wrap), rad."""
    return jnp.mod(angle + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def initial_state(z0, psi0) -> PvsState:
    """The loops start at rest on the initial depth and heading (PVS: z_d = psi_d = 0 at eta = 0)."""
    zero = 0.0 * z0
    return PvsState(PvsDepthState(z0 + zero, zero, zero),
                    PvsHeadingState(psi0 + zero, zero, zero, zero))


def depth_step(z, theta, w, q, z_cmd, s: PvsDepthState, g: PvsGains, dt):
    """Stern-plane command (rad, PVS's sign), pitch demand (rad), z_d used (m) and the next state.

    z (m, down), theta (rad), w (m/s, body heave), q (rad/s), z_cmd (m). The reference is
    filtered first and the filtered value is used at this step; the integrators are Euler."""
    a = jnp.exp(-dt * g.wn_z)  # a per-run constant: XLA hoists it out of the time loop
    z_d = a * s.z_d + (1.0 - a) * z_cmd  # exact discretisation of z_d' = w_z (z_cmd - z_d)
    theta_d = g.kp_z * ((z - z_d) + s.z_int / g.t_z)  # outer PI (nose down when too shallow)
    e_theta = ssa(theta - theta_d)
    delta_pid = -g.kp_theta * e_theta - g.kd_theta * q - g.ki_theta * s.theta_int - g.k_w * w
    nxt = PvsDepthState(z_d, s.z_int + dt * (z - z_d), s.theta_int + dt * e_theta)
    # the PID's angle has the opposite sign of the plane convention (PVS negates it)
    return -delta_pid, theta_d, z_d, nxt


def heading_step(psi, r, psi_cmd, s: PvsHeadingState, g: PvsGains, dt):
    """Rudder command (rad, PVS's sign), the heading reference used (rad) and the next state.

    Integral sliding mode on the Nomoto model T r' + r = K delta (Fossen 2021 eq 16.479):
    sigma = e_r + 2 lam ssa(e_psi) + lam^2 int ssa(e_psi), the reference r_r = r_d - 2 lam
    ssa(e_psi) - lam^2 int, the switching term K_sigma sat(sigma / phi_b)."""
    e_psi = psi - s.psi_d
    e_r = r - s.r_d
    w = ssa(e_psi)
    r_r_dot = s.a_d - 2.0 * g.lam * e_r - g.lam**2 * w
    r_r = s.r_d - 2.0 * g.lam * w - g.lam**2 * s.e_int
    sigma = e_r + 2.0 * g.lam * w + g.lam**2 * s.e_int
    switch = jnp.clip(sigma / g.phi_b, -1.0, 1.0)  # sign(sigma) outside the boundary layer
    delta = (g.t_nomoto * r_r_dot + r_r - g.k_d * sigma - g.k_sigma * switch) / g.k_nomoto
    psi_d, r_d, a_d = reference_step(s.psi_d, s.r_d, s.a_d, psi_cmd, g.wn_psi, g.zeta_psi, g.r_max, dt)
    return delta, s.psi_d, PvsHeadingState(psi_d, r_d, a_d, s.e_int + dt * w)


class PvsCommands(NamedTuple):
    """The autopilot's commands and what it computed at t_k, each () per run."""

    delta_r: jax.Array  # rad: rudder command, PVS's sign (> 0: nose to starboard)
    delta_s: jax.Array  # rad: stern-plane command, PVS's sign (> 0: nose down)
    theta_d: jax.Array  # rad: pitch demand of the depth PI
    z_d: jax.Array  # m: low-pass depth reference used at t_k
    psi_d: jax.Array  # rad: reference-model heading used at t_k


def autopilot_step(z, theta, psi, w, q, r, z_cmd, psi_cmd, s: PvsState, dt, g: PvsGains = PVS_GAINS):
    """Both loops of depthHeadingAutopilot at t_k: (PvsCommands, PvsState at t_k+1). Inputs in m,
    rad, m/s (body heave, over ground), rad/s; z_cmd m, psi_cmd rad. The propeller command is
    the constant control.rpm (PVS's n_d), not part of the law."""
    delta_s, theta_d, z_d, depth_next = depth_step(z, theta, w, q, z_cmd, s.depth, g, dt)
    delta_r, psi_d, heading_next = heading_step(psi, r, psi_cmd, s.heading, g, dt)
    return PvsCommands(delta_r, delta_s, theta_d, z_d, psi_d), PvsState(depth_next, heading_next)
