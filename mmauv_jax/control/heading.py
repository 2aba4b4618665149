"""Heading control with the rudder: autopilot (PID with yaw-rate feedback and a reference model,
Fossen 2021 s16.1) and horizontal path following on the lines through waypoints (LOS and ILOS,
Fossen 2021 s12.3).

The laws give a yaw moment demand tau_N, turned into a rudder angle by the rudder's yaw
authority N_delta = r_bdp,x 1/2 rho U_r^2 A_rudder C_dp (rudder_force, eq 2.101 in the sideslip plane)
and saturated at vehicle.rudder_max_deg. The waypoints are static (Options.waypoints): the
segment constants are Python floats, the active segment a state. Scalars are () per run.
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import HeadingLaw, unknown
from mmauv_jax.control.diveplane import plane_authority
from mmauv_jax.control.mma import pole_placement
from mmauv_jax.control.saturation import saturate
from mmauv_jax.xla import vmath as vm


class HeadingGains(NamedTuple):
    """Per-run constants of the heading loop (computed once, outside the time loop)."""

    rudder_max: jax.Array  # rad: vehicle.rudder_max_deg
    delta_manual: jax.Array  # rad: manual.delta_rudder_deg (heading_law none)
    m_z: jax.Array  # kg m^2: I_zz + N_rdot
    kp: jax.Array  # N m/rad
    kd: jax.Array  # N m s/rad
    ki: jax.Array  # N m/(rad s)
    psi_cmd: jax.Array  # rad: scenario.heading_cmd_deg
    omega_ref: jax.Array  # rad/s: reference model bandwidth
    lookahead: jax.Array  # m: Delta_h
    ilos_gain: jax.Array  # -: kappa
    wp_accept: jax.Array  # m
    yaw_rate_max: jax.Array  # rad/s: bound on the commanded yaw rate


class HeadingState(NamedTuple):
    """States of the heading loop, each () per run."""

    psi_d: jax.Array  # rad: reference-model heading (pid)
    r_d: jax.Array  # rad/s: reference-model yaw rate (pid)
    psi_int: jax.Array  # rad s: integral of ssa(psi - psi_d)
    y_int: jax.Array  # m: ILOS integrator of the cross-track error
    seg: jax.Array  # -: active segment (float index into the waypoint lines)


class HeadingOutput(NamedTuple):
    """What the heading loop computed at t_k, each () per run."""

    psi_d: jax.Array  # rad: heading demand
    e_psi: jax.Array  # rad: ssa(psi_d - psi)
    e_y: jax.Array  # m: cross-track error (> 0: right of the line); 0 for pid


def heading_gains(params, inertia_zz) -> HeadingGains:
    vp, cp = params.vehicle, params.control
    m_z = inertia_zz + vp.N_rdot
    kp, kd = pole_placement(m_z, cp.omega_psi, cp.zeta_psi)
    return HeadingGains(
        rudder_max=jnp.deg2rad(vp.rudder_max_deg), delta_manual=jnp.deg2rad(params.manual.delta_rudder_deg),
        m_z=m_z, kp=kp, kd=kd, ki=kp * cp.omega_psi / 10.0,
        psi_cmd=jnp.deg2rad(params.scenario.heading_cmd_deg), omega_ref=cp.omega_psi_ref,
        lookahead=cp.los_lookahead, ilos_gain=cp.ilos_gain, wp_accept=cp.wp_accept,
        yaw_rate_max=cp.yaw_rate_max)


def initial_heading_state(zero) -> HeadingState:
    return HeadingState(zero, zero, zero, zero, zero)


def ssa(a):
    """Smallest signed angle, in [-pi, pi) (Fossen 2021 eq 12.112 wrap)."""
    return vm.atan2(vm.sin(a), vm.cos(a))


def yaw_authority(q_rudder, r_dp_x):
    """Yaw moment per rad of rudder, r_bdp,x 1/2 rho U_r^2 A_rudder C_dp (< 0 aft; q_rudder of
    rudder_force times U_r^2), guarded at U_r = 0."""
    return -plane_authority(q_rudder, r_dp_x)


def segments(waypoints):
    """Python constants of the lines through the waypoints: (x0, y0, cos a, sin a, length, a)."""
    out = []
    for (x0, y0, _), (x1, y1, _) in zip(waypoints[:-1], waypoints[1:]):
        a = math.atan2(y1 - y0, x1 - x0)
        out.append((x0, y0, math.cos(a), math.sin(a), math.hypot(x1 - x0, y1 - y0), a))
    return out


def select_by_segment(seg, values, like):
    """values[round(seg)] for a float index seg (a chain of selects over the static list)."""
    return functools.reduce(lambda acc, iv: jnp.where(seg > iv[0] - 0.5, iv[1], acc),
                            enumerate(values[1:], start=1), values[0] + 0.0 * like)


def line_errors(x_n, y_n, seg, waypoints):
    """(along-track s, cross-track e, path angle a, segment length) on the active line (Fossen 2021
    eq 12.73), m and rad."""
    lines = segments(waypoints)
    x0, y0, ca, sa, length, a = (select_by_segment(seg, [ln[i] for ln in lines], x_n) for i in range(6))
    dx, dy = x_n - x0, y_n - y0
    return dx * ca + dy * sa, -dx * sa + dy * ca, a, length


def heading_step(law, x, nu2, q_rudder, r_dp_x, hs: HeadingState, k: HeadingGains, waypoints, dt,
                 smooth=False):
    """Rudder angle (rad), next HeadingState and HeadingOutput of one controller step."""
    psi, r = x.psi, nu2[2]
    n_seg = len(waypoints) - 1
    if law == HeadingLaw.PID:
        # third-order-free reference model: psi_d'' = w^2 (psi_cmd - psi_d) - 2 w r_d (zeta = 1)
        a_d = k.omega_ref**2 * ssa(k.psi_cmd - hs.psi_d) - 2.0 * k.omega_ref * hs.r_d
        psi_d, r_d, e_y = hs.psi_d, hs.r_d, 0.0 * psi
        hs_next = hs._replace(psi_d=hs.psi_d + dt * hs.r_d, r_d=hs.r_d + dt * a_d)
    elif law in (HeadingLaw.LOS, HeadingLaw.ILOS):
        along, e_y, alpha, length = line_errors(x.x_n, x.y_n, hs.seg, waypoints)
        delta_h = k.lookahead
        if law == HeadingLaw.LOS:  # Fossen 2021 eq 12.87
            psi_d = alpha - vm.arctan(e_y / delta_h)
            y_int_next = hs.y_int
        else:  # ILOS, Fossen 2021 eq 12.108-12.109
            e_i = e_y + k.ilos_gain * hs.y_int
            psi_d = alpha - vm.arctan(e_i / delta_h)
            y_int_next = hs.y_int + dt * delta_h * e_y / (delta_h**2 + e_i**2)
        switch = (along >= length - k.wp_accept) & (hs.seg < n_seg - 1.5)
        seg_next = jnp.where(switch, hs.seg + 1.0, hs.seg)
        r_d, a_d = 0.0 * psi, 0.0 * psi
        hs_next = hs._replace(psi_d=psi_d, y_int=jnp.where(switch, 0.0 * y_int_next, y_int_next),
                              seg=seg_next)
    else:
        raise unknown("control.heading_law", law)
    e_psi = ssa(psi - psi_d)
    # PID on the heading error with yaw-rate feedback and the reference acceleration as
    # feedforward, tau_N = m_z a_d - kp e - kd (r - r_d) - ki int e (Fossen 2021 eq 16.9), written
    # as a yaw-rate command: the same law while |r_cmd| < yaw_rate_max, a bounded turn rate for
    # large heading errors (else, with the rudder's authority falling as U_r^2, big errors at
    # low speed overshoot into a spin)
    r_cmd = r_d - (k.kp * e_psi + k.ki * hs.psi_int) / k.kd
    r_cmd = saturate(r_cmd, k.yaw_rate_max, smooth)
    tau_n = k.m_z * a_d - k.kd * (r - r_cmd)
    delta_raw = tau_n / yaw_authority(q_rudder, r_dp_x)
    delta_r = saturate(delta_raw, k.rudder_max, smooth)
    # anti-windup: integrate only while neither the rudder nor the rate command saturates
    free = (jnp.abs(delta_raw) < k.rudder_max) & (jnp.abs(r_cmd) < k.yaw_rate_max * (1.0 - 1e-9))
    hs_next = hs_next._replace(psi_int=hs.psi_int + dt * jnp.where(free, e_psi, 0.0 * e_psi))
    return delta_r, hs_next, HeadingOutput(psi_d, -e_psi, e_y)
