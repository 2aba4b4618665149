"""stages.make_stage: a fusion barrier that is the identity on values and gradients (its structure,
a cond that traces its function once: tests/compiler/test_stage_structure.py)."""
import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.xla.stages import make_stage


def _fn_and_calls():
    calls = []

    def outer(x):
        stage = make_stage(x[0] >= -1e300)  # a traced, always-true scalar predicate

        def body():
            calls.append(1)
            s = jnp.sin(x)
            return {"s": s, "pair": (s * x, jnp.cos(x[1]))}

        out = stage(body)
        return jnp.sum(out["s"]) + jnp.sum(out["pair"][0]) + out["pair"][1]

    return outer, calls


def test_stage_value_and_gradient_equal_the_plain_function():
    f, _ = _fn_and_calls()
    x = jnp.array([0.3, -1.2, 2.0])
    xn = np.asarray(x)
    plain = np.sum(np.sin(xn)) + np.sum(np.sin(xn) * xn) + np.cos(xn[1])
    grad = np.cos(xn) + np.sin(xn) + xn * np.cos(xn) - np.array([0.0, np.sin(xn[1]), 0.0])
    np.testing.assert_allclose(float(jax.jit(f)(x)), plain, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(jax.jit(jax.grad(f))(x)), grad, rtol=1e-13)
    # under vmap the predicate is batched: the cond becomes a select of both branches, same values
    xb = jnp.stack([x, 2 * x])
    vals = jax.vmap(f)(xb)
    np.testing.assert_allclose(np.asarray(vals)[1], float(f(2 * x)), rtol=1e-14)
