"""Config loading, overrides and validation: every bad input is refused before compute, naming the key."""
import math

import numpy as np
import pytest

from mmauv_jax import ConfigError, load_config
from mmauv_jax.cli.main import main
from mmauv_jax.config.loading import parse_override


def test_defaults_are_table_4():
    cfg = load_config(None)
    v = cfg.resolved()
    assert v["vehicle.m_v"] == 80.0 and v["vehicle.m_p"] == 1.0
    assert v["vehicle.r_max"] == pytest.approx(1.01)  # l/2
    assert list(v["vehicle.r_bdp"]) == pytest.approx([-1.01, 0.0, 0.0])
    assert v["control.lookahead"] == pytest.approx(1.0)  # 1/K_pz
    o = cfg.options()
    assert (o.actuation, o.depth_law, o.dive_plane_law) == ("combined", "pi_sat", "explicit")
    assert (o.t_end, o.dt, o.n_steps) == (600.0, 0.01, 60000)
    assert cfg.params().control.u_ref == 1.0


def test_toml_file_and_set_overrides(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[vehicle]\nm_p = 4.0\nr_max = 0.5\n[environment]\ncurrent_ned = [0.05, 0, 0.05]\n'
                 '[control]\nactuation = "mma"\n')
    cfg = load_config(p, ["control.u_ref=2", 'control.depth_law="ilos"', "control.kappa=0.002"])
    v = cfg.resolved()
    assert v["vehicle.m_p"] == 4.0 and v["vehicle.r_max"] == 0.5
    assert v["environment.current_ned"] == (0.05, 0.0, 0.05)
    assert v["control.u_ref"] == 2.0
    assert cfg.options().actuation == "mma" and cfg.options().depth_law == "ilos"


def test_derived_defaults_follow_their_sources():
    v = load_config(None, ["vehicle.length=1.0", "control.K_pz=4"]).resolved()
    assert v["vehicle.r_max"] == 0.5
    assert v["control.lookahead"] == 0.25


def test_mass_ratio_alias():
    v = load_config(None, ["vehicle.sigma_p=0.05"]).resolved()
    assert v["vehicle.m_p"] == pytest.approx(4.0)
    with pytest.raises(ConfigError, match="sigma_p and vehicle.m_p"):
        load_config(None, ["vehicle.sigma_p=0.05", "vehicle.m_p=2"])


def test_current_speed_and_direction_alias():
    v = load_config(None, ["environment.current_speed=0.2", "environment.current_dir_deg=90"]).resolved()
    np.testing.assert_allclose(v["environment.current_ned"], [0.0, 0.2, 0.0], atol=1e-15)
    v = load_config(None, ["environment.current_speed=0.1"]).resolved()  # direction 0: along track
    np.testing.assert_allclose(v["environment.current_ned"], [0.1, 0.0, 0.0])
    with pytest.raises(ConfigError, match=r"environment.current_speed = -0.1 is out of range: allowed \[0, 5\]"):
        load_config(None, ["environment.current_speed=-0.1"])
    with pytest.raises(ConfigError, match="current_speed and environment.current_ned are both set"):
        load_config(None, ["environment.current_speed=0.1", "environment.current_ned=[0.1, 0, 0]"])


def test_override_parsing():
    assert parse_override("control.u_ref=2") == ("control.u_ref", 2)
    assert parse_override("control.actuation=dp") == ("control.actuation", "dp")
    assert parse_override("environment.current_ned=[0.1, 0, 0]") == ("environment.current_ned", [0.1, 0, 0])
    assert parse_override("failure.stuck_from_s=inf")[1] == math.inf


@pytest.mark.parametrize("overrides,needle", [
    (["vehicle.foo=1"], "unknown key 'vehicle.foo'"),
    (["vehicle.m_v=-80"], "vehicle.m_v = -80 is out of range: allowed (0, 100000]"),
    (["vehicle.m_p=0"], "vehicle.m_p = 0 is out of range"),
    (["vehicle.m_v=heavy"], "vehicle.m_v = 'heavy' has the wrong type"),
    (["vehicle.neutral_buoyancy=1"], "vehicle.neutral_buoyancy = 1 has the wrong type: allowed true or false"),
    (["vehicle.r_max=1.5"], "vehicle.r_max = 1.5 m is longer than the hull allows: allowed [0, l/2] = [0, 1.01]"),
    (["vehicle.r_max=-0.1"], "vehicle.r_max = -0.1 is out of range"),
    (["scenario.dt=0"], "scenario.dt = 0 is out of range: allowed (0, 0.05]"),
    (["scenario.dt=-0.01"], "scenario.dt = -0.01 is out of range"),
    (["scenario.t_end=600.005"], "scenario.t_end = 600.005 s is not a positive multiple of scenario.dt"),
    (["scenario.output_every_s=0.333"], "scenario.output_every_s = 0.333 s is not a positive multiple"),
    (["scenario.t_end=10", "scenario.output_every_s=3"], "scenario.t_end = 10 s is not a multiple of scenario.output_every_s"),
    (['control.depth_law="pid"'], "control.depth_law = 'pid' is not allowed: one of 'sat_p'"),
    (['control.actuation="jets"'], "control.actuation = 'jets' is not allowed"),
    (["environment.current_ned=[0.1, 0]"], "environment.current_ned = [0.1, 0] must be a list of 3 numbers"),
    (["failure.stuck_dp_deg=100"], "failure.stuck_dp_deg = 100 is out of range: allowed [-90, 90]"),
    (["failure.stuck_dp_deg=50"], "failure.stuck_dp_deg = 50.0 is out of range: allowed [-delta_max, delta_max]"),
    (["vehicle.r_bg=[0, 0, -0.05]"], "vehicle.r_bg z-component must be > 0"),
    (["vehicle.alpha_max_deg=20"], "vehicle.alpha_max_deg = 20.0 must be > vehicle.alpha_stall_deg"),
    (["control.u_ref"], "expected key=value"),
])
def test_bad_values_are_refused_naming_the_field(overrides, needle):
    with pytest.raises(ConfigError) as err:
        load_config(None, overrides)
    assert needle in str(err.value)


def test_bad_tables_and_files(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[vehicles]\nm_v = 1\n")
    with pytest.raises(ConfigError, match=r"unknown table \[vehicles\]"):
        load_config(p)
    p.write_text("[vehicle]\nm_v = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)
    p.write_text("[vehicle]\nmv = 1\n")
    with pytest.raises(ConfigError, match="unknown key 'vehicle.mv'"):
        load_config(p)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")


def test_cli_exits_2_with_the_message_before_compute(tmp_path, capsys):
    rc = main(["simulate", "--set", "vehicle.m_p=-1", "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "vehicle.m_p = -1 is out of range" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
