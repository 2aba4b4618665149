"""Vectorisable sin/cos, atan2, atan, asin, tan, log and erf_inv written in jnp arithmetic (Cephes
algorithms; Giles for erf_inv).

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
* log (float64; log.c): y = 2^e m with m in [sqrt(1/2), sqrt(2)) from the bits, log m = t - t^2/2 +
  t^3 P(t)/Q(t) (degree 5/5, t = m - 1), plus e ln 2 in two parts. Within 1 ulp of libm.
* erf_inv (float64): M. Giles, "Approximating the erfinv function" (GPU Computing Gems, 2011),
  double precision: w = -log(1 - x^2), one polynomial in w - 3.125 (w < 6.25), sqrt(w) - 3.25
  (w < 16) or sqrt(w) - 5, times x; log1p(-x^2) by Cephes unity.c's rational for x^2 < sqrt(2) - 1,
  `log` above. The algorithm and coefficients of XLA's own float64 erf_inv, whose logarithm is a
  scalar libm call per element: within 2 ulp of it (tests/xla/test_vmath.py).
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


# log.c (float64)
_LOGP = (1.01875663804580931796e-4, 4.97494994976747001425e-1, 4.70579119878881725854e0,
         1.44989225341610930846e1, 1.79368678507819816313e1, 7.70838733755885391666e0)
_LOGQ = (1.0, 1.12873587189167450590e1, 4.52279145837532221105e1, 8.29875266912776603211e1,
         7.11544750618563894466e1, 2.31251620126765340583e1)
_LN2 = (0.693359375, -2.121944400546905827679e-4)  # ln 2 = hi + lo, e * hi exact
# unity.c log1p rational (float64)
_LOG1PP = (4.5270000862445199635215e-5, 4.9854102823193375972212e-1, 6.5787325942061044846969e0,
           2.9911919328553073277375e1, 6.0949667980987787057556e1, 5.7112963590585538103336e1,
           2.0039553499201281259648e1)
_LOG1PQ = (1.0, 1.5062909083469192043167e1, 8.3047565967967209469434e1, 2.2176239823732856465394e2,
           3.0909872225312059774938e2, 2.1642788614495947685003e2, 6.0118660497603843919306e1)
# Giles's double-precision erf_inv: w < 6.25, w < 16, w >= 16 (highest degree first)
_ERFINV1 = (-3.6444120640178196996e-21, -1.685059138182016589e-19, 1.2858480715256400167e-18,
            1.115787767802518096e-17, -1.333171662854620906e-16, 2.0972767875968561637e-17,
            6.6376381343583238325e-15, -4.0545662729752068639e-14, -8.1519341976054721522e-14,
            2.6335093153082322977e-12, -1.2975133253453532498e-11, -5.4154120542946279317e-11,
            1.051212273321532285e-09, -4.1126339803469836976e-09, -2.9070369957882005086e-08,
            4.2347877827932403518e-07, -1.3654692000834678645e-06, -1.3882523362786468719e-05,
            0.0001867342080340571352, -0.00074070253416626697512, -0.0060336708714301490533,
            0.24015818242558961693, 1.6536545626831027356)
_ERFINV2 = (2.2137376921775787049e-09, 9.0756561938885390979e-08, -2.7517406297064545428e-07,
            1.8239629214389227755e-08, 1.5027403968909827627e-06, -4.013867526981545969e-06,
            2.9234449089955446044e-06, 1.2475304481671778723e-05, -4.7318229009055733981e-05,
            6.8284851459573175448e-05, 2.4031110387097893999e-05, -0.0003550375203628474796,
            0.00095328937973738049703, -0.0016882755560235047313, 0.0024914420961078508066,
            -0.0037512085075692412107, 0.005370914553590063617, 1.0052589676941592334,
            3.0838856104922207635)
_ERFINV3 = (-2.7109920616438573243e-11, -2.5556418169965252055e-10, 1.5076572693500548083e-09,
            -3.7894654401267369937e-09, 7.6157012080783393804e-09, -1.4960026627149240478e-08,
            2.9147953450901080826e-08, -6.7711997758452339498e-08, 2.2900482228026654717e-07,
            -9.9298272942317002539e-07, 4.5260625972231537039e-06, -1.9681778105531670567e-05,
            7.5995277030017761139e-05, -0.00021503011930044477347, -0.00013871931833623122026,
            1.0103004648645343977, 4.8499064014085844221)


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


def _log64(y):
    """log y for finite normal float64 y > 0 (the Cephes algorithm of the module docstring)."""
    bits = jax.lax.bitcast_convert_type(y, jnp.uint64)
    m = jax.lax.bitcast_convert_type((bits & np.uint64(0x000FFFFFFFFFFFFF)) | np.uint64(0x3FF0000000000000),
                                     jnp.float64)  # in [1, 2)
    # the biased exponent as a float, exactly: its 11 bits as the low mantissa bits of 2^52
    e = jax.lax.bitcast_convert_type((bits >> np.uint64(52)) | np.uint64(0x4330000000000000),
                                     jnp.float64) - (2.0**52 + 1023.0)
    big = m > np.sqrt(2.0)
    m = jnp.where(big, 0.5 * m, m)
    e = jnp.where(big, e + 1.0, e)
    t = m - 1.0
    z = t * t
    r = t * (z * _horner(t, _LOGP) / _horner(t, _LOGQ)) - e * (-_LN2[1])
    return (t + (r - 0.5 * z)) + e * _LN2[0]


@jax.custom_jvp
def log(y):
    """Natural logarithm, elementwise, float64 (float32: jnp.log, which XLA vectorises): NaN
    below 0 and for NaN, -inf at 0, inf at inf; subnormal inputs are not reduced (inaccurate)."""
    y = _float(y)
    if _is32(y):
        return jnp.log(y)
    out = _log64(jnp.where((y > 0.0) & (y < np.inf), y, 1.0))
    out = jnp.where(y == 0.0, -np.inf, out)
    return jnp.where(y == np.inf, np.inf, jnp.where((y < 0.0) | jnp.isnan(y), np.nan, out))


@log.defjvp
def _log_jvp(primals, tangents):
    (y,), (dy,) = primals, tangents
    return log(y), dy / y


def erf_inv(x):
    """Inverse error function on [-1, 1], elementwise, float64 (float32: jax.lax.erf_inv, whose
    logarithm XLA vectorises); +-inf at +-1, NaN outside [-1, 1]. Not differentiable (it serves
    random draws)."""
    x = _float(x)
    if _is32(x):
        return jax.lax.erf_inv(x)
    sq = x * -x
    small = jnp.abs(sq) < _TAN_PI_8  # tan(pi/8) = sqrt(2) - 1: log1p's rational range
    z = sq * sq
    rational = sq + (z * -0.5 + (sq * z) * (_horner(sq, _LOG1PP) / _horner(sq, _LOG1PQ)))
    w = -jnp.where(small, rational, _log64(sq + 1.0))
    lt6, lt16 = w < 6.25, w < 16.0

    def coef(i):
        c = _ERFINV1[i]
        if i < len(_ERFINV2):
            c = jnp.where(lt6, c, _ERFINV2[i])
        if i < len(_ERFINV3):
            c = jnp.where(lt16, c, _ERFINV3[i])
        return c

    v = jnp.where(lt6, w - 3.125, jnp.sqrt(w) - jnp.where(lt16, 3.25, 5.0))
    p = coef(0)
    for i in range(1, len(_ERFINV1)):  # each branch's polynomial ends at its own degree
        step = coef(i) + p * v
        p = step if i < len(_ERFINV3) else jnp.where(lt16 if i < len(_ERFINV2) else lt6, step, p)
    out = jnp.where(jnp.abs(x) == 1.0, x * np.inf, p * x)
    return jnp.where(jnp.abs(x) > 1.0, np.nan, out)
