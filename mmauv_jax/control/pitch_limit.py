"""Largest pitch the actuators can hold, theta_max (eq 3.30-3.34), evaluated every step."""
from __future__ import annotations

import jax.numpy as jnp

from mmauv_jax.xla import vmath as vm


def theta_max(m_v, m_p, r_bg_z, r_ext, f_dp_max, r_dp_x, g):
    """Eq 3.31-3.34 with the mass at r_ext and the planes giving f_dp_max, rad.

    A_theta,max = g sqrt((m_v r_bg,z)^2 + (m_p r_ext)^2), phi = atan2(-m_v r_bg,z, -m_p r_ext) + pi/2,
    theta_max = asin(-f_dp_max r_bdp,x / A_theta,max) + phi. The sign-consistent extreme
    (DESIGN choice 4) is r_ext = -r_max (mass aft, nose-up) with the planes at +delta_max; then
    f_dp_max = 0 gives eq 3.30. The asin argument is clipped to [-1, 1].
    """
    amp = g * jnp.sqrt((m_v * r_bg_z) ** 2 + (m_p * r_ext) ** 2)
    phase = jnp.arctan2(-m_v * r_bg_z, -m_p * r_ext) + 0.5 * jnp.pi
    return _asin_clipped(-f_dp_max * r_dp_x / amp) + phase


def theta_max_constants(m_v, m_p, r_bg_z, r_ext, r_dp_x, g):
    """The per-run part of eq 3.31-3.34: (c, phi) with theta_max = asin(clip(c f_dp_max)) + phi.

    c = -r_bdp,x / A_theta,max and phi as in `theta_max`; computed once outside the time loop, so
    the step pays one asin instead of a sqrt, an atan2, a division and an asin.
    """
    amp = g * jnp.sqrt((m_v * r_bg_z) ** 2 + (m_p * r_ext) ** 2)
    phase = jnp.arctan2(-m_v * r_bg_z, -m_p * r_ext) + 0.5 * jnp.pi
    return -r_dp_x / amp, phase


def theta_max_step(f_dp_max, coef, phase):
    """theta_max of eq 3.34 from the constants of `theta_max_constants`, rad."""
    return _asin_clipped(f_dp_max * coef) + phase


def _asin_clipped(x):
    """asin(clip(x, -1, 1)) with finite gradients: 0 beyond +-1 (the double-where guard; a bare
    asin(clip) gives 0 * inf = NaN there, e.g. theta_max at U_r above ~1.6 m/s). Same values."""
    inside = jnp.abs(x) < 1.0
    return jnp.where(inside, vm.arcsin(jnp.where(inside, x, 0.0)), jnp.sign(x) * (0.5 * jnp.pi))
