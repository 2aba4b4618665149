"""Time loops for reverse-mode gradients of long rollouts: checkpointed segments sized from the horizon.

`rollout_sums(params, opts, integrand, zeros)` runs the closed loop of `rollout.step` over the
horizon and sums `integrand(carry, obs, params, consts)` (a pytree of () per-run values, the
pre-step carry and the step's Observation) over every step, without metric accumulators or
traces; any objective built on the rollout (tuning, fitting, design) differentiates it with
`jax.grad` / `jax.value_and_grad` / `jax.vjp`, under `jax.vmap` over runs if it likes.
`checkpointed_loop(body, state, n_steps, plan)` is the loop alone, for any `body(state) -> state`.

Memory and time of reverse mode (DESIGN.md "Gradients with checkpointed segments"): the forward
pass stores one state per segment of `plan.segment` steps; the backward pass recomputes one
segment at a time, storing that segment's residuals (every intermediate the transpose reads, a
few hundred values per step and run), and transposes it. A short segment keeps those residuals
in cache: with 200-step segments the backward pass was bound by the memory traffic of its
residuals (benchmarks/RESULTS.md, "Reverse mode"). So the default is `SEGMENT` = 20 steps, and
reverse mode costs one forward pass, one recomputation and the transpose. A segment's checkpoint
also stores, at every step, the values named `stages.SAVED` (`POLICY`: the smooth saturation's
value and derivative, whose libm `pow` is the costliest scalar call of the step), so the
recomputation skips them. Past `MAX_SEGMENTS`
segments the plan nests a second level (`plan.group` segments per outer checkpoint, about
sqrt(n_segments)): the stored states drop to ~2 sqrt(n_segments) for one more recomputation.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import Options
from mmauv_jax.config.params import Params
from mmauv_jax.sim import rollout
from mmauv_jax.xla.setup import check_dtype
from mmauv_jax.xla.stages import SAVED

SEGMENT = 20  # steps per checkpointed segment: its residuals stay in cache in the backward pass
MAX_SEGMENTS = 1 << 16  # one level up to this many stored states (~0.3 KB per run each)
# what a segment's checkpoint stores besides its first state: the values named `stages.SAVED`
# at every step (None: nothing, every value is recomputed)
POLICY = jax.checkpoint_policies.save_only_these_names(SAVED)


class SegmentPlan(NamedTuple):
    """How a loop of n steps is checkpointed: `segment` steps per innermost checkpoint (the
    residuals of that many steps are live at once in the backward pass), `group` segments per
    outer checkpoint (1: one level; >1: two levels, one more forward recomputation)."""

    segment: int
    group: int = 1


def segment_plan(n_steps: int, segment: int | None = None,
                 max_segments: int = MAX_SEGMENTS) -> SegmentPlan:
    """The plan for `n_steps`: segments of `segment` (default `SEGMENT`) steps, clipped to the
    horizon; one level while n_steps / segment <= max_segments, else two levels with groups of
    ceil(sqrt(n_segments)) segments (stored states ~2 sqrt(n_segments) instead of n_segments)."""
    n_steps = int(n_steps)
    seg = SEGMENT if segment is None else int(segment)
    if n_steps < 1 or seg < 1 or max_segments < 1:
        raise ValueError(f"segment_plan: n_steps {n_steps}, segment {seg}, max_segments "
                         f"{max_segments} must be >= 1")
    seg = min(seg, n_steps)
    n_seg = -(-n_steps // seg)
    if n_seg <= max_segments:
        return SegmentPlan(seg, 1)
    return SegmentPlan(seg, math.isqrt(n_seg - 1) + 1)


def _chunked(run: Callable[[Any, int], Any], state, n: int, length: int, policy=None):
    """`run(state, n)` as n // length `jax.checkpoint`-ed calls of run(., length) in a scan, then
    one checkpointed call for the remainder: reverse mode stores the state before each call
    (and what `policy` saves inside it)."""
    n_seg, rem = divmod(n, length)
    if n_seg:
        seg = jax.checkpoint(lambda s: run(s, length), prevent_cse=False, policy=policy)
        state, _ = jax.lax.scan(lambda s, _: (seg(s), None), state, None, length=n_seg)
    if rem:
        # outside a scan: prevent_cse keeps XLA from merging the recomputation with the forward
        state = jax.checkpoint(lambda s: run(s, rem), policy=policy)(state)
    return state


def checkpointed_loop(body: Callable[[Any], Any], state, n_steps: int,
                      plan: SegmentPlan | None = None):
    """`body` applied `n_steps` times to `state` (any pytree; the body keeps its structure),
    checkpointed by `plan` (default `segment_plan(n_steps)`). Values equal a plain scan's."""
    plan = segment_plan(n_steps) if plan is None else plan

    def steps(s, m):
        return jax.lax.scan(lambda c, _: (body(c), None), s, None, length=m)[0]

    if plan.group <= 1:
        return _chunked(steps, state, n_steps, plan.segment, POLICY)
    # the per-step SAVED values only inside a group (its recomputation stores them), so that
    # two levels keep their memory ~2 sqrt(n_segments) states
    inner = lambda s, m: _chunked(steps, s, m, plan.segment, POLICY)  # noqa: E731
    return _chunked(inner, state, n_steps, plan.segment * plan.group)


def rollout_sums(params: Params, opts: Options, integrand: Callable, zeros,
                 plan: SegmentPlan | None = None):
    """(sums, carry at t_end) of ONE run: `integrand(carry, obs, params, consts)` summed over the
    steps k = 0 .. n_steps - 1 of `rollout.step`'s closed loop, starting from `zeros` (the
    integrand's pytree structure, dtype `opts.jnp_dtype`). `carry` is the pre-step
    `rollout.Carry` (its `k`, state `x`, `diverged`), `obs` the step's `trace.Observation`
    (measurement, controls, controller outputs), `consts` the run's `rollout.Consts`.

    No metric accumulators, no trace: the loop carries only the state and the sums. A diverged
    run is frozen by `rollout.step`; weight the integrand by `~carry.diverged` to stop summing
    it. The carry at t_end holds `diverged`, `t_diverged` and the final state. Differentiable
    w.r.t. every leaf of `params`; `plan` decides memory and recomputation (module doc).
    """
    check_dtype(opts)
    consts = rollout.prepare(params, opts)
    carry = rollout.initial_carry(params, consts, opts, with_metrics=False)

    def body(st):
        cr, sums = st
        nxt, obs = rollout.step(cr, params, consts, opts)
        d = integrand(cr, obs, params, consts)
        return nxt, jax.tree_util.tree_map(jnp.add, sums, d)

    carry, sums = checkpointed_loop(body, (carry, zeros), opts.n_steps, plan)
    return sums, carry
