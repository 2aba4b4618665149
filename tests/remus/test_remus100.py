"""The REMUS 100 preset against PythonVehicleSimulator (tests/data/README_pvs.md): the step
input trajectories, the preset's mass numbers, and bad input."""
from pathlib import Path

import jax
import numpy as np
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config import presets
from mmauv_jax.config.loading import load_config
from mmauv_jax.model import remus100
from mmauv_jax.sim.rollout import simulate

DATA = Path(__file__).parents[1] / "data"
DEG = np.pi / 180.0
SIMULATE = jax.jit(simulate, static_argnums=1)  # one compile per Options across the tests


def step_input_config(preset="remus100", extra=(), t_end=200):
    """The PVS step input, every step sampled (one program for the fixtures and mean_thrust)."""
    return load_config(None, [f"vehicle.preset={preset}", "scenario.reference=step_input",
                              "scenario.dt=0.02", f"scenario.t_end={t_end}", "scenario.output_every_s=0.02",
                              "scenario.integrator=semi_implicit_euler", *extra])


def run_step_input(preset="remus100", extra=(), t_end=200):
    """The step input's trace every 0.2 s (the PVS fixtures' rows)."""
    cfg = step_input_config(preset, extra, t_end)
    trace, _ = SIMULATE(cfg.params(), cfg.options())
    tr = {k: np.asarray(v)[::10] for k, v in trace.items()}
    return dict(
        eta=np.stack([tr["x_n"], tr["y_n"], tr["z"], tr["phi_deg"] * DEG, tr["theta_deg"] * DEG,
                      tr["psi_deg"] * DEG], 1),
        nu=np.stack([tr[k] for k in ("u", "v", "w", "p", "q", "r")], 1),
        # the thesis's signs in the trace, PVS's in the fixture
        u_actual=np.stack([-tr["delta_rudder_deg"] * DEG, -tr["delta_dp_deg"] * DEG, tr["rpm"]], 1))


def relative_error(ours, ref):
    """Max |ours - ref| per component over the run, relative to max |ref| of that component."""
    return np.abs(ours - ref).max(0) / np.abs(ref).max(0)


@pytest.mark.parametrize("fixture, extra", [
    ("pvs_remus100_step_input.npz", ()),
    # PVS's current (V_c, beta_c) through the yaw angle, with its M dnu_c/dt
    ("pvs_remus100_step_current.npz", ("environment.current_speed=0.5", "environment.current_dir_deg=170")),
])
def test_step_input_reproduces_pvs(fixture, extra):
    ref = np.load(DATA / fixture)
    ours = run_step_input(extra=extra)
    assert len(ours["eta"]) == len(ref["t"]) == 1001
    for group in ("eta", "nu", "u_actual"):
        err = relative_error(ours[group], ref[group])
        assert err.max() < 1e-6, (group, err)
    # the run is not trivial: it turns, climbs and levels out
    assert abs(ref["eta"][-1, 5]) > 6.0 and ref["eta"][:, 2].min() < -30.0


def test_physical_form_departs_from_pvs():
    """remus100_physical (all Munk moments, full propeller roll moment) is another model: it
    leaves PVS's trajectory by far more than the check's 1e-6 (figure in DESIGN choice 25)."""
    ref = np.load(DATA / "pvs_remus100_step_input.npz")
    ours = run_step_input("remus100_physical", t_end=20)
    n = len(ours["eta"])
    assert relative_error(ours["eta"], ref["eta"][:n]).max() > 1e-2


def test_preset_numbers_are_the_spheroid_and_lamb_values():
    table = presets.PRESETS["remus100"]
    m = remus100.spheroid_mass(table["vehicle.length"], table["vehicle.width"], table["environment.rho_w"])
    assert table["vehicle.m_v"] == pytest.approx(m, rel=1e-15)
    added = remus100.lamb_added_mass(m, table["vehicle.length"], table["vehicle.width"], 0.3)
    keys = ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot")
    assert [table["vehicle." + k] for k in keys] == pytest.approx(added, rel=1e-15)
    # a slender spheroid: little surge added mass, nearly its own mass in sway and heave
    assert added[0] < 0.03 * m and 0.9 * m < added[1] < m


