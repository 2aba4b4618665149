"""Moving-mass controller (eq 3.7, 3.12-3.19).

Gains follow the pole-placement box under eq 3.19 with the MOVED mass m_p (DESIGN choice 1):
with m_v the closed-loop pole of the 1 kg mass sits near -600 rad/s and explicit integration
at dt = 0.01 s diverges. The derivative term is -K_d v_bp,x (stabilising; eq 3.18 prints +).
"""
from __future__ import annotations

import jax.numpy as jnp

from mmauv_jax.xla import vmath as vm


def pole_placement(mass, omega_b, zeta):
    """PD gains of the box under eq 3.19 (Fossen s15.3, k = d = 0): (K_p, K_d)."""
    omega_n = omega_b / jnp.sqrt(1.0 - 2.0 * zeta**2 + jnp.sqrt(4.0 * zeta**4 - 4.0 * zeta**2 + 2.0))
    return mass * omega_n**2, 2.0 * zeta * omega_n * mass


def theta_max_mma(m_v, m_p, r_max, r_bg_z):
    """Largest pitch the mass can hold alone, eq 3.14/3.30 with the nose-up extreme, rad."""
    return jnp.arctan((m_p / m_v) * r_max / r_bg_z)


def mass_reference(theta_d, theta_max, m_v, m_p, r_bg_z, saturate):
    """r_bp,x,d = -(1/sigma_p) r_bg,z tan(sat(theta_d, +-theta_max)) (eq 3.16-3.17), m."""
    theta_bar = saturate(theta_d, theta_max)
    return -(m_v / m_p) * r_bg_z * vm.tan(theta_bar)


def mass_force(r_d, r_x, v_x, kp, kd, m_p, g, down):
    """tau_p of eq 3.19: gravity compensation -R_n^b f_gp (eq 3.7) plus the PD along x_b."""
    fx = kp * (r_d - r_x) - kd * v_x
    return (-m_p * g * down[0] + fx, -m_p * g * down[1], -m_p * g * down[2])
