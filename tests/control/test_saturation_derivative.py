"""The smooth saturation (eq 4.39) and its written-out derivative (a custom_jvp): the values are
the plain formula's bits, the derivative equals autodiff of that formula and central
differences, in reverse and forward mode, in both forms (|x| below and above the limit)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.control.saturation import smooth_saturation

X = np.array([-40.0, -3.0, -1.3, -0.81, -0.5, -1e-7, 0.0, 1e-7, 0.3, 0.79, 0.81, 1.7, 12.0])
LIM = 0.8


def plain(x, x_lim, order):
    """Eq 4.39 in the operations of the formula before the custom rule (autodiff then
    differentiates its fractional powers): the oracle of the values' bits and of the derivative."""
    n = 2 * order
    r = jnp.abs(x) / x_lim
    big = r > 1.0
    below = x / (1.0 + jnp.where(big, 1.0, r) ** n) ** (1.0 / n)
    above = jnp.sign(x) * x_lim / (1.0 + jnp.where(big, 1.0 / jnp.where(big, r, 1.0), 1.0) ** n) ** (1.0 / n)
    return jnp.where(big, above, below)


def _grads(f, order):
    g = jax.vmap(jax.grad(lambda x, lim: f(x, lim, order), argnums=(0, 1)), (0, None))
    return np.array(g(jnp.asarray(X), jnp.asarray(LIM)))


@pytest.mark.parametrize("order", [2, 3])
def test_values_are_the_plain_formula_bits_and_eq_4_39(order):
    got = np.asarray(smooth_saturation(jnp.asarray(X), LIM, order))
    np.testing.assert_array_equal(got, np.asarray(plain(jnp.asarray(X), LIM, order)))
    n = 2 * order
    np.testing.assert_allclose(got, X / (1.0 + np.abs(X / LIM) ** n) ** (1.0 / n), rtol=1e-15)
    assert np.all(np.abs(got) < LIM)


@pytest.mark.parametrize("order", [2, 3])
def test_derivative_equals_autodiff_and_central_differences(order):
    got = _grads(smooth_saturation, order)  # (2, n): d/dx, d/dx_lim
    np.testing.assert_allclose(got, _grads(plain, order), rtol=1e-13, atol=1e-15)
    h = 1e-6
    f = lambda x, lim: np.asarray(plain(jnp.asarray(x), lim, order))  # noqa: E731
    fd_x = (f(X + h, LIM) - f(X - h, LIM)) / (2 * h)
    fd_lim = (f(X, LIM + h) - f(X, LIM - h)) / (2 * h)
    np.testing.assert_allclose(got[0], fd_x, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(got[1], fd_lim, rtol=1e-7, atol=1e-9)
    # forward mode (the tuning's gradient = "forward") gives the same derivative
    fwd = jax.jacfwd(lambda x: smooth_saturation(x, LIM, order))(jnp.asarray(X))
    np.testing.assert_allclose(np.diag(np.asarray(fwd)), got[0], rtol=1e-14, atol=1e-16)


def test_derivative_adds_no_fractional_power():
    """The point of the rule: the value and derivative together hold only the value's two
    `pow`s (one per form; a scalar libm call on XLA:CPU, recomputed in every gradient step);
    autodiff of the plain formula adds one per form for the derivative."""
    def pows(f):
        jvp = lambda x: jax.jvp(lambda v: f(v, LIM, 3), (x,), (jnp.ones_like(x),))  # noqa: E731
        return [e.primitive.name for e in jax.make_jaxpr(jvp)(jnp.asarray(X)).eqns].count("pow")

    assert (pows(smooth_saturation), pows(plain)) == (2, 4)
