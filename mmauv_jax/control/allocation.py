"""Closed-loop pitch control with weighted allocation between the moving mass and the planes.

The thesis's laws (s3.2-3.3) are open-loop and run in parallel, so a weighted split is not
possible with them (s5.4). Here one pitch controller computes a moment demand

    tau_d = g m_v r_bg,z sin(theta_d) + K_p (theta_d - theta) - K_d q

(the hull's restoring moment at theta_d, eq 3.22-3.24 with the mass centred, plus PD feedback)
and splits it: the mass takes w(U_r) tau_d with w = 1 / (1 + (U_r / U_blend)^2), i.e. all of it at
rest and less as the planes gain authority with U_r^2; the planes take the rest. Both are
saturated (mass moment m_p g r_max cos(theta), plane moment |k_dp| delta_max) and what one cannot
give is handed back to the other. The mass moment -m_p g r cos(theta) gives r_d, the plane moment
k_dp delta (k_dp = -r_bdp,x 1/2 rho U_r^2 A_dp C_dp) gives delta. With the mass alone (w = 1, no
planes) this is pitch feedback for the MMA, which the thesis's conclusion recommends for
currents at low speed.
"""
from __future__ import annotations

import jax.numpy as jnp

from mmauv_jax.xla import vmath as vm


def mma_weight(U2, u_blend):
    """w(U_r) = 1 / (1 + U_r^2 / U_blend^2): the mass's share of the pitch moment."""
    return 1.0 / (1.0 + U2 / (u_blend * u_blend))


def allocate(tau_d, weight, cap_mma, cap_dp):
    """Split tau_d into (tau_mma, tau_dp) within |tau_mma| <= cap_mma, |tau_dp| <= cap_dp."""
    tau_mma = jnp.clip(weight * tau_d, -cap_mma, cap_mma)
    tau_dp = jnp.clip(tau_d - tau_mma, -cap_dp, cap_dp)
    tau_mma = jnp.clip(tau_d - tau_dp, -cap_mma, cap_mma)
    return tau_mma, tau_dp


def pitch_moment_demand(theta_d, theta, q, m_v, r_bg_z, g, kp, kd):
    """tau_d of the module docstring, N m."""
    return g * m_v * r_bg_z * vm.sin(theta_d) + kp * (theta_d - theta) - kd * q


def mass_position_for_moment(tau_mma, cos_theta, m_p, g, r_max):
    """r_d with -m_p g r_d cos(theta) = tau_mma, inside the stroke (m); cos(theta) as measured."""
    return jnp.clip(-tau_mma / (m_p * g * cos_theta), -r_max, r_max)
