"""The checkpointed time loop (sim/checkpointed.py): plans, values and gradients equal a plain
scan's for one and two levels with remainders, and a loss rollout's sum equals the rollout's
own metric."""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mmauv_jax as mm
from mmauv_jax.control.saturation import smooth_saturation
from mmauv_jax.sim import checkpointed as ck
from mmauv_jax.sim.rollout import simulate


def test_segment_plan_from_the_horizon():
    assert ck.segment_plan(60_000) == ck.SegmentPlan(ck.SEGMENT, 1)
    assert ck.segment_plan(7) == ck.SegmentPlan(7, 1)  # clipped to the horizon
    assert ck.segment_plan(1000, 30) == ck.SegmentPlan(30, 1)
    # 1000 / 10 = 100 segments > 50: two levels, groups of ceil(sqrt(100)) = 10 segments
    assert ck.segment_plan(1000, 10, max_segments=50) == ck.SegmentPlan(10, 10)
    assert ck.segment_plan(1001, 10, max_segments=50) == ck.SegmentPlan(10, 11)  # 101 segments
    with pytest.raises(ValueError, match="segment 0"):
        ck.segment_plan(100, 0)


def _toy(theta, plan, n=103):
    """A damped nonlinear oscillator driven by theta, the sum of x^2 over the steps; with a
    smooth saturation, whose value and derivative are named `stages.SAVED` (stored per step)."""

    def body(s):
        x, v, acc = s
        a = -theta[0] * jnp.sin(x) - theta[1] * v + smooth_saturation(theta[1] * x, 0.4, 3)
        return x + 0.01 * v, v + 0.01 * a, acc + x * x

    s0 = (jnp.asarray(1.0), jnp.asarray(0.0), jnp.asarray(0.0))
    if plan is None:
        return jax.lax.scan(lambda s, _: (body(s), None), s0, None, length=n)[0][2]
    return ck.checkpointed_loop(body, s0, n, plan)[2]


@pytest.mark.parametrize("plan", [ck.SegmentPlan(10, 1), ck.SegmentPlan(7, 3), ck.SegmentPlan(103, 1),
                                  ck.SegmentPlan(1, 1)])
def test_loop_equals_plain_scan_values_and_gradients(plan):
    theta = jnp.array([2.0, 0.3])
    ref, g_ref = jax.value_and_grad(_toy)(theta, None)
    val, g = jax.jit(jax.value_and_grad(_toy), static_argnums=1)(theta, plan)
    np.testing.assert_allclose(val, ref, rtol=1e-14)
    np.testing.assert_allclose(g, g_ref, rtol=1e-12)
    assert abs(float(g[0])) > 1e-3  # a real gradient


@pytest.mark.parametrize("plan", [ck.SegmentPlan(10, 1), ck.SegmentPlan(7, 3)])
def test_saved_values_are_stored_per_step_not_recomputed(plan):
    """`checkpointed.POLICY`: the SAVED values (value and derivative of the saturation) are
    residuals of the segments' loop, one per step of the horizon (one level) or of a group's
    recomputation (two levels: the outer checkpoint stores states only)."""
    from jax._src.ad_checkpoint import saved_residuals

    shapes = [aval.shape for aval, _ in saved_residuals(lambda th: _toy(th, plan), jnp.array([2.0, 0.3]))]
    if plan.group == 1:  # 103 steps: 10 segments x 10 steps, value and derivative, + remainder
        assert shapes.count((10, 10)) == 2 and shapes.count((3,)) >= 2
    else:  # 4 groups of 21 steps + 19: the outer level keeps states (and scalars) only
        assert max(len(sh) for sh in shapes) == 1 and (4,) in shapes


def _ise(p, opts, plan):
    integrand = lambda cr, obs, pp, consts: (obs.out.e_z * obs.out.e_z * opts.dt,)  # noqa: E731
    (ise,), carry = ck.rollout_sums(p, opts, integrand, (jnp.zeros((), opts.jnp_dtype),), plan)
    return ise, carry


def test_rollout_sums_equal_the_metric():
    # 3 s = 300 steps in 15 segments. The gradients through the plans: the toy loop test above;
    # through the real rollout: tests/tune/test_tune.py (reverse mode vs central differences)
    opts = mm.default_options(t_end=3.0, dtype="float64")
    p = mm.default_params(opts.jnp_dtype)
    p = dataclasses.replace(p, scenario=dataclasses.replace(p.scenario, t_dive=jnp.asarray(1.0)))
    ise, carry = jax.jit(_ise, static_argnums=(1, 2))(p, opts, ck.SegmentPlan(20, 1))
    _, metrics = jax.jit(simulate, static_argnums=1)(p, opts)
    assert float(metrics["ise_e_z"]) > 1e-4
    np.testing.assert_allclose(ise, metrics["ise_e_z"], rtol=1e-12)
    assert carry.acc is None and not bool(carry.diverged)