def test_preset_fills_unset_keys_only():
    cfg = load_config(None, ["vehicle.preset=remus100", "vehicle.T_yaw=2.5"])
    assert cfg.values["vehicle.T_yaw"] == 2.5 and cfg.values["vehicle.length"] == 1.6
    assert cfg.values["environment.rho_w"] == 1026.0 and cfg.options().rudder


@pytest.mark.parametrize("sets, key", [
    (["vehicle.preset=remus99"], "vehicle.preset"),
    (["vehicle.preset=remus100", "vehicle.prop_diameter=0"], "vehicle.prop_diameter"),
    (["vehicle.preset=remus100", "vehicle.rpm_max=-5"], "vehicle.rpm_max"),
    (["vehicle.preset=remus100", "vehicle.rudder=false"], "vehicle.rudder"),
    (["scenario.reference=step_input"], "vehicle.preset"),
])
def test_bad_remus_input_exits_2(tmp_path, capsys, sets, key):
    args = ["simulate", "--check", "--out", str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err


def test_remus_with_a_moving_mass_holds_depth_by_the_mass_alone():
    """The thesis's MMA pitch control on the REMUS (mass ratio 0.05, stroke +-0.2 m, a 5 N motor
    limited to 0.05 m/s, stern planes at 0) dives to 10 m and holds it."""
    cfg = load_config(None, ["vehicle.preset=remus100", "control.actuation=mma", "vehicle.sigma_p=0.05",
                             "vehicle.r_max=0.2", "vehicle.mma_force_max=5", "vehicle.mma_speed_max=0.05",
                             "control.rpm=1000", "scenario.t_end=250", "scenario.dt=0.02"])
    trace, met = SIMULATE(cfg.params(), cfg.options())
    z, t = np.asarray(trace["z"]), np.asarray(trace["t"])
    assert not bool(met["diverged"])
    assert np.abs(z[t >= 200] - 10.0).max() < 0.1
    assert np.abs(np.asarray(trace["delta_dp_deg"])).max() == 0.0
    assert np.abs(np.asarray(trace["r_px"])).max() <= 0.2 + 1e-12
    assert np.abs(np.asarray(trace["v_px"])).max() <= 0.05 + 1e-12


def test_keys_preset_prints_a_config_that_loads_as_the_preset(tmp_path, capsys):
    assert main(["keys", "--preset", "remus100"]) == 0
    path = tmp_path / "remus.toml"
    path.write_text(capsys.readouterr().out)
    from_file = load_config(path).values
    from_preset = load_config(None, ["vehicle.preset=remus100"]).values
    assert from_file == from_preset and from_file["vehicle.m_v"] == presets.PRESETS["remus100"]["vehicle.m_v"]


def test_a_sweep_over_the_preset_exits_2(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text('[sweep.axes]\n"vehicle.preset" = ["lovdal2021", "remus100"]\n')
    assert main(["sweep", str(cfg), "--check", "--out", str(tmp_path / "o")]) == 2
    assert "vehicle.preset" in capsys.readouterr().err


def test_mean_thrust_is_the_propellers_thrust():
    """The REMUS's mean_thrust metric is the mean of the propeller's (1 - t) T (its F_u is 0): on
    the step input at steady rpm it equals the trace's thrust_N averaged over the same steps."""
    cfg = step_input_config()  # the program of test_step_input_reproduces_pvs
    trace, met = SIMULATE(cfg.params(), cfg.options())
    thrust = np.asarray(trace["thrust_N"])
    assert float(met["mean_thrust"]) > 10.0
    # each step's thrust is counted from the state at its start: the samples t_0..t_(N-1)
    np.testing.assert_allclose(float(met["mean_thrust"]), thrust[:-1].mean(), rtol=1e-12)
