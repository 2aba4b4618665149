"""Ocean current: constant, or scaled by a depth profile (environment.current_profile).

The profile is a static tuple of (depth m, factor) points, depths strictly increasing: the
current at depth z is environment.current_ned times the piecewise-linear interpolation of the
factors, constant beyond the end points (Fossen 2021 s8.3: a current as a function of depth).
Without a profile the current is the constant vector (the program of a constant current).
"""
from __future__ import annotations

import jax.numpy as jnp


def depth_factor(z, profile):
    """The profile's factor at depth z (m): f_0 + sum_i slope_i (clip(z, z_i, z_i+1) - z_i), a
    branch-free piecewise-linear interpolation over the static points, constant outside them."""
    out = profile[0][1] + 0.0 * z
    for (za, fa), (zb, fb) in zip(profile[:-1], profile[1:]):
        out = out + (fb - fa) / (zb - za) * (jnp.clip(z, za, zb) - za)
    return out


def current_at(current_ned: tuple, z, profile):
    """The current (3 x (), NED, m/s) at depth z: current_ned, scaled by the profile if any."""
    if not profile:
        return current_ned
    s = depth_factor(z, profile)
    return tuple(s * v for v in current_ned)
