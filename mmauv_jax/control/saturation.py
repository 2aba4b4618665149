"""Saturation functions: hard clipping and the smooth saturation of eq 4.39-4.43.

`saturate` switches between the two: the smooth form is what gradient-based tuning uses in
place of a hard clip (Options.smooth), so that a saturated actuator still passes a gradient.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.ad_checkpoint import checkpoint_name
from jax.custom_derivatives import SymbolicZero

from mmauv_jax.xla.stages import SAVED


def _smooth_saturation_parts(x, x_lim, order):
    """(value, d value / dx) of eq 4.39 (see `smooth_saturation`); the value's operations are
    those of the plain formula, so its results are the same bits."""
    two_o = 2 * order
    ratio = jnp.abs(x) / x_lim
    big = ratio > 1.0
    inv = jnp.where(big, 1.0 / jnp.where(big, ratio, 1.0), 1.0)
    small_form = x / (1.0 + jnp.where(big, 1.0, ratio) ** two_o) ** (1.0 / two_o)
    big_form = jnp.sign(x) * x_lim / (1.0 + inv**two_o) ** (1.0 / two_o)
    out = jnp.where(big, big_form, small_form)
    # The derivative from the value, so that the powers have one reader (XLA:CPU copies a
    # producer into each reader). With p = q^(1/n), q = 1 + r^n, n = 2o: d/dx of x / p is
    # 1 / (p q) = (out / x) (1 - (out / x_lim)^n); of sign(x) x_lim / p (i = x_lim/|x|):
    # i^(n+1) / (p q) = (i |out| / x_lim)^(n+1). Integer powers only.
    zero = x == 0.0
    slope = jnp.where(zero, 1.0, out / jnp.where(zero, 1.0, x))
    d_small = slope * (1.0 - (out / x_lim) ** two_o)
    d_big = (inv * jnp.abs(out) / x_lim) ** (two_o + 1)
    return out, jnp.where(big, d_big, d_small)


@functools.partial(jax.custom_jvp, nondiff_argnums=(2,))
def smooth_saturation(x, x_lim, order=2):
    """Eq 4.39: x / (1 + (x/x_lim)^(2o))^(1/(2o)); tends to a hard clip as o -> inf.

    Written so that large |x| neither overflows nor loses the limit: for |x| > x_lim it uses
    the equivalent sign(x) x_lim / (1 + (x_lim/x)^(2o))^(1/(2o)).
    Its derivative is written out (`_smooth_saturation_parts`): autodiff of the fractional
    power adds a `pow` per form (a scalar libm call on XLA:CPU) to the gradient's recomputation.
    """
    return _smooth_saturation_parts(x, x_lim, order)[0]


def _smooth_saturation_jvp(order, primals, tangents):
    (x, x_lim), (dx, dlim) = primals, tangents
    out, d_dx = _smooth_saturation_parts(x, x_lim, order)
    # stored per step by reverse mode's segments, so their pows are not computed again
    out, d_dx = checkpoint_name(out, SAVED), checkpoint_name(d_dx, SAVED)
    parts = []
    if type(dx) is not SymbolicZero:
        parts.append(d_dx * dx)
    if type(dlim) is not SymbolicZero:
        # degree-1 homogeneous in (x, x_lim): x ds/dx + x_lim ds/dx_lim = s
        parts.append((out - x * d_dx) / x_lim * dlim)
    tangent = functools.reduce(jnp.add, parts) if parts else jnp.zeros_like(out)
    return out, tangent


# symbolic zeros: a limit that is a constant (the usual case) costs no tangent work
smooth_saturation.defjvp(_smooth_saturation_jvp, symbolic_zeros=True)


def smooth_saturation_range(x, x_min, x_max, order=2):
    """Eq 4.41-4.43: the smooth saturation between x_min and x_max."""
    avg = 0.5 * (x_max + x_min)
    half = 0.5 * (x_max - x_min)
    return smooth_saturation(x - avg, half, order) + avg


def saturate(x, x_lim, smooth: bool = False, order: int = 3):
    """Clip x to [-x_lim, x_lim]; the smooth eq 4.39 when `smooth`."""
    if smooth:
        return smooth_saturation(x, x_lim, order)
    return jnp.clip(x, -x_lim, x_lim)
