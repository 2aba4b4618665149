"""Surge velocity PI controller (eq 3.1-3.5)."""
from __future__ import annotations

import jax
import jax.numpy as jnp

# widths of the logistic gates of the smooth anti-windup (tuning only, DESIGN.md choice 17)
_GATE_THRUST_N, _GATE_E_U = 0.01, 1e-3  # N, m/s


def surge_gains(m_v, omega_u):
    """K_p,u = m_v omega_u^2 (eq 3.2), K_i,u = K_p,u / 10 (eq 3.3)."""
    kp = m_v * omega_u**2
    return kp, 0.1 * kp


def surge_thrust(kp, ki, u_ref, u, u_int):
    """F_u = K_p,u e_u + K_i,u u_int (eq 3.4); returns (F_u, e_u), with u_int' = e_u (eq 3.5)."""
    e_u = u_ref - u
    return kp * e_u + ki * u_int, e_u


def antiwindup_rate(e_u, thrust_cmd, thrust_min, thrust_max, smooth: bool = False):
    """u_int' with conditional integration (anti-windup): e_u, except 0 while the PI command
    is beyond a thruster limit and e_u would drive it further (Astrom & Hagglund), m/s.
    `smooth` (gradient tuning): the on/off switch becomes a product of logistic gates (widths
    0.01 N and 1e-3 m/s), as the depth integrator's limiters do."""
    if smooth:
        sig = jax.nn.sigmoid
        winding = (sig((thrust_cmd - thrust_max) / _GATE_THRUST_N) * sig(e_u / _GATE_E_U)
                   + sig((thrust_min - thrust_cmd) / _GATE_THRUST_N) * sig(-e_u / _GATE_E_U))
        return (1.0 - winding) * e_u
    winding = ((thrust_cmd >= thrust_max) & (e_u > 0)) | ((thrust_cmd <= thrust_min) & (e_u < 0))
    return jnp.where(winding, 0.0 * e_u, e_u)
