"""Vectorisable sin/cos, atan2, atan, asin and tan written in jnp arithmetic (Cephes algorithms).

Why: XLA:CPU lowers float64 sine, cosine and atan2 to scalar libm calls, one element at a time,
and those few calls per step took the largest share of the batched step's time (a profile in
benchmarks/RESULTS.md). These versions are plain multiplies, adds, one or two divisions and
selects, which XLA fuses and vectorises like the rest of the step (benchmarks/throughput.py
measures the gain). Accuracy: within 2 (sin/cos) and 3 (atan2) machine epsilons of numpy over
the tested ranges (tests/xla/test_vmath.py); NaN in, NaN out. Derivatives are the exact formulas (custom_jvp),
so gradients do not differentiate the polynomial or its branch selects.

Algorithms (S. L. Moshier, Cephes Math Library, sin.c / atan.c, public domain):
* sin/cos: n = round(x 2/pi), r = x - n pi/2 in three parts (Cody-Waite), r in [-pi/4, pi/4],
  sin and cos polynomials of r, the quadrant n mod 4 picks and signs them. Exact for the
  |x| < ~1e5 rad that occur here (pitch, roll, yaw, controller angles).
* atan2: t = min(|x|, |y|) / max(|x|, |y|) in [0, 1]; above tan(pi/8) the argument is reduced by
  (t - 1)/(t + 1) (offset pi/4); a rational approximation of degree 4/5 in t^2; then the octant.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.xla.stages import direct

# float64 (Cephes sin.c)
_DP = (7.85398125648498535156e-1, 3.77489470793079817668e-8, 2.69515142907905952645e-15)  # pi/4 split
_SIN64 = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
          -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1)
_COS64 = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
          2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2)
# float32 (Cephes sinf.c)
_DP32 = (0.78515625, 2.4187564849853515625e-4, 3.77489497744594108e-8)
_SIN32 = (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1)
_COS32 = (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)
# atan.c (float64) and atanf.c (float32)
_ATP = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
        -1.228866684490136173410e2, -6.485021904942025371773e1)
_ATQ = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
        4.853903996359136964868e2, 1.945506571482613964425e2)
_ATF = (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - fl(pi/2)
_TAN_PI_8 = 0.4142135623730950488


def _horner(z, coefs):
    acc = coefs[0]
    for c in coefs[1:]:
        acc = acc * z + c
    return acc


def _is32(x) -> bool:
    return jnp.result_type(x) == jnp.float32


def _float(x):
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.result_type(float))


@jax.custom_jvp
def _sin_cos_parts(x):
    """(sin r, cos r, quadrant) with x = r + n pi/2, |r| <= pi/4: the polynomial work.

    Its derivative is exact (dr = dx, so d sin r = cos r dx): the selects of `_from_parts`
    then give d sin x = cos x dx without differentiating the polynomials.
    """
    f32 = _is32(x)
    dp = _DP32 if f32 else _DP
    n = jnp.round(x * (2.0 / np.pi))
    # r = x - n pi/2, with pi/2 = 2 (DP1 + DP2 + DP3) and each product n * 2 DPi exact
    r = ((x - n * (2.0 * dp[0])) - n * (2.0 * dp[1])) - n * (2.0 * dp[2])
    z = r * r
    if f32:
        s = r + r * z * _horner(z, _SIN32)
        c = 1.0 - 0.5 * z + z * z * _horner(z, _COS32)
    else:
        s = r + r * z * _horner(z, _SIN64)
        c = 1.0 - 0.5 * z + z * z * _horner(z, _COS64)
    return s, c, n - 4.0 * jnp.floor(n * 0.25)


@_sin_cos_parts.defjvp
def _sin_cos_parts_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c, q = _sin_cos_parts(x)
    return (s, c, q), (c * dx, -s * dx, jnp.zeros_like(q))


def _from_parts(s, c, q):
    """(sin x, cos x) from `_sin_cos_parts`: the quadrant swaps and signs (selects only)."""
    swap = (q == 1.0) | (q == 3.0)
    sin = jnp.where(swap, c, s)
    cos = jnp.where(swap, s, c)
    return jnp.where(q >= 2.0, -sin, sin), jnp.where((q == 1.0) | (q == 2.0), -cos, cos)


def sin_cos_many(xs, stage=direct):
    """((sin x, cos x) for x in xs), elementwise; radians.

    `stage` (stages.make_stage) evaluates the polynomials of all of xs as one unit: each
    output needs both polynomials (the quadrant picks one), and XLA:CPU would otherwise
    recompute them in the fusion of every output.
    """
    parts = stage(lambda: tuple(_sin_cos_parts(_float(x)) for x in xs))
    return tuple(_from_parts(*p) for p in parts)


def sin_cos(x, stage=direct):
    """(sin x, cos x), elementwise; x any float shape, radians."""
    return sin_cos_many((x,), stage)[0]


def sin(x):
    return sin_cos(x)[0]


def cos(x):
    return sin_cos(x)[1]


def tan(x):
    """sin x / cos x (one division)."""
    s, c = sin_cos(x)
    return s / c


@jax.custom_jvp
def atan2(y, x):
    """Four-quadrant arctangent, elementwise (numpy's arctan2 convention; atan2(0, 0) = 0)."""
    y, x = jnp.asarray(y), jnp.asarray(x)
    dtype = jnp.result_type(y, x, float)
    y, x = y.astype(dtype), x.astype(dtype)
    f32 = _is32(y)
    ax, ay = jnp.abs(x), jnp.abs(y)
    mn, mx = jnp.minimum(ax, ay), jnp.maximum(ax, ay)
    upper = mn > _TAN_PI_8 * mx  # t > tan(pi/8): reduce by (t - 1)/(t + 1), offset pi/4
    num = jnp.where(upper, mn - mx, mn)
    den = jnp.where(upper, mn + mx, mx)
    t = num / jnp.where(den == 0.0, 1.0, den)
    z = t * t
    if f32:
        a = t + t * z * _horner(z, _ATF)
        a = jnp.where(upper, a + np.float32(np.pi / 4), a)
    else:
        a = t + t * (z * _horner(z, _ATP) / _horner(z, (1.0,) + _ATQ))
        a = jnp.where(upper, a + (0.5 * _MOREBITS + np.pi / 4), a)
    # octant: |y| > |x| -> pi/2 - a; x < 0 -> pi - a; sign of y
    a = jnp.where(ay > ax, (np.pi / 2 + _MOREBITS) - a, a)
    a = jnp.where(x < 0.0, (np.pi + 2.0 * _MOREBITS) - a, a)
    return jnp.where(y < 0.0, -a, a)


@atan2.defjvp
def _atan2_jvp(primals, tangents):
    (y, x), (dy, dx) = primals, tangents
    out = atan2(y, x)
    r2 = x * x + y * y
    safe = jnp.where(r2 > 0.0, r2, 1.0)
    return out, jnp.where(r2 > 0.0, (x * dy - y * dx) / safe, 0.0)


def arctan(x):
    """atan x, elementwise."""
    x = jnp.asarray(x)
    return atan2(x, jnp.ones_like(x))


def arcsin(x):
    """asin x for |x| <= 1 (NaN outside), as atan2(x, sqrt(1 - x^2))."""
    x = jnp.asarray(x)
    return atan2(x, jnp.sqrt((1.0 - x) * (1.0 + x)))
