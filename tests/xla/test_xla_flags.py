"""mmauv_jax.xla.flags: the XLA:CPU options added to XLA_FLAGS, the user's kept, and XLA's own
vectorised atan correct in every lane under them."""
import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.xla.flags import with_defaults

ALL = ("--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000000000,"
       "-force-vector-interleave=2,-unroll-threshold=0")


def test_options_are_added_to_empty_flags():
    assert with_defaults("") == ALL


def test_other_flags_are_kept():
    assert with_defaults("--xla_force_host_platform_device_count=2") == (
        "--xla_force_host_platform_device_count=2 " + ALL)


def test_the_users_backend_map_is_extended_not_replaced():
    got = with_defaults("--xla_backend_extra_options=-vectorize-slp=false")
    assert got == ALL + ",-vectorize-slp=false"


def test_an_option_the_user_set_is_left_as_given():
    got = with_defaults("--xla_backend_extra_options=-force-vector-interleave=4")
    assert "-force-vector-interleave=4" in got and "-force-vector-interleave=2" not in got
    assert "-unroll-threshold=0" in got and "xla_cpu_small_while_loop_byte_threshold" in got


def test_flags_that_have_every_option_are_unchanged():
    assert with_defaults(ALL) == ALL


def test_xla_vectorised_atan_is_correct_in_every_lane():
    # every vector width of the lanes and a remainder: a vectorised atan that is wrong in whole
    # vectors makes every n-th run of a sweep differ (theta_max of the mass is an atan per run)
    for n in (16, 64, 256, 1000):
        x = np.linspace(0.1, 0.9, n)
        for dtype, tol in ((np.float64, 1e-15), (np.float32, 1e-6)):
            y = np.asarray(jax.jit(jnp.arctan)(jnp.asarray(x, dtype)), np.float64)
            np.testing.assert_allclose(y, np.arctan(x.astype(dtype).astype(np.float64)), rtol=0, atol=tol,
                                       err_msg=f"jnp.arctan of {n} {dtype.__name__} values")
