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
    assert v["vehicle.m_p"] == pytest.approx(4.0)  # sigma_p m_v; the errors: BAD_VALUES


def test_current_speed_and_direction_alias():
    v = load_config(None, ["environment.current_speed=0.2", "environment.current_dir_deg=90"]).resolved()
    np.testing.assert_allclose(v["environment.current_ned"], [0.0, 0.2, 0.0], atol=1e-15)
    v = load_config(None, ["environment.current_speed=0.1"]).resolved()  # direction 0: along track
    np.testing.assert_allclose(v["environment.current_ned"], [0.1, 0.0, 0.0])


def test_override_parsing():
    assert parse_override("control.u_ref=2") == ("control.u_ref", 2)
    assert parse_override("control.actuation=dp") == ("control.actuation", "dp")
    assert parse_override("environment.current_ned=[0.1, 0, 0]") == ("environment.current_ned", [0.1, 0, 0])
    assert parse_override("failure.stuck_from_s=inf")[1] == math.inf


# (overrides, the message: the key, and the allowed range or values where there is one)
BAD_VALUES = [
    (["vehicle.foo=1"], "unknown key 'vehicle.foo' (did you mean"),
    (["vehicle.m_v=-80"], "vehicle.m_v = -80 is out of range: allowed [0.001, 100000] kg"),
    (["vehicle.m_p=0"], "vehicle.m_p = 0 is out of range: allowed [1e-09, 10000] kg"),
    (["vehicle.m_v=heavy"], "vehicle.m_v = 'heavy' has the wrong type: expected a number in [0.001, 100000] kg"),
    (["vehicle.neutral_buoyancy=1"], "vehicle.neutral_buoyancy = 1 has the wrong type: expected true or false"),
    (["vehicle.r_max=1.5"],
     "vehicle.r_max = 1.5 m is longer than the hull allows: allowed [0, l/2] = [0, 1.01] m"),
    (["vehicle.r_max=-0.1"], "vehicle.r_max = -0.1 is out of range: allowed [0, inf] m"),
    (["scenario.dt=0"], "scenario.dt = 0 is out of range: allowed [1e-05, 0.05] s"),
    (["scenario.dt=-0.01"], "scenario.dt = -0.01 is out of range: allowed [1e-05, 0.05] s"),
    (["scenario.t_end=600.005"],
     "scenario.t_end = 600.005 s is not a positive multiple of scenario.dt = 0.01 s"),
    (["scenario.output_every_s=0.333"],
     "scenario.output_every_s = 0.333 s is not a positive multiple of scenario.dt = 0.01 s"),
    (["scenario.t_end=10", "scenario.output_every_s=3"],
     "scenario.t_end = 10 s is not a multiple of scenario.output_every_s = 3 s"),
    (['control.depth_law="pid"'], "control.depth_law = 'pid' is not allowed: one of 'sat_p', 'atan_p', "
     "'theta_max_atan', 'linear', 'quadratic', 'los', 'ilos', 'pi_sat'"),
    (['control.actuation="jets"'],
     "control.actuation = 'jets' is not allowed: one of 'dp', 'mma', 'combined', 'manual'"),
    (["environment.current_ned=[0.1, 0]"],
     "environment.current_ned = [0.1, 0] must be a list of 3 numbers, each in [-5, 5]"),
    (["failure.stuck_dp_deg=100"], "failure.stuck_dp_deg = 100 is out of range: allowed [-90, 90] deg"),
    (["failure.stuck_dp_deg=50"], "failure.stuck_dp_deg = 50.0 is out of range: allowed "
     "[-delta_max, delta_max] = [-45, 45] deg (vehicle.delta_max_deg)"),
    (["vehicle.r_bg=[0, 0, -0.05]"], "vehicle.r_bg z-component must be > 0"),
    (["vehicle.alpha_max_deg=20"], "vehicle.alpha_max_deg = 20.0 must be > vehicle.alpha_stall_deg = 25.0"),
    (["vehicle.sigma_p=1.5"], "vehicle.sigma_p = 1.5 is out of range: allowed (0, 1]"),
    (["vehicle.sigma_p=0.05", "vehicle.m_p=2"], "vehicle.sigma_p and vehicle.m_p are both set: give one of them"),
    (["environment.current_speed=-0.1"], "environment.current_speed = -0.1 is out of range: allowed [0, 5]"),
    (["environment.current_dir_deg=400"], "environment.current_dir_deg = 400 is out of range: allowed [-360, 360]"),
    (["environment.current_speed=0.1", "environment.current_ned=[0.1, 0, 0]"],
     "environment.current_speed and environment.current_ned are both set: give one of them"),
    (["control.u_ref"], "--set 'control.u_ref': expected key=value"),
]


@pytest.mark.parametrize("overrides,needle", BAD_VALUES)
def test_bad_values_are_refused_naming_the_field(overrides, needle):
    with pytest.raises(ConfigError) as err:
        load_config(None, overrides)
    assert needle in str(err.value)


@pytest.mark.parametrize("overrides,needle", BAD_VALUES)
def test_cli_refuses_bad_values_with_exit_2_before_compute(overrides, needle, tmp_path, capsys):
    argv = ["simulate"] + [a for o in overrides for a in ("--set", o)] + ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    assert f"mmauv simulate: error: {needle}" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


BAD_FILES = [
    ("[vehicles]\nm_v = 1\n", "unknown table [vehicles] (did you mean [vehicle]?): allowed [environment], [vehicle], [control]"),
    ("[vehicle]\nm_v = \n", "{path}: not valid TOML: Invalid value (at line 2, column 7)"),
    ("[vehicle]\nmv = 1\n", "unknown key 'vehicle.mv' (did you mean 'vehicle.m_v'?)"),
    # the same name in another table comes first, before a near name in this one
    ("[control]\nrudder = true\n", "unknown key 'control.rudder' (did you mean 'vehicle.rudder'?)"),
    ("[scenario]\nrpm = 1000.0\n", "unknown key 'scenario.rpm' (did you mean 'control.rpm'?)"),
    ("[control]\nmma_force_max = 5.0\n", "unknown key 'control.mma_force_max' (did you mean 'vehicle.mma_force_max'?)"),
    ("[control]\ndepth_cmd = 5.0\n", "unknown key 'control.depth_cmd' (did you mean 'scenario.depth_cmd'?)"),
    ("[vehicle]\nr_max = 3.0\n", "vehicle.r_max = 3.0 m is longer than the hull allows: allowed [0, l/2]"),
    (None, "config file '{path}' not found"),
]


@pytest.mark.parametrize("text,needle", BAD_FILES)
def test_bad_files_are_refused_by_the_api_and_by_the_cli_with_exit_2(text, needle, tmp_path, capsys):
    p = tmp_path / "bad.toml"
    if text is not None:
        p.write_text(text)
    needle = needle.format(path=p)
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert needle in str(err.value)
    assert main(["simulate", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mmauv simulate: error: {p}") or err.startswith(f"mmauv simulate: error: {needle}")
    assert needle in err
    assert not (tmp_path / "o").exists()
