"""Depth laws of ch. 3-4: theta_d from the depth error e_z = z_d - z, and the z_int integrators.

Laws (`Options.depth_law`):
* ``sat_p``          theta_d = -K_p,z e_z - K_d,z z'                       eq 4.4 / 4.5
* ``atan_p``         theta_d = -atan(K_p,z e_z)                              eq 4.7
* ``theta_max_atan`` theta_d = theta_max 2/pi (-atan(K_p,z e_z))             eq 4.3
* ``linear``         theta_d = (tau_g - F_lift - tau_z,d) / (F_thrust - F_drag)   eq 3.41
* ``quadratic``      root of eq 3.46 nearest the linear solution             eq 3.47
* ``los``            theta_d = phi_z - atan(K_p,z e_z)                       eq 4.13
* ``ilos``           theta_d = phi_z - atan(K_p,z e_z + K_i,z z_int)        eq 4.20
* ``pi_sat``         theta_d = -theta_max 2/pi atan(K_p,z e_z + K_i,z z_int) eq 4.64
Every law's output is finally limited to (-pi/2, pi/2).

Sign notes. With e_z = z_d - z the demanded vertical force of eq 4.6 must be
tau_z,d = +K_p,z e_z (as printed, -K_p,z e_z pushes away from z_d). The phase of eq 3.52 is
phi_z = -atan2(F_lift, F_thrust - F_drag) (DESIGN choice 9), so that theta = phi_z is the pitch at
which lift and the thrust-drag balance cancel; F_lift is the net upward lift (hull lift minus
dive-plane lift, section 3.5) and tau_g = g (m_v + m_p - rho V) (eq 4.33).

Integrators (`Options.z_integrator`), K_i,z = kappa K_p,z (eq 4.22), Delta the look-ahead:
* ``heading``  z_int' = Delta e_z / (Delta^2 + (e_z + kappa z_int)^2)        eq 4.24
* ``course``   z_int' = A_z e_z / sqrt(Delta^2 + (e_z + kappa z_int)^2)      eq 4.38
* ``plain``    z_int' = e_z
Limiters (`Options.z_limiter`): ``reference`` stops integrating while |z'_ref| > tol (eq 4.25);
``dynamics`` integrates only while |e_z + kappa z_int| <= c Delta (eq 4.54-4.56, which with
kappa > 0 is the band of eq 4.56) and otherwise decays z_int towards z_int,0 at rate delta_int
(eq 4.57-4.63). Preload (eq 4.32): z_int,0 = -tau_g / (A_z K_p,z kappa) with A_z ~ F_thrust.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import DepthForceSign, DepthLaw, ZIntegrator, ZLimiter, unknown
from mmauv_jax.xla import vmath as vm

HALF_PI = 0.5 * jnp.pi
_EPS = 1e-6

LAWS_WITH_INTEGRATOR = (DepthLaw.ILOS, DepthLaw.PI_SAT)


class DepthInputs(NamedTuple):
    e_z: object  # m
    zdot: object  # NED heave rate, m/s
    zdot_ref: object  # reference model velocity, m/s
    z_int: object
    theta_max: object  # rad
    thrust: object  # F_thrust, N
    drag: object  # F_drag: hull + planes, N
    lift: object  # F_lift: net upward lift, N
    tau_g: object  # net weight, N


def _safe(x):
    return jnp.where(jnp.abs(x) < _EPS, jnp.where(x < 0, -_EPS, _EPS), x)


def vertical_force_phase(thrust, drag, lift):
    """(A_z, phi_z) of eq 3.51-3.52 with phi_z = -atan2(F_lift, F_thrust - F_drag)."""
    b = thrust - drag
    return jnp.sqrt(b * b + lift * lift), -vm.atan2(lift, b)


def linear_pitch(tau_zd, inp: DepthInputs):
    """Eq 3.41: small-angle inverse of eq 3.37."""
    return (inp.tau_g - inp.lift - tau_zd) / _safe(inp.thrust - inp.drag)


def quadratic_pitch(tau_zd, inp: DepthInputs):
    """Eq 3.47: 1/2 F_lift theta^2 - B theta + c = 0, the root that tends to eq 3.41 as F_lift -> 0.

    Written as 2c / (B + sign(B) sqrt(B^2 - 2 F_lift c)); a negative discriminant (eq 3.48 violated)
    is clipped to 0, which keeps theta_d continuous.
    """
    b = inp.thrust - inp.drag
    c = inp.tau_g - inp.lift - tau_zd
    disc = jnp.maximum(b * b - 2.0 * inp.lift * c, 0.0)
    sgn = jnp.where(b < 0, -1.0, 1.0)
    return 2.0 * c / _safe(b + sgn * jnp.sqrt(disc))


def force_gain(kp, sign: DepthForceSign):
    """K of eq 4.6's tau_z,d = K e_z: +K_p,z (corrected, towards z_d) or -K_p,z (as printed)."""
    if sign == DepthForceSign.CORRECTED:
        return kp
    if sign == DepthForceSign.PRINTED:
        return -kp
    raise unknown("control.depth_force_sign", sign)


