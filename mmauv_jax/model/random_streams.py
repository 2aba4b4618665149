"""The random streams of a run: every model that draws random numbers has a key of its own.

All streams come from the run's seed (`sensors.seed`): step k's key is fold_in(key(seed), k).
The sensors' white noise and depth/pitch drift drives are drawn from that step key itself (so
their bits are those of the first sensor model); every other stream folds its own tag into it,
fold_in(step key, tag), and the tags below are distinct, so no two streams share a draw. A new
stream takes a new tag here, never one in use.

Draw j of a stream is `jax.random.normal(key, (n,))[j]` (JAX's default threefry2x32 keys,
partitionable bits: the hash of the counter (0, j); the uniform of its 64 (float64) or 32
(float32) bits; sqrt(2) erf_inv of it). `normals` computes these numbers with the hash applied
to the runs' keys elementwise, the runs as the arrays' only axis, instead of a vmap over the runs
of (n,)-shaped draws: the same bits and uniforms, vectorised across runs; the float64 erf_inv is
`xla/vmath.py`'s (XLA's own calls libm's scalar log per element), so a float64 normal is
jax.random.normal's within 2 ulp (equal in ~99.4 % of draws), a float32 one is equal (cost:
benchmarks/rng_cost.py). A draw whose scale is 0 in every run of a call is not drawn.
"""
from __future__ import annotations

import functools
import operator

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.random import threefry2x32_p

from mmauv_jax.xla import vmath

SENSORS = None  # the step key itself: white noise of depth, pitch, q, u; depth/pitch drift drives
IMU_DRIFT = 1  # pitch-rate and surge-speed Gauss-Markov drift drives (control/sensors.py)
CURRENT = 2  # Gauss-Markov speed and direction of the current (model/currents.py)

TAGS = {"sensors": SENSORS, "imu_drift": IMU_DRIFT, "current": CURRENT}


def step_key(seed, k, tag):
    """The key of stream `tag` (None or an int of TAGS) at step k for one run's integer seed
    (a JAX key: the definition `normals` computes without building it)."""
    key = jax.random.fold_in(jax.random.key(seed), k)
    return key if tag is None else jax.random.fold_in(key, tag)


def _hash(key, count):
    """threefry2x32 of the counter (0, count) under key = (k1, k2): the two output words."""
    k1, k2 = key
    # the primitive wants four operands of one shape, batched alike under vmap (jnp.zeros_like of
    # a batched value is not batched): zeros computed from all of them (XLA folds them away)
    zero = k1 * np.uint32(0) + k2 * np.uint32(0) + count * np.uint32(0)
    return tuple(threefry2x32_p.bind(k1 + zero, k2 + zero, zero, count + zero))


def _raw_step_key(seed, k, tag):
    """`step_key` as its two uint32 words, each shaped like `seed`: key(seed) = (0, seed),
    fold_in(key, d) = the hash of (0, d) under key."""
    s = jnp.asarray(seed).astype(jnp.uint32)
    key = _hash((s * np.uint32(0), s), jnp.asarray(k).astype(jnp.uint32))
    return key if tag is None else _hash(key, np.uint32(tag))


def _normal(bits, dtype, erf_inv=vmath.erf_inv):
    """jax.random.normal's value from the hash words of one draw: the uniform on [nextafter(-1,
    0), 1) of the top mantissa bits (64 bits in float64, the xor of the words in float32), then
    sqrt(2) erf_inv (the operations of `jax.random.uniform` and `jax.random.normal`; erf_inv:
    `vmath.erf_inv`, within 2 ulp of `jax.lax.erf_inv` in float64, the same in float32)."""
    b1, b2 = bits
    dtype = np.dtype(dtype)
    if dtype == np.float64:
        word = (b1.astype(jnp.uint64) << np.uint64(32)) | b2.astype(jnp.uint64)
        mant = (word >> np.uint64(64 - 52)) | np.array(1.0, dtype).view(np.uint64)
    else:
        mant = ((b1 ^ b2) >> np.uint32(32 - 23)) | np.array(1.0, dtype).view(np.uint32)
    floats = jax.lax.bitcast_convert_type(mant, dtype) - jnp.array(1.0, dtype)
    lo = np.nextafter(np.array(-1.0, dtype), np.array(0.0, dtype), dtype=dtype)
    hi = np.array(1.0, dtype)
    u = jax.lax.max(jnp.asarray(lo), floats * (hi - lo) + lo)
    return np.array(np.sqrt(2), dtype) * erf_inv(u)


def normals(seed, k, n: int, tag, dtype, scales=None):
    """n standard normals of step k from stream `tag`, for each run: a tuple of n arrays shaped
    like `seed` (() per run, (B,) in a batch); k is the step index (an integer, the same for the
    batch). With `scales` (n arrays, the factors the caller multiplies the draws by), draw j is
    computed only where scales[j] is non-zero in some run (a `lax.cond` on the whole call) and
    is 0 otherwise, the stream's key only where one draw is: a model on at sigma 0 draws
    nothing, and its results are the same."""
    dtype = np.dtype(dtype)

    def draws(active):
        key = _raw_step_key(seed, k, tag)
        zero = jnp.zeros(jnp.shape(key[0]), dtype)
        return tuple(jax.lax.cond(on, lambda j=j: _normal(_hash(key, np.uint32(j)), dtype), lambda: zero)
                     if on is not None else _normal(_hash(key, np.uint32(j)), dtype)
                     for j, on in enumerate(active))

    if scales is None:
        return draws((None,) * n)
    active = tuple(jnp.any(jnp.asarray(scale) != 0) for scale in scales)
    zeros = tuple(jnp.zeros(jnp.shape(seed), dtype) for _ in range(n))
    return jax.lax.cond(functools.reduce(operator.or_, active), lambda: draws(active), lambda: zeros)
