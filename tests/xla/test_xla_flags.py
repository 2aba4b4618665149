"""mmauv_jax.xla.flags: the XLA:CPU options added to XLA_FLAGS, and the user's kept."""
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
