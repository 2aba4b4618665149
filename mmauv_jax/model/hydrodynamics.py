"""Hydrodynamic forces at the relative flow: U_r, alpha and beta (R_f^b eq 2.4), hull lift and
drag (eq 2.48-2.53), the dive-plane force (eq 2.101) and the rudder (eq 2.101 in the sideslip plane).

Every force is evaluated on the velocity relative to the water, nu_r1 = nu1 - v_c^b (DESIGN.md
choice 6). Scalars are () per run, (B,) in a batch.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.xla import vmath as vm
from mmauv_jax.xla.stages import Stage, direct, gate_of, make_stage

if TYPE_CHECKING:  # annotations only: dynamics (which defines Plant) imports this module
    from mmauv_jax.model.dynamics import Plant

_TINY = 1e-12


def smooth_abs(x, eps):
    """sqrt(x^2 + eps^2): |x| with a smooth corner (the smooth variant of |alpha| in eq 2.51)."""
    return jnp.sqrt(x * x + eps * eps)


def lift_coefficient(alpha, c: Plant):
    """C_L(alpha) of eq 2.53, odd in alpha; zero beyond alpha_max (no lift past the plate)."""
    a = jnp.abs(alpha)
    pre = c.cl_pre * a
    post = c.cl_post * (c.alpha_max - a)
    cl = jnp.where(a < c.alpha_stall, pre, jnp.maximum(post, 0.0))
    return jnp.sign(alpha) * cl


class Flow(NamedTuple):
    """Relative flow at CO (DESIGN choice 6): U_r, alpha, and the trig of alpha and beta."""

    U2: jax.Array  # () per run, m^2/s^2: U_r^2
    alpha: jax.Array  # () per run, rad: angle of attack atan2(w_r, u_r)
    ca: jax.Array  # () per run: cos(alpha)
    sa: jax.Array  # () per run: sin(alpha)
    cb: jax.Array  # () per run: cos(beta)
    sb: jax.Array  # () per run: sin(beta)


def _flow_parts(nu_r1):
    """`relative_flow`'s intermediates: (uw_ok, U_ok, 1/|(u, w)|, 1/U_r, Flow)."""
    u, v, w = nu_r1
    uw2 = u * u + w * w
    U2 = uw2 + v * v
    uw_ok = uw2 > _TINY
    U_ok = U2 > _TINY
    uw = jnp.sqrt(jnp.where(uw_ok, uw2, 1.0))
    inv_uw = 1.0 / uw
    inv_U = 1.0 / jnp.sqrt(jnp.where(U_ok, U2, 1.0))
    ca = jnp.where(uw_ok, u * inv_uw, 1.0)
    sa = jnp.where(uw_ok, w * inv_uw, 0.0)
    cb = jnp.where(U_ok, uw * inv_U, 1.0)
    sb = jnp.where(U_ok, v * inv_U, 0.0)
    alpha = jnp.where(uw_ok, vm.atan2(jnp.where(uw_ok, w, 0.0), jnp.where(uw_ok, u, 1.0)), 0.0)
    return uw_ok, U_ok, inv_uw, inv_U, Flow(U2, alpha, ca, sa, cb, sb)


def relative_flow(nu_r1, stage: Stage = direct) -> Flow:
    """U_r = |nu1 - v_c^b|, alpha = atan2(w_r, u_r), beta = asin(v_r / U_r) of R_f^b (eq 2.4).

    cos/sin of alpha and beta come from ratios of the components, not from trig calls, and every
    division is guarded so that U_r = 0 (start-up) gives alpha = beta = 0 with finite gradients.
    One reciprocal per norm serves both ratios (two divisions per step instead of four).
    With a `stages.make_stage` stage the derivative is the written-out `_flow_tangent`,
    evaluated as one stage (so is its transpose in reverse mode: XLA cannot re-fuse it into
    every consumer); with `direct`, autodiff's. The values are the same either way, bit for bit.
    """
    gate = gate_of(stage)
    return _flow_parts(nu_r1)[-1] if gate is None else _flow_gated(nu_r1, gate)


