"""Seaglider hydrodynamics and static terms: the flight model of Eriksen et al. (2001, IEEE JOE
26(4), eq 1-2; the coefficients hd_a, hd_b, hd_c of the Seaglider logs), the buoyancy engine
(VBD) and the battery's roll eccentricity, for the 9-DOF plant (model/dynamics.py) when
`vehicle.preset = "seaglider"` (a static switch; DESIGN.md "Underwater glider").

Flight model, with q = rho U^2 / 2, l the hull length and alpha, beta in DEGREES:
  lift  L = q l^2 hd_a alpha,   side force Y = q l^2 hd_a beta (the hull is axisymmetric),
  drag  D = q l^2 (hd_b q^(-1/4) + hd_c (alpha^2 + beta^2)).
Lift and drag act at the centre of lift r_bl (the wings), the side force at x_b = side_force_x
(the vertical tail fin and the hull).
`steady_glide` solves the steady straight glide of the same plant in NumPy (for the studies
and as the independent reference of the tests).

Scalars are () per run, (B,) in a batch.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.xla import vmath as vm

RAD2DEG = 180.0 / math.pi
CC = 1e-6  # m^3 per cc
_TINY = 1e-12


class GliderConsts(NamedTuple):
    """Per-run constants of the glider forces (`glider_constants`), each () per run."""

    area: jax.Array  # m^2: reference area l^2 of the flight model
    half_rho: jax.Array  # kg/m^3: rho / 2
    hd_a: jax.Array  # 1/deg: lift per degree of attack
    hd_b: jax.Array  # Pa^(1/4): the parasitic drag factor
    hd_c: jax.Array  # 1/deg^2: induced drag
    vbd_weight: jax.Array  # N/cc: rho g 1e-6, the buoyancy of one cc of the VBD
    roll_arm: jax.Array  # N m: m_p g e, the battery's eccentric weight arm (e: vehicle.battery_offset)
    x_side: jax.Array  # m: x_b of the side force (vehicle.side_force_x: the tail fin and hull)


def glider_constants(vp, ep) -> GliderConsts:
    """Glider constants of one run from the vehicle and environment parameters (inside jit)."""
    return GliderConsts(
        area=vp.length * vp.length, half_rho=0.5 * ep.rho_w, hd_a=vp.hd_a, hd_b=vp.hd_b,
        hd_c=vp.hd_c, vbd_weight=ep.rho_w * ep.g * CC, roll_arm=vp.m_p * ep.g * vp.battery_offset,
        x_side=vp.side_force_x)


def lift_drag(gc: GliderConsts, U2, alpha, sb, cb):
    """(drag, lift, side) magnitudes, N, of Eriksen et al. (2001) eq 1-2 at U_r^2, alpha (rad)
    and beta (by its sine and cosine): q l^2 (b q^-1/4 + c (alpha^2 + beta^2)), q l^2 a alpha,
    q l^2 a beta. Square roots and vmath polynomials only (no libm pow or asin in the step)."""
    q = gc.half_rho * U2
    ok = q > _TINY
    qs = jnp.where(ok, q, 1.0)  # q^(3/4) has an infinite slope at 0: guarded for gradients
    rq = jnp.sqrt(qs)
    q34 = jnp.where(ok, rq * jnp.sqrt(rq), 0.0)  # q^(3/4) = q^(1/2) q^(1/4)
    a_deg = alpha * RAD2DEG
    b_deg = vm.atan2(sb, cb) * RAD2DEG
    ql2 = q * gc.area
    drag = gc.area * gc.hd_b * q34 + ql2 * gc.hd_c * (a_deg * a_deg + b_deg * b_deg)
    return drag, ql2 * gc.hd_a * a_deg, ql2 * gc.hd_a * b_deg


def vbd_buoyancy(gc: GliderConsts, vbd_cc):
    """Net upward force of the buoyancy engine, g rho dV (N, Archimedes: the weight of the
    displaced volume), from its volume change in cc."""
    return gc.vbd_weight * vbd_cc


def roll_moment_arm(gc: GliderConsts, roll):
    """The battery's eccentric weight m_p g e (0, sin roll, cos roll), N m (its moment about CO
    is this cross the down axis): rotating the battery by `roll` (rad, > 0: its CG to starboard)
    rolls the vehicle to starboard."""
    s, c = vm.sin_cos(roll)
    return (0.0 * roll, gc.roll_arm * s, gc.roll_arm * c)


# --- the steady straight glide, in NumPy (studies, tests) ----------------------------------------

def flight_model_speed(w_net, gamma_deg, alpha_deg, rho, length, hd_a):
    """Speed (m/s) of Eriksen's model from the lift balance L = W cos(gamma): q = W cos(gamma) /
    (l^2 a alpha), U = sqrt(2 q / rho); w_net the net weight (N, > 0 heavy)."""
    q = w_net * math.cos(math.radians(gamma_deg)) / (length**2 * hd_a * alpha_deg)
    return math.sqrt(2.0 * q / rho)


def flight_model_solve(w_net, pitch_deg, rho, length, hd_a, hd_b, hd_c, tol=1e-15):
    """Eriksen's flight-model solution for a net weight w_net (N, > 0 heavy: a dive) and a pitch
    (deg): (U m/s, alpha deg, gamma deg), gamma the glide angle below the horizontal (theta =
    alpha - gamma). Solves tan(gamma) = D / L with gamma = alpha - theta by bisection on alpha."""
    sign = 1.0 if w_net > 0 else -1.0

    def resid(alpha):
        gamma = alpha - pitch_deg
        q = w_net * math.cos(math.radians(gamma)) / (length**2 * hd_a * alpha)
        if q <= 0:
            return None
        return (hd_b * q**-0.25 + hd_c * alpha * alpha) / (hd_a * alpha) - math.tan(math.radians(gamma))

    # the glide angle in (0, 90) deg (dive) or (-90, 0) (climb), alpha of the sign of the weight:
    # D/L - tan(gamma) falls from +inf (alpha -> 0 or gamma -> 0) to -inf (gamma -> 90): one root
    eps = 1e-9
    if sign > 0:
        lo, hi = max(0.0, pitch_deg) + eps, 90.0 + pitch_deg - eps
    else:
        lo, hi = min(0.0, pitch_deg) - eps, pitch_deg - 90.0 + eps
    rlo, rhi = resid(lo), resid(hi)
    if rlo is None or rhi is None or rlo * rhi > 0:
        raise ValueError(f"no steady glide for net weight {w_net:g} N at pitch {pitch_deg:g} deg")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        rm = resid(mid)
        if (rm > 0) == (rlo > 0):
            lo, rlo = mid, rm
        else:
            hi = mid
        if abs(hi - lo) < tol:
            break
    alpha = 0.5 * (lo + hi)
    gamma = alpha - pitch_deg
    return flight_model_speed(w_net, gamma, alpha, rho, length, hd_a), alpha, gamma


def steady_glide(values, battery_x, vbd_cc, tol=1e-13):
    """The steady straight glide of the preset's plant for a fixed battery position battery_x (m,
    > 0 forward) and VBD volume vbd_cc (cc): (U m/s, alpha deg, gamma deg, pitch deg).

    `values`: config values (key -> value, `Config.values`). Solves the pitch moment balance about
    CO (the weights of hull and battery, the battery's eccentricity, the flight-model force at
    r_bl and the Munk moment (Z_wdot - X_udot) u w) for the pitch, with Eriksen's force balance
    (`flight_model_solve`) inside, by the secant method on the pitch."""
    g, rho = values["environment.g"], values["environment.rho_w"]
    m_v, m_p = values["vehicle.m_v"], values["vehicle.m_p"]
    r_bg, r_bl = values["vehicle.r_bg"], values["vehicle.r_bl"]
    e = values["vehicle.battery_offset"]
    length = values["vehicle.length"]
    a, b, c = values["vehicle.hd_a"], values["vehicle.hd_b"], values["vehicle.hd_c"]
    munk = values["vehicle.Z_wdot"] - values["vehicle.X_udot"]
    if not values.get("vehicle.munk_moment", True):
        munk = 0.0
    volume = values.get("vehicle.volume") or (m_v + m_p) / rho  # derived default: neutral
    w_net = (m_v + m_p) * g - rho * g * (volume + vbd_cc * CC)

    def moment(pitch_deg):
        U, alpha, _ = flight_model_solve(w_net, pitch_deg, rho, length, a, b, c)
        th, al = math.radians(pitch_deg), math.radians(alpha)
        q = 0.5 * rho * U * U
        lift = q * length**2 * a * alpha
        drag = length**2 * (b * q**0.75 + q * c * alpha * alpha)
        # force in {b} from the flow frame: (-D cos a + L sin a, 0, -D sin a - L cos a)
        fx = -drag * math.cos(al) + lift * math.sin(al)
        fz = -drag * math.sin(al) - lift * math.cos(al)
        m_hydro = r_bl[2] * fx - r_bl[0] * fz
        u, w = U * math.cos(al), U * math.sin(al)
        m_static = -g * (m_v * r_bg[2] + m_p * e) * math.sin(th) - g * (m_v * r_bg[0] + m_p * battery_x) * math.cos(th)
        return m_static + m_hydro + munk * u * w

    # the static pitch (no flow) as the first guess, then the secant method
    p0 = -math.degrees(math.atan2(m_v * r_bg[0] + m_p * battery_x, m_v * r_bg[2] + m_p * e))
    p1 = p0 + (-0.5 if w_net > 0 else 0.5)
    f0, f1 = moment(p0), moment(p1)
    for _ in range(100):
        p2 = p1 - f1 * (p1 - p0) / (f1 - f0)
        p0, f0, p1 = p1, f1, p2
        f1 = moment(p1)
        if abs(p1 - p0) < tol:
            break
    U, alpha, gamma = flight_model_solve(w_net, p1, rho, length, a, b, c)
    return U, alpha, gamma, p1


def horizontal_speed(U, gamma_deg):
    """The steady glide's horizontal speed U cos(gamma), m/s, gamma the glide angle (deg) below
    the horizontal (Eriksen et al. 2001's flight model)."""
    return U * np.cos(np.radians(gamma_deg))
