"""Third-order depth reference model with velocity saturation (eq 3.53-3.55, Fossen eq 12.14).

As Fossen's refModel3: jerk = w^3 (r - x_d) - (2 zeta + 1) w^2 v_d - (2 zeta + 1) w a_d,
integrated with forward Euler at the controller rate, v_d clipped to +-v_max afterwards.
"""
from __future__ import annotations

import jax.numpy as jnp


def reference_step(x_d, v_d, a_d, r, omega, zeta, v_max, dt):
    """One controller step of the reference model (eq 3.53-3.55); returns (x_d, v_d, a_d) at t + dt."""
    jerk = omega**3 * (r - x_d) - (2.0 * zeta + 1.0) * omega**2 * v_d - (2.0 * zeta + 1.0) * omega * a_d
    x_n = x_d + dt * v_d
    v_n = jnp.clip(v_d + dt * a_d, -v_max, v_max)
    a_n = a_d + dt * jerk
    return x_n, v_n, a_n
