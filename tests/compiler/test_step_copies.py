"""Copies of loop-carried arrays in the compiled time-step loop. A failure here is a speed
regression, not wrong physics.

XLA copies a carried array every step when its old value is still read after the new one is
written (a reader that is no ancestor of the writer). `rollout.step` orders the sample's branch
before the state is frozen (`record`) and derives `t_diverged` from the flags, so what is left
is inherent: the step counters (2), the three states the metrics read at t_k (theta, z, r_px),
the reference model's three states (each update reads the others) and the plane angle of the
step before (the plane-rate metrics), and the divergence flag.
"""
import functools

import jax
import jax.numpy as jnp
import pytest

from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params
from mmauv_jax.sim.rollout import simulate_batch
from mmauv_jax.xla import hlo_ops

pytestmark = pytest.mark.compiler_structure

CARRY_COPIES = 10


def test_step_loop_copies_only_the_carried_values_read_after_their_update():
    opts = default_options(t_end=2.0)
    params = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (4,) + x.shape), default_params())
    text = jax.jit(functools.partial(simulate_batch, opts=opts)).lower(params).compile().as_text()
    n = hlo_ops.step_loop_carry_copies(text)
    assert n <= CARRY_COPIES, (
        f"compile structure changed: {n} carried arrays copied per step (bound {CARRY_COPIES}): a "
        "reader of the pre-step state (sample, metrics, t_diverged) is no longer ordered before "
        "the state is written. This is a speed regression, not wrong physics.")
