"""The random streams of a run: every model that draws random numbers has a key of its own.

All streams come from the run's seed (`sensors.seed`): step k's key is fold_in(key(seed), k).
The sensors' white noise and depth/pitch drift drives are drawn from that step key itself (so
their bits are those of the first sensor model); every other stream folds its own tag into it,
fold_in(step key, tag), and the tags below are distinct, so no two streams share a draw. A new
stream takes a new tag here, never one in use.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

SENSORS = None  # the step key itself: white noise of depth, pitch, q, u; depth/pitch drift drives
IMU_DRIFT = 1  # pitch-rate and surge-speed Gauss-Markov drift drives (control/sensors.py)
CURRENT = 2  # Gauss-Markov speed and direction of the current (model/currents.py)

TAGS = {"sensors": SENSORS, "imu_drift": IMU_DRIFT, "current": CURRENT}


def step_key(seed, k, tag):
    """The key of stream `tag` (None or an int of TAGS) at step k for one run's integer seed."""
    key = jax.random.fold_in(jax.random.key(seed), k)
    return key if tag is None else jax.random.fold_in(key, tag)


def normals(seed, k, n: int, tag, dtype):
    """n standard normals of step k from stream `tag`, for each run: a tuple of n arrays shaped
    like `seed` (() per run, (B,) in a batch: a vmap over the flattened runs); k is the step
    index (an integer, the same for the batch)."""
    shape = jnp.shape(seed)
    flat = jnp.ravel(seed).astype(jnp.uint32)
    draws = jax.vmap(lambda s: jax.random.normal(step_key(s, k, tag), (n,), dtype))(flat)
    return tuple(draws[:, j].reshape(shape) for j in range(n))
