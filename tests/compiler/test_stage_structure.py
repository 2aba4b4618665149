"""`stages.make_stage` stays a real fusion barrier in the traced program: a `cond` that traces the
function it wraps once. A failure here is a trace- or run-time regression, not wrong values
(those: tests/xla/test_stages.py)."""
import jax
import jax.numpy as jnp
import pytest

from mmauv_jax.xla.stages import make_stage

pytestmark = pytest.mark.compiler_structure


def changed(detail):
    return f"compile structure changed: {detail}. This is a speed regression, not wrong physics."


def test_stage_traces_its_function_once_and_is_a_real_cond():
    calls = []

    def f(x):
        stage = make_stage(x[0] >= -1e300)  # a traced, always-true scalar predicate

        def body():
            calls.append(1)
            return jnp.sin(x), jnp.cos(x[1])

        s, c = stage(body)
        return jnp.sum(s) + c

    jaxpr = jax.make_jaxpr(f)(jnp.array([0.3, -1.2, 2.0]))
    assert len(calls) == 1, changed(f"the stage traced its function {len(calls)} times (once expected)")
    assert "cond" in {e.primitive.name for e in jaxpr.jaxpr.eqns}, changed(
        "the stage is no `cond` in the jaxpr: XLA fuses its values into every consumer again")
