"""mmauv_jax.xla.vmath against numpy: values within a few ulp, NaN propagation, exact derivatives."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.xla import vmath as vm

RNG = np.random.default_rng(7)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("lim", [1e-6, 0.7, 4.0, 1e2, 1e4])
def test_sin_cos_matches_numpy(dtype, lim):
    x = RNG.uniform(-lim, lim, 20000).astype(dtype)
    s, c = vm.sin_cos(jnp.asarray(x))
    assert s.dtype == dtype and c.dtype == dtype
    eps = np.finfo(dtype).eps
    xd = x.astype(np.float64)
    assert np.max(np.abs(np.asarray(s, np.float64) - np.sin(xd))) <= 2 * eps
    assert np.max(np.abs(np.asarray(c, np.float64) - np.cos(xd))) <= 2 * eps


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("lim", [1e-3, 1.0, 1e3])
def test_atan2_matches_numpy_in_all_quadrants(dtype, lim):
    y = RNG.uniform(-lim, lim, 20000).astype(dtype)
    x = RNG.uniform(-lim, lim, 20000).astype(dtype)
    a = np.asarray(vm.atan2(jnp.asarray(y), jnp.asarray(x)), np.float64)
    ref = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    assert np.max(np.abs(a - ref)) <= 3 * np.finfo(dtype).eps


def test_arcsin_arctan_tan_match_numpy():
    x = RNG.uniform(-1.0, 1.0, 20000)
    eps = np.finfo(np.float64).eps
    assert np.max(np.abs(np.asarray(vm.arcsin(jnp.asarray(x))) - np.arcsin(x))) <= 2 * eps
    assert np.max(np.abs(np.asarray(vm.arctan(jnp.asarray(50 * x))) - np.arctan(50 * x))) <= 2 * eps
    t = RNG.uniform(-1.5, 1.5, 20000)
    np.testing.assert_allclose(np.asarray(vm.tan(jnp.asarray(t))), np.tan(t), rtol=4 * eps)


def test_special_values():
    assert float(vm.atan2(0.0, 0.0)) == 0.0
    assert float(vm.atan2(0.0, -1.0)) == pytest.approx(np.pi, abs=0)
    assert float(vm.atan2(1.0, 0.0)) == np.pi / 2
    assert float(vm.atan2(-1.0, 0.0)) == -np.pi / 2
    assert float(vm.sin(0.0)) == 0.0 and float(vm.cos(0.0)) == 1.0
    assert np.isnan(float(vm.atan2(jnp.nan, 1.0)))
    assert all(np.isnan(float(v)) for v in vm.sin_cos(jnp.nan))


def test_derivatives_are_the_exact_formulas():
    for x in (0.3, -2.0, 7.5):
        assert float(jax.grad(vm.sin)(x)) == pytest.approx(np.cos(x), abs=1e-15)
        assert float(jax.grad(vm.cos)(x)) == pytest.approx(-np.sin(x), abs=1e-15)
    gy, gx = jax.grad(vm.atan2, argnums=(0, 1))(1.0, 2.0)
    assert (float(gy), float(gx)) == pytest.approx((2 / 5, -1 / 5), abs=1e-16)
    # atan2(0, 0): finite zero gradient, not NaN
    assert jax.grad(vm.atan2, argnums=(0, 1))(0.0, 0.0) == (0.0, 0.0)
    # forward mode through a staged evaluation too
    assert float(jax.jacfwd(lambda x: vm.sin_cos_many((x, 2 * x))[1][0])(0.4)) == pytest.approx(
        2 * np.cos(0.8), abs=1e-15)
