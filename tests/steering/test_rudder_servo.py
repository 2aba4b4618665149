"""The rudder servo (control/actuators.rudder_servo): the planes' first-order lag and rate limit."""
import numpy as np
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config.options import default_options, options_from_values
from mmauv_jax.config.params import default_params, replace


def _rudder_trace(**changes):
    from mmauv_jax.sim.single import simulate_jit

    opts = default_options(t_end=4.0, output_every_s=0.5, rudder=True, rudder_servo=True)
    p = replace(default_params(), **{"scenario.z_step": 0.0, "manual.delta_rudder_deg": 10.0, **changes})
    tr, _ = simulate_jit(opts)(p)  # one compile for every call
    return np.asarray(tr["t"]), np.asarray(tr["delta_rudder_deg"])


def test_rudder_servo_lag_and_rate_limit():
    """A 10 deg step: with T = 2 s the angle applied over [t, t + dt) is 10 (1 - exp(-(t + dt)/T))
    (exact discretisation); with a 4 deg/s rate limit and no lag, 4 (t + dt) up to 10."""
    t, d = _rudder_trace(**{"vehicle.rudder_time_constant": 2.0})
    np.testing.assert_allclose(d, 10.0 * (1.0 - np.exp(-(t + 0.01) / 2.0)), atol=1e-9)
    t, d = _rudder_trace(**{"vehicle.rudder_rate_max_deg": 4.0})
    np.testing.assert_allclose(d, np.minimum(4.0 * (t + 0.01), 10.0), atol=1e-9)


def test_rudder_servo_switch_follows_the_values():
    base = {"vehicle.rudder": True, "vehicle.rudder_time_constant": 0.0, "vehicle.rudder_rate_max_deg": np.inf}
    from mmauv_jax.config import schema

    values = {f.key: f.default for f in schema.FIELDS}
    assert not options_from_values({**values, **base}).rudder_servo
    assert options_from_values({**values, **base, "vehicle.rudder_time_constant": 0.5}).rudder_servo


@pytest.mark.parametrize("key, value", [("vehicle.rudder_rate_max_deg", "0.0"),
                                        ("vehicle.rudder_time_constant", "-1.0")])
def test_bad_rudder_servo_input_exits_2(tmp_path, capsys, key, value):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[vehicle]\nrudder = true\n")
    assert main(["simulate", str(cfg), "--set", f"{key}={value}", "--out", str(tmp_path / "o")]) == 2
    assert key in capsys.readouterr().err
