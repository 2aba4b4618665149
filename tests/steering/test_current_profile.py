"""Depth profile of the current (model/currents.py, environment.current_profile)."""
import numpy as np
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params, replace
from mmauv_jax.model.currents import depth_factor
from mmauv_jax.sim.single import simulate_jit

PROFILE = ((0.0, 1.0), (10.0, 0.5), (30.0, 0.0))


def test_depth_factor_is_the_piecewise_linear_interpolation():
    z = np.array([-5.0, 0.0, 4.0, 10.0, 20.0, 30.0, 80.0])
    np.testing.assert_allclose(np.asarray(depth_factor(z, PROFILE)),
                               np.interp(z, [p[0] for p in PROFILE], [p[1] for p in PROFILE]), atol=1e-15)


def test_profile_scales_the_current_seen_by_every_force():
    """A level run near z = 0 in a profile of factor 0.4 there is the run in the constant current
    0.4 v_c (the relative flow of lift, drag, planes, rudder and damping is the same)."""
    opts = dict(t_end=120.0, rudder=True, heading_law="pid")  # b: the program of test_steering's PID test
    cur = np.array([0.0, 0.3, 0.0])
    p = replace(default_params(), **{"scenario.z_step": 0.0, "environment.current_ned": cur})
    run = lambda o, p: simulate_jit(o)(p)[0]  # noqa: E731
    a = run(default_options(**opts, current_profile=((-50.0, 0.4), (50.0, 0.4))), p)
    b = run(default_options(**opts), replace(p, **{"environment.current_ned": 0.4 * cur}))
    assert np.max(np.abs(np.asarray(a["v"]))) > 1e-3  # the current pushes it
    for ch in ("y_n", "v", "psi_deg", "delta_rudder_deg", "z"):
        np.testing.assert_allclose(np.asarray(a[ch]), np.asarray(b[ch]), atol=1e-12)


@pytest.mark.parametrize("value", ["[[0, 1], [10, 0.5], [5, 0.2]]", "[[0, 1], [0, 0.5]]", "[[0, 1]]"])
def test_bad_profile_exits_2(tmp_path, capsys, value):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f"[environment]\ncurrent_profile = {value}\n")
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "environment.current_profile" in capsys.readouterr().err


@pytest.mark.parametrize("z", [-5.0, 4.0, 20.0, 80.0])
def test_the_flow_reads_the_profile_at_the_vehicle_depth(z):
    """At rest and level at depth z, the velocity relative to the water is -f(z) v_c, with f the
    profile's factor at that depth (0.8 at 4 m, 0.25 at 20 m, 0 below 30 m, 1 above 0 m)."""
    from mmauv_jax.model.dynamics import measure, zero_state
    from mmauv_jax.sim.rollout import prepare

    cur = np.array([0.2, -0.3, 0.05])
    p = replace(default_params(), **{"environment.current_ned": cur})
    c = prepare(p, default_options(current_profile=PROFILE)).plant
    m = measure(c, zero_state(c, np.float64(z), np.float64))
    f = np.interp(z, [q[0] for q in PROFILE], [q[1] for q in PROFILE])
    np.testing.assert_allclose(np.array([float(v) for v in m.nu_r1]), -f * cur, atol=1e-15)
