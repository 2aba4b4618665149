"""Fusion barriers for XLA:CPU: `make_stage` evaluates a function as one unit that XLA computes
once and does not re-fuse into every consumer (guarded by tests/compiler/test_transcendentals.py)."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.extend.core as jax_core
import jax.numpy as jnp

Stage = Callable[[Callable[[], Any]], Any]

# `jax.ad_checkpoint.checkpoint_name` of the values that reverse mode's checkpointed segments
# store per step instead of recomputing them in the backward pass (sim/checkpointed.py): the
# results of expensive scalar calls (the smooth saturation's fractional powers, libm `pow`)
SAVED = "saved_per_step"


def direct(fn):
    """The trivial stage: evaluate fn() in place."""
    return fn()


def make_stage(pred) -> Stage:
    """A `Stage`: stage(fn) == fn(), evaluated as one unit that XLA cannot fuse into its consumers.

    Why: XLA:CPU fuses elementwise producers into every consumer fusion, so a value that feeds many
    outputs of the step (the attitude trig, the relative flow, theta_d, ...) is recomputed in each
    of them, its transcendentals included, many times over (DESIGN.md "Numerics and speed";
    counts in benchmarks/RESULTS.md). `lax.optimization_barrier` does not survive the CPU
    pipeline, and an identity `lax.cond` is simplified away; a `lax.cond` whose taken branch
    computes fn() and whose other branch returns zeros does survive: its results are
    materialised once and read by every consumer.

    `pred` must be a traced boolean scalar that is always True and NOT batched (under `vmap` a
    batched predicate turns the cond into a select of both branches: still correct, but no
    barrier). The rollout uses `step index >= 0`. `pred = None` gives `direct`.
    Differentiable (cond has JVP and transpose rules), so gradients pass through unchanged.
    """
    if pred is None:
        return direct

    def stage(fn):
        # fn is traced ONCE, to a jaxpr (its closed-over tracers become the jaxpr's consts); the
        # taken branch evaluates that jaxpr. `lax.cond(pred, fn, zeros)` with the zeros shaped
        # by `jax.eval_shape(fn)` traced fn twice, and nested stages 4 times, which multiplied
        # the step's trace time.
        closed, out_shape = jax.make_jaxpr(fn, return_shape=True)()
        run = jax_core.jaxpr_as_fun(closed)

        def zeros():
            return [jnp.zeros(a.shape, a.dtype) for a in closed.out_avals]

        flat = jax.lax.cond(pred, run, zeros)
        return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(out_shape), flat)

    stage.pred = pred  # gate_of: functions whose derivative is staged make their own stage
    return stage


def gate_of(stage: Stage):
    """The predicate of a `make_stage` stage, None for `direct` (or any other callable)."""
    return getattr(stage, "pred", None)
