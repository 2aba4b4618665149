"""REMUS 100 hydrodynamics after Fossen (2021) §8.4.2, the model of his PythonVehicleSimulator
(`vehicles/remus100.py`), written from the equations: spheroid mass and Lamb's added mass,
linear damping with its exponential fade, cross-flow drag, hull lift and drag, rudder and
stern-plane forces, propeller thrust and torque from rpm with the advance-number model.

Used by the 9-DOF plant (model/dynamics.py) when `vehicle.preset` is a REMUS preset (a static
switch): the hull's forces about CO replace the thesis vehicle's; the moving mass keeps its
momentum-form terms. Two forms (DESIGN choice 25):
* "pvs" (`vehicle.preset = "remus100"`): as PVS writes it: C_RB and C_A both at the relative
  velocity nu_r, eight added-mass Coriolis entries zeroed (C_A[4,0], [0,4], [4,2], [2,4], [5,0],
  [0,5], [5,1], [1,5]), the current seen through the yaw angle only, plus M dnu_c/dt
  (PVS's `Dnu_c`); with m_p -> 0 the plant is PVS's 6-DOF model;
* "physical" (`"remus100_physical"`): the thesis plant's momentum-form Coriolis (all Munk
  terms) with the REMUS forces.
Signs are PVS's inside this module: delta_r > 0 nose to starboard, delta_s > 0 tail up; the
plant's Controls use the thesis's (delta > 0 tail down, delta_rudder > 0 tail to starboard), so
both enter negated. Scalars are () per run, (B,) in a batch; vectors are tuples of scalars.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.model.kinematics import add, cross, scale

# Cross-flow strips: n + 1 = 21 stations from -L/2 to L/2 spaced L/20 (Fossen 2021 §6.7 strip
# theory, as PVS integrates it)
CROSSFLOW_STRIPS = 20


def spheroid_mass(length, diameter, rho):
    """m = 4/3 pi rho a b^2 of a prolate spheroid, a = L/2, b = D/2 (Fossen 2021 §8.4.2), kg."""
    return 4.0 / 3.0 * math.pi * rho * (length / 2.0) * (diameter / 2.0) ** 2


def spheroid_inertia(m, length, diameter):
    """(I_x, I_y, I_z) about CG of a prolate spheroid: 2/5 m b^2, 1/5 m (a^2 + b^2) (§8.4.2)."""
    a, b = length / 2.0, diameter / 2.0
    return 0.4 * m * b * b, 0.2 * m * (a * a + b * b), 0.2 * m * (a * a + b * b)


def lamb_added_mass(m, length, diameter, roll_ratio):
    """(X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot) as positive magnitudes of Lamb's
    k-factors for a prolate spheroid (Fossen 2021 §8.4.2; Lamb 1932): k1 m, k2 m,
    k2 m, r44 I_x, k' I_y, k' I_y; roll_ratio is r44."""
    a, b = length / 2.0, diameter / 2.0
    e = math.sqrt(1.0 - (b / a) ** 2)
    log = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e * e) / e**3 * (0.5 * log - e)
    beta0 = 1.0 / (e * e) - (1.0 - e * e) / (2.0 * e**3) * log
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    kp = e**4 * (beta0 - alpha0) / ((2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * (beta0 - alpha0)))
    ix, iy, _ = spheroid_inertia(m, length, diameter)
    return m * k1, m * k2, m * k2, roll_ratio * ix, kp * iy, kp * iy


class RemusConsts(NamedTuple):
    """Per-run constants of the REMUS forces (`remus_constants`), each () per run."""

    m: jax.Array  # kg: hull mass m_v (the rigid-body part of C_RB)
    r_bg: tuple  # 3 x (), m: CG
    inertia: tuple  # 3 x (), kg m^2: (I_x, I_y, I_z) about CO
    added1: tuple  # 3 x (), kg: (X_udot, Y_vdot, Z_wdot) magnitudes
    added2: tuple  # 3 x (), kg m^2
    d_lin: tuple  # 6 x (), N per unit velocity: diag(M) D* of the linear damping
    fade: jax.Array  # s/m: surge/sway damping times exp(-fade U_r)
    q_hull: jax.Array  # kg/m: 1/2 rho S
    cd0: jax.Array  # parasitic drag C_D0 = Cd_axial pi b^2 / S
    cl_alpha: jax.Array  # 1/rad: pi AR / (1 + sqrt(1 + (AR/2)^2))
    k_induced: jax.Array  # 1 / (pi e AR)
    q_cross: jax.Array  # kg/m^2: 1/2 rho D Cd_2D dx per strip
    x_strip0: jax.Array  # m: -L/2
    dx_strip: jax.Array  # m: L / 20
    q_rudder: jax.Array  # kg/m: 1/2 rho A_rudder C_rudder
    q_stern: jax.Array  # kg/m: 1/2 rho A_dp C_dp
    x_fin: jax.Array  # m: x of the rudder and stern planes (r_bdp,x)
    kt0: jax.Array  # N s^2: rho D^4 K_T0
    kt1: jax.Array  # N s^2 / m: rho D^4 (K_Tmax - K_T0) / (Ja_max D) times the wake factor
    kq0: jax.Array  # N m s^2: rho D^5 K_Q0
    kq1: jax.Array  # N s^2: rho D^5 (K_Qmax - K_Q0) / (Ja_max D) times the wake factor
    thrust_factor: jax.Array  # 1 - t (thrust deduction)
    roll_scale: jax.Array  # propeller roll moment factor (PVS: 1/10)


def remus_constants(vp, ep, r_bg, inertia_co, added1, added2, d1, d2) -> RemusConsts:
    """REMUS constants of one run from the vehicle parameters (inside jit, outside the scan)."""
    m, rho = vp.m_v, ep.rho_w
    mdiag = (m + added1[0], m + added1[1], m + added1[2], inertia_co[0] + added2[0],
             inertia_co[1] + added2[1], inertia_co[2] + added2[2])
    d_lin = tuple(a * b for a, b in zip(mdiag, d1 + d2))
    diam, length = vp.width, vp.length
    s = vp.hull_area_factor * length * diam
    ar = diam * diam / s
    dprop = vp.prop_diameter
    slope = vp.prop_wake_factor / (vp.prop_Ja_max * dprop)
    return RemusConsts(
        m=m, r_bg=r_bg, inertia=inertia_co, added1=added1, added2=added2, d_lin=d_lin,
        fade=vp.damping_fade, q_hull=0.5 * rho * s, cd0=vp.Cd_axial * jnp.pi * (diam / 2.0) ** 2 / s,
        cl_alpha=jnp.pi * ar / (1.0 + jnp.sqrt(1.0 + (ar / 2.0) ** 2)),
        k_induced=1.0 / (jnp.pi * vp.oswald * ar),
        q_cross=0.5 * rho * diam * vp.Cd_crossflow * (length / CROSSFLOW_STRIPS),
        x_strip0=-0.5 * length, dx_strip=length / CROSSFLOW_STRIPS,
        q_rudder=0.5 * rho * vp.A_rudder * vp.C_rudder, q_stern=0.5 * rho * vp.A_dp * vp.C_dp,
        x_fin=vp.r_bdp[0],
        kt0=rho * dprop**4 * vp.prop_KT0, kt1=rho * dprop**4 * (vp.prop_KT_max - vp.prop_KT0) * slope,
        kq0=rho * dprop**5 * vp.prop_KQ0, kq1=rho * dprop**5 * (vp.prop_KQ_max - vp.prop_KQ0) * slope,
        thrust_factor=1.0 - vp.prop_thrust_deduction, roll_scale=vp.prop_roll_scale)


def propeller(rc: RemusConsts, n_rpm, speed):
    """Thrust (N) and roll moment (N m) from rpm: T = rho D^4 K_T(J_a) |n| n with K_T linear in
    J_a = V_a / (n D), V_a = w_f U (Fossen 2021 §9.1; Allen et al. 2000); K_Q likewise. Reverse
    rotation: K_T0, K_Q0 only."""
    n = n_rpm / 60.0
    an = jnp.abs(n)
    fwd = n > 0.0
    thrust = rc.kt0 * an * n + jnp.where(fwd, rc.kt1 * speed * an, 0.0)
    torque = rc.kq0 * an * n + jnp.where(fwd, rc.kq1 * speed * an, 0.0)
    return thrust, torque


def hull_lift_drag(rc: RemusConsts, nu_r):
    """Hull lift and drag in {b} (X, Z), Fossen 2021 §8.4.2 after Beard and McLain (2012):
    C_L = C_La alpha, C_D = C_D0 + C_L^2 / (pi e AR), rotated from the flow axes by alpha."""
    u, _, w = nu_r
    U2 = u * u + nu_r[1] * nu_r[1] + w * w
    # guarded: at rest (every run's start) d atan2(w, u) is 0/0, a NaN in gradients
    moving = u * u + w * w > 0.0
    alpha = jnp.where(moving, jnp.arctan2(jnp.where(moving, w, 0.0), jnp.where(moving, u, 1.0)), 0.0)
    cl = rc.cl_alpha * alpha
    cd = rc.cd0 + cl * cl * rc.k_induced
    drag, lift = rc.q_hull * U2 * cd, rc.q_hull * U2 * cl
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    return -ca * drag + sa * lift, -sa * drag - ca * lift


def crossflow(rc: RemusConsts, v_r, r):
    """Cross-flow drag (Y, N) by strip theory (Fossen 2021 §6.7): -1/2 rho D Cd_2D sum over the
    strips of |v_r + x r| (v_r + x r) dx (and times x for N)."""
    y = n = 0.0
    for i in range(CROSSFLOW_STRIPS + 1):
        x = rc.x_strip0 + i * rc.dx_strip
        vx = v_r + x * r
        f = rc.q_cross * jnp.abs(vx) * vx
        y, n = y - f, n - x * f
    return y, n


def fin_forces(rc: RemusConsts, nu_r, delta_r, delta_s):
    """Rudder and stern-plane forces (X, Y, Z) and their moments (M, N) about CO (Fossen 2021
    §8.4.2): Y = -q_r U_rh^2 delta_r, Z = -q_s U_rv^2 delta_s, drag q delta^2 each; PVS signs."""
    u, v, w = nu_r
    urh2, urv2 = u * u + v * v, u * u + w * w
    yr = -rc.q_rudder * urh2 * delta_r
    zs = -rc.q_stern * urv2 * delta_s
    x = yr * delta_r + zs * delta_s  # -q U^2 delta^2: the same q as the lift
    return (x, yr, zs), -rc.x_fin * zs, rc.x_fin * yr


def damping(rc: RemusConsts, nu_r, nu2):
    """-D nu_r, D = diag(M) D* with the surge and sway entries times exp(-fade U_r) (the linear
    terms fade where the quadratic drag and lift take over; Fossen 2021 §8.4.2)."""
    u, v, w = nu_r
    u2 = u * u + v * v + w * w
    # guarded: d sqrt / d u2 is inf at rest (the start of every run), 0 * inf = NaN in gradients
    ok = u2 > 0.0
    fade = jnp.exp(-rc.fade * jnp.where(ok, jnp.sqrt(jnp.where(ok, u2, 1.0)), 0.0))
    d = rc.d_lin
    return (-d[0] * fade * u, -d[1] * fade * v, -d[2] * w), (-d[3] * nu2[0], -d[4] * nu2[1], -d[5] * nu2[2])


def hull_coriolis_pvs(rc: RemusConsts, nu_r, nu2):
    """-C(nu_r) nu_r of PVS's REMUS: C_RB (Fossen 2021 §3.3, Kirchhoff form) plus C_A with its eight
    Munk entries zeroed, both at the relative velocity (Fossen 2021 eq 6.43-6.46)."""
    m, rg = rc.m, rc.r_bg
    # rigid body: p1 = m (v + w x r_g), p2 = m r_g x v + I w; -C nu = (-w x p1, -v x p1 - w x p2)
    p1 = scale(m, add(nu_r, cross(nu2, rg)))
    p2 = add(scale(m, cross(rg, nu_r)), tuple(i * q for i, q in zip(rc.inertia, nu2)))
    f = scale(-1.0, cross(nu2, p1))
    mom = scale(-1.0, add(cross(nu_r, p1), cross(nu2, p2)))
    # added mass (diagonal A): pa = A11 nu_r, ha = A22 w; full -C_A nu = (-w x pa, -v x pa - w x ha)
    pa = tuple(a * n for a, n in zip(rc.added1, nu_r))
    ha = tuple(a * n for a, n in zip(rc.added2, nu2))
    fa = scale(-1.0, cross(nu2, pa))
    ma = scale(-1.0, add(cross(nu_r, pa), cross(nu2, ha)))
    # PVS's zeroed entries put back (their contribution to C_A nu_r removed from -C_A nu_r)
    u, v, w = nu_r
    _, q, r = nu2
    a1, a2, a3 = rc.added1
    fa = (fa[0] + a3 * w * q - a2 * v * r, fa[1] + a1 * u * r, fa[2] - a1 * u * q)
    ma = (ma[0], ma[1] + (a1 - a3) * u * w, ma[2] + (a2 - a1) * u * v)
    return add(f, fa), add(mom, ma)


def current_pvs(speed_ne, psi):
    """nu_c = (V_c cos(beta_c - psi), V_c sin(beta_c - psi), 0) as PVS forms it: the current in
    {b} through the yaw angle only (its rate is (r v_c, -r u_c, 0))."""
    cn, ce = speed_ne
    cpsi, spsi = jnp.cos(psi), jnp.sin(psi)
    return (cn * cpsi + ce * spsi, -cn * spsi + ce * cpsi, 0.0)


def hull_forces(rc: RemusConsts, nu_r, nu2, speed, delta_r, delta_s, n_rpm):
    """Sum of the REMUS hull forces (X, Y, Z) and moments (K, M, N) about CO, excluding Coriolis
    and restoring: propeller, fins, hull lift and drag, cross-flow, linear damping."""
    thrust, torque = propeller(rc, n_rpm, speed)
    (xf, yf, zf), m_fin, n_fin = fin_forces(rc, nu_r, delta_r, delta_s)
    xl, zl = hull_lift_drag(rc, nu_r)
    yc, nc = crossflow(rc, nu_r[1], nu2[2])
    d1, d2 = damping(rc, nu_r, nu2)
    f = (rc.thrust_factor * thrust + xf + xl + d1[0], yf + yc + d1[1], zf + zl + d1[2])
    mom = (torque * rc.roll_scale + d2[0], m_fin + d2[1], n_fin + nc + d2[2])
    return f, mom

