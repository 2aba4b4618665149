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


def test_log_within_one_ulp_of_libm():
    import math
    y = np.concatenate([RNG.uniform(0.0, 1.0, 5000), np.geomspace(1e-300, 1e300, 5000), [1.0, 2.0, 0.5]])
    ref = np.array([math.log(v) for v in y])  # CPython's libm log
    got = np.asarray(vm.log(jnp.asarray(y)))
    ulp = np.abs(got - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))
    assert ulp.max() <= 1.0 and got[-3] == 0.0
    special = np.asarray(vm.log(jnp.array([0.0, -1.0, np.inf, np.nan])))
    assert special[0] == -np.inf and np.isnan(special[1]) and special[2] == np.inf and np.isnan(special[3])
    assert float(jax.grad(vm.log)(4.0)) == 0.25


def test_erf_inv_within_two_ulp_of_xla():
    """On the uniforms jax.random.normal feeds it (top 52 bits of 64, on [nextafter(-1, 0), 1)),
    the tails included: within 2 ulp of XLA's float64 erf_inv (the same algorithm, another log)."""
    mant = RNG.integers(0, 2**52, 40000, dtype=np.uint64)
    f = (mant | np.array(1.0).view(np.uint64)).view(np.float64) - 1.0
    lo = np.nextafter(-1.0, 0.0)
    u = np.concatenate([np.maximum(lo, f * (1.0 - lo) + lo), [lo, -lo, 0.0, 0.9, -0.6436, 1.0, -1.0]])
    ref = np.asarray(jax.lax.erf_inv(jnp.asarray(u)))
    got = np.asarray(vm.erf_inv(jnp.asarray(u)))
    fin = np.isfinite(ref)
    assert np.array_equal(got[~fin], ref[~fin])  # +-inf at +-1
    assert np.max(np.abs(got - ref)[fin] / np.spacing(np.abs(ref[fin]))) <= 2.0
    assert np.isnan(np.asarray(vm.erf_inv(jnp.array([1.5, -2.0, np.nan])))).all()
    assert vm.erf_inv(jnp.float32(0.5)).dtype == jnp.float32
