"""Our REMUS 100 under the pvs autopilot in a current against PythonVehicleSimulator's own run
(tests/data/pvs_remus100_autopilot.npz, README_pvs.md: depthHeadingAutopilot z_d = 30 m,
psi_d = 50 deg, 1525 rpm, V_c = 0.5 m/s, beta_c = 170 deg, Euler, dt = 0.02 s, 200 s)."""
from __future__ import annotations

from pathlib import Path

import jax
import numpy as np
import pytest

import mmauv_jax as mm

FIXTURE = Path(__file__).parent.parent / "data" / "pvs_remus100_autopilot.npz"
SETS = ["control.depth_law=pvs", "control.heading_law=pvs", "scenario.depth_cmd=30",
        "scenario.heading_cmd_deg=50", "control.rpm=1525", "environment.current_speed=0.5",
        "environment.current_dir_deg=170", "scenario.dt=0.02", "scenario.t_end=200",
        "scenario.output_every_s=0.2", "scenario.integrator=semi_implicit_euler"]
R = np.pi / 180.0


def run(preset):
    cfg = mm.load_config(None, [f"vehicle.preset={preset}"] + SETS)
    tr, metrics = jax.device_get(mm.simulate_jit(cfg.options())(cfg.params()))
    eta = np.stack([tr["x_n"], tr["y_n"], tr["z"], tr["phi_deg"] * R, tr["theta_deg"] * R,
                    tr["psi_deg"] * R], 1)
    nu = np.stack([tr[k] for k in ("u", "v", "w", "p", "q", "r")], 1)
    # the actuator STATES in PVS's signs (delta_r > 0 nose to starboard, delta_s > 0 tail up)
    act = np.stack([-tr["delta_rudder_deg"] * R, -tr["delta_dp_deg"] * R, tr["rpm"]], 1)
    return dict(eta=eta, nu=nu, u_actual=act), metrics


@pytest.fixture(scope="module")
def pvs():
    return np.load(FIXTURE)


def relative_error(ours, theirs):
    """max |ours - theirs| over the run / max |theirs|, per column."""
    return np.max(np.abs(ours - theirs), axis=0) / np.max(np.abs(theirs), axis=0)


def test_remus_under_the_pvs_autopilot_in_a_current_reproduces_pvs(pvs):
    ours, metrics = run("remus100")
    assert not bool(metrics["diverged"])
    assert ours["eta"].shape == pvs["eta"].shape
    # the manoeuvre happened: 30 m dive, 50 deg turn, pushed by the current
    assert abs(pvs["eta"][-1, 2] - 30.0) < 1.0 and abs(pvs["eta"][-1, 5] - 50 * R) < 0.02
    for key in ("eta", "nu", "u_actual"):
        err = relative_error(ours[key], pvs[key])
        # the issue asks 1e-6; measured <= 7e-10 (the preset's 1e-9 kg moving mass)
        assert np.all(err < 1e-8), (key, err)