@jax.custom_jvp
def _flow_gated(nu_r1, gate):
    return _flow_parts(nu_r1)[-1]


@_flow_gated.defjvp
def _flow_gated_jvp(primals, tangents):
    (nu, gate), (dnu, _) = primals, tangents
    uw_ok, U_ok, inv_uw, inv_U, f = _flow_parts(nu)
    a = jnp.where(uw_ok, inv_uw, 0.0)
    b = jnp.where(U_ok, inv_U, 0.0)
    return f, make_stage(gate)(lambda: _flow_tangent(nu, dnu, a, b, f))


def _flow_tangent(nu, dnu, a, b, f: Flow) -> Flow:
    """The chain rule of `_flow_parts` in its own factors: with p = u du + w dw, q = p + v dv,
    a = 1/|(u, w)| and b = 1/U_r (each 0 where guarded): dU2 = 2q, dalpha = a (ca dw - sa du),
    dca = a (du - ca a p), dsa = a (dw - sa a p), dcb = b (a p - cb b q), dsb = b (dv - sb b q)."""
    (u, v, w), (du, dv, dw) = nu, dnu
    p = u * du + w * dw
    q = p + v * dv
    d_uw = a * p
    dU = b * q
    return Flow(2.0 * q, a * (f.ca * dw - f.sa * du), a * (du - f.ca * d_uw),
                a * (dw - f.sa * d_uw), b * (d_uw - f.cb * dU), b * (dv - f.sb * dU))


def flow_to_body(f: Flow, fx, fz):
    """R_f^b (fx, 0, fz) with R_f^b of eq 2.4."""
    return (f.cb * f.ca * fx - f.sa * fz, f.sb * fx, f.cb * f.sa * fx + f.ca * fz)


def hull_lift_drag(c: Plant, f: Flow, smooth: bool = False):
    """Drag and lift magnitudes (N) of eq 2.49, C_D = Cd |alpha| (eq 2.51), C_L eq 2.53."""
    abs_alpha = smooth_abs(f.alpha, 1e-3) if smooth else jnp.abs(f.alpha)
    drag = c.q_drag * f.U2 * abs_alpha
    lift = c.q_lift * f.U2 * lift_coefficient(f.alpha, c)
    return drag, lift


def dive_plane_pressure(c: Plant, U2):
    """1/2 rho U_r^2 A_dp C_dp of eq 2.101 (N per rad of deflection)."""
    return c.q_dp * U2


def dive_plane_force(c: Plant, f: Flow, delta):
    """Dive-plane force in {b} (eq 2.101): drag q delta^2, lift +q delta (delta>0: tail down)."""
    qd = dive_plane_pressure(c, f.U2)
    return flow_to_body(f, -qd * delta * delta, qd * delta), qd * delta * delta, qd * delta


def flow_to_body_lateral(f: Flow, fx, fy):
    """R_f^b (fx, fy, 0) with R_f^b of eq 2.4 (its y column is (-ca sb, cb, -sa sb))."""
    return (f.ca * (f.cb * fx - f.sb * fy), f.sb * fx + f.cb * fy, f.sa * (f.cb * fx - f.sb * fy))


def rudder_force(c: Plant, f: Flow, delta_r):
    """Rudder force in {b} (eq 2.101 rotated into the sideslip plane): drag q delta_r^2 along the
    flow, lift q delta_r along y_f (delta_r > 0: tail to starboard, nose to port).

    The vertical fins are the dive-planes' twins (coefficient C_dp, arm r_bdp) with their own
    area A_rudder: q_rudder = 1/2 rho A_rudder C_dp.
    """
    qd = c.q_rudder * f.U2
    return flow_to_body_lateral(f, -qd * delta_r * delta_r, qd * delta_r)
