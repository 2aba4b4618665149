"""Dive-plane control laws: explicit steady-state law (eq 3.20-3.27) and pitch PD.

The explicit law uses the identity A_theta sin(theta - phi_theta) = g (m_p r_bp,x cos(theta)
+ m_v r_bg,z sin(theta)) of eq 3.22-3.24, i.e. the plane moment that balances the restoring
moment at theta. DESIGN.md: the plane term's sign in eq 3.21 is a misprint that cancels against
eq 3.23; with the plane moment -r_bdp,x q delta of eq 2.101 the law is eq 3.27 as printed.
"""
from __future__ import annotations

import jax.numpy as jnp

from mmauv_jax.xla import vmath as vm

_EPS = 1e-9


def restoring_moment_needed(theta, r_x, m_v, m_p, r_bg_z, g):
    """A_theta(r) sin(theta - phi_theta(r)) (eq 3.22-3.24): moment to hold theta, N m."""
    s, c = vm.sin_cos(theta)
    return g * (m_p * r_x * c + m_v * r_bg_z * s)


def phase(r_x, m_v, m_p, r_bg_z):
    """phi_theta(r) of eq 3.22-3.24, rad: the pitch the restoring moment alone holds (theta = phi_theta)."""
    return vm.atan2(-m_p * r_x, m_v * r_bg_z)


def plane_authority(q_dp, r_dp_x):
    """Pitch moment per rad of deflection, -r_bdp,x 1/2 rho U^2 A_dp C_dp (the plane moment
    -r_bdp,x q delta of eq 2.101), guarded near U_r = 0."""
    k = -r_dp_x * q_dp
    return jnp.where(jnp.abs(k) < _EPS, jnp.where(k < 0, -_EPS, _EPS), k)


def explicit_law(theta_d, r_x, q_dp, r_dp_x, m_v, m_p, r_bg_z, g):
    """delta_dp,d of eq 3.27 (before saturation), rad."""
    return restoring_moment_needed(theta_d, r_x, m_v, m_p, r_bg_z, g) / plane_authority(q_dp, r_dp_x)


def pd_moment(theta_d, theta, q, kp, kd):
    """Pitch PD moment demand K_p (theta_d - theta) - K_d q, N m."""
    return kp * (theta_d - theta) - kd * q
