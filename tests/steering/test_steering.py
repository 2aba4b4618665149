"""Rudder, heading autopilot and LOS/ILOS path following (control/heading.py, rudder_force)."""
import jax
import numpy as np
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params, replace
from mmauv_jax.sim.rollout import simulate
from mmauv_jax.sim.single import simulate_jit

LEVEL = {"scenario.z_step": 0.0}


def _run(opts, **changes):
    tr, m = simulate_jit(opts)(replace(default_params(), **{**LEVEL, **changes}))  # one compile per opts
    return {k: np.asarray(v) for k, v in tr.items()}, {k: np.asarray(v) for k, v in m.items()}


def test_rudder_mirror_symmetry():
    """+delta and -delta give mirrored y, psi, v, r and the same x, z (the hull is port/starboard
    symmetric)."""
    opts = default_options(t_end=20.0, rudder=True)  # the program of the sign test below
    a, _ = _run(opts, **{"manual.delta_rudder_deg": 8.0})
    b, _ = _run(opts, **{"manual.delta_rudder_deg": -8.0})
    assert np.max(np.abs(a["psi_deg"])) > 5.0  # it turns
    for ch in ("y_n", "psi_deg", "v", "r", "phi_deg", "delta_rudder_deg"):
        np.testing.assert_allclose(a[ch], -b[ch], atol=1e-9)
    for ch in ("x_n", "z", "u", "theta_deg"):
        np.testing.assert_allclose(a[ch], b[ch], atol=1e-9)


def test_rudder_sign_and_limit():
    """delta_r > 0 (tail to starboard) turns the nose to port; the angle is clipped at rudder_max."""
    opts = default_options(t_end=20.0, rudder=True)
    tr, m = _run(opts, **{"manual.delta_rudder_deg": 40.0, "vehicle.rudder_max_deg": 10.0})
    assert tr["psi_deg"][-1] < -1.0
    assert float(m["max_abs_rudder_deg"]) == pytest.approx(10.0)


def test_heading_pid_reaches_command():
    opts = default_options(t_end=120.0, rudder=True, heading_law="pid")
    tr, m = _run(opts, **{"scenario.heading_cmd_deg": 30.0})
    assert abs(float(m["final_psi_err_deg"])) < 0.1
    assert abs(tr["psi_deg"][-1] - 30.0) < 0.5
    assert not bool(m["diverged"])


@pytest.mark.parametrize("law", ["los", "ilos"])
def test_los_converges_to_the_line_in_still_water(law):
    """Started 20 m left of the line y = 20 m: the cross-track error decays to ~0."""
    opts = default_options(t_end=200.0, rudder=True, heading_law=law,
                           waypoints=((0.0, 20.0, 0.0), (1000.0, 20.0, 0.0)))
    tr, m = _run(opts)
    assert float(m["max_abs_cross_track"]) == pytest.approx(20.0, abs=0.5)
    assert abs(tr["e_y"][-1]) < 0.05 and abs(tr["y_n"][-1] - 20.0) < 0.05


def test_ilos_holds_the_track_in_a_cross_current_los_does_not():
    cur = {"environment.current_ned": np.array([0.0, 0.2, 0.0])}
    ends = {}
    for law in ("los", "ilos"):
        opts = default_options(t_end=400.0, rudder=True, heading_law=law)
        tr, m = _run(opts, **cur)
        assert not bool(m["diverged"])
        ends[law] = abs(tr["e_y"][-1])
    assert ends["ilos"] < 0.02 < 0.2 < ends["los"]


def test_gradient_through_the_heading_loop_is_finite():
    opts = default_options(t_end=20.0, rudder=True, heading_law="ilos", smooth=True,
                           waypoints=((0.0, 5.0, 0.0), (500.0, 5.0, 0.0)))

    def loss(kp_scale):
        p = replace(default_params(), **{**LEVEL, "control.omega_psi": kp_scale,
                                        "environment.current_ned": np.array([0.0, 0.1, 0.0])})
        _, m = simulate(p, opts)
        return m["mean_abs_cross_track"]

    # forward mode, as the tuner (the time loop is a while loop); jitted: one program, not one
    # per eager op around the loop
    g = jax.jit(jax.jacfwd(loss))(1.0)
    assert np.isfinite(float(g)) and float(g) != 0.0


@pytest.mark.parametrize("toml, key", [
    ("[vehicle]\nrudder = true\nrudder_max_deg = 0.0\n", "vehicle.rudder_max_deg"),
    ("[vehicle]\nrudder = true\n[control]\nheading_law = \"los\"\n[scenario]\nwaypoints = [[0, 0, 0]]\n",
     "scenario.waypoints"),
    ("[vehicle]\nrudder = true\n[control]\nheading_law = \"follow\"\n", "control.heading_law"),
    ("[control]\nheading_law = \"pid\"\n", "control.heading_law"),
])
def test_bad_steering_input_exits_2(tmp_path, capsys, toml, key):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert key in capsys.readouterr().err