def pitch_demand(law: DepthLaw, inp: DepthInputs, kp, kd, ki, sign: DepthForceSign = DepthForceSign.CORRECTED):
    """theta_d (rad) for the named depth law; `sign` is eq 4.6's (linear and quadratic laws)."""
    e = inp.e_z
    if law == DepthLaw.SAT_P:
        theta = -kp * e - kd * inp.zdot
    elif law == DepthLaw.ATAN_P:
        theta = -vm.arctan(kp * e)
    elif law == DepthLaw.THETA_MAX_ATAN:
        theta = inp.theta_max * (2.0 / jnp.pi) * (-vm.arctan(kp * e))
    elif law == DepthLaw.LINEAR:
        theta = linear_pitch(force_gain(kp, sign) * e, inp)
    elif law == DepthLaw.QUADRATIC:
        theta = quadratic_pitch(force_gain(kp, sign) * e, inp)
    elif law == DepthLaw.LOS:
        theta = vertical_force_phase(inp.thrust, inp.drag, inp.lift)[1] - vm.arctan(kp * e)
    elif law == DepthLaw.ILOS:
        phase = vertical_force_phase(inp.thrust, inp.drag, inp.lift)[1]
        theta = phase - vm.arctan(kp * e + ki * inp.z_int)
    elif law == DepthLaw.PI_SAT:
        theta = -inp.theta_max * (2.0 / jnp.pi) * vm.arctan(kp * e + ki * inp.z_int)
    else:  # validated before compute (Options); kept for direct library use
        raise unknown("control.depth_law", law)
    return jnp.clip(theta, -HALF_PI, HALF_PI)


def integrator_rate(kind: ZIntegrator, limiter: ZLimiter, inp: DepthInputs, kappa, lookahead, tol, band_c,
                    decay, z_int0, smooth: bool = False):
    """z_int' of the chosen integrator and limiter (see module docstring).

    `smooth` (Options.smooth, gradient tuning) replaces the limiters' on/off switches by logistic
    gates: reference: 1 - sig((|z'_ref| - tol) / w) with w = 1e-3 m/s; dynamics:
    sig((c Delta - |s|) / (0.05 c Delta)). The exact switches are used otherwise.
    """
    e = inp.e_z
    s = e + kappa * inp.z_int
    if kind == ZIntegrator.HEADING:
        rate = lookahead * e / (lookahead**2 + s * s)
    elif kind == ZIntegrator.COURSE:
        a_z = vertical_force_phase(inp.thrust, inp.drag, inp.lift)[0]
        rate = a_z * e / jnp.sqrt(lookahead**2 + s * s)
    elif kind == ZIntegrator.PLAIN:
        rate = e
    else:
        raise unknown("control.z_integrator", kind)
    if limiter == ZLimiter.REFERENCE:
        if smooth:
            rate = rate * (1.0 - jax.nn.sigmoid((jnp.abs(inp.zdot_ref) - tol) / 1e-3))
        else:
            rate = jnp.where(jnp.abs(inp.zdot_ref) > tol, 0.0, rate)
    elif limiter == ZLimiter.DYNAMICS:
        if smooth:
            band = band_c * lookahead
            gate = jax.nn.sigmoid((band - jnp.sqrt(s * s + 1e-12)) / (0.05 * band))
            rate = gate * rate + (1.0 - gate) * (z_int0 - inp.z_int) * decay
        else:
            inside = jnp.abs(s) <= band_c * lookahead
            rate = jnp.where(inside, rate, (z_int0 - inp.z_int) * decay)
    elif limiter != ZLimiter.NONE:
        raise unknown("control.z_limiter", limiter)
    return rate


def preload_value(tau_g, thrust_nominal, kp, kappa):
    """z_int,0 of eq 4.32 with A_z ~ F_thrust (eq 4.34); 0 when kappa K_p,z = 0."""
    den = thrust_nominal * kp * kappa
    return jnp.where(den > 0, -tau_g / jnp.where(den > 0, den, 1.0), 0.0)
