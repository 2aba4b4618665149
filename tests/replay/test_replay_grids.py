"""A replay file as read (time from its first row, blank logged cells as NaN) and its histories
on the controller and sample grids (units: cm -> m, deg -> rad; headings through north; the
initial pose from the first row), the batch horizon: made-up files, no compile."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mmauv_jax.config import replay as rpl
from mmauv_jax.config.loading import ConfigError, load_config

GLIDER = ("vehicle.preset=seaglider", "scenario.dt=0.05", "scenario.t_end=4", "scenario.output_every_s=1")


def _csv(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_file_is_read_from_its_first_row_with_blank_logged_cells_as_nan(tmp_path):
    p = _csv(tmp_path, "t,battery_x_cm,vbd_cc,battery_roll_deg,z,psi_deg\n"
                       "100,1,0,0,2.0,350\n101,1,0,0,,nan\n103,1,0,0,3.0,10\n")
    f = rpl.read_replay_file(p)
    np.testing.assert_array_equal(f.t, [0.0, 1.0, 3.0])  # the run starts at the first row
    assert f.duration == 3.0
    np.testing.assert_array_equal(f.columns["z"], [2.0, np.nan, 3.0])
    with pytest.raises(ConfigError, match=r"line 3: column 'vbd_cc' is not finite"):
        rpl.read_replay_file(_csv(tmp_path, "t,vbd_cc\n0,1\n1,\n", "bad.csv"))


def test_logged_outputs_on_the_sample_grid_unwrap_headings_through_north(tmp_path):
    p = _csv(tmp_path, "t,battery_x_cm,vbd_cc,battery_roll_deg,z,psi_deg,theta_deg\n"
                       "0,1,0,0,2.0,350,nan\n1,1,0,0,,nan,nan\n3,1,0,0,4.0,10,nan\n")
    log = rpl.replay_log(rpl.read_replay_file(p), SimpleNamespace(n_samples=4, output_every_s=1.0))
    np.testing.assert_array_equal(log.valid, [1, 1, 1, 1, 0])  # 0..3 s logged, 4 s beyond the end
    np.testing.assert_allclose(log.psi_deg[:4], [350.0, 350.0 + 20 / 3, 350.0 + 40 / 3, 370.0])
    np.testing.assert_allclose(log.z[:4], [2.0, 2.0 + 2 / 3, 2.0 + 4 / 3, 4.0])  # across the missing sample
    assert np.isnan(log.z[4]) and np.isnan(log.theta_deg).all() and np.isnan(log.zdot).all()


def test_glider_histories_on_the_controller_grid_in_si_from_the_first_rows_pose(tmp_path):
    p = _csv(tmp_path, "t,battery_x_cm,vbd_cc,battery_roll_deg,z,theta_deg,phi_deg,psi_deg\n"
                       "0,2.0,-100,10,5.0,-20,3,45\n4,-1.0,100,-30,9.0,15,-2,90\n")
    opts = load_config(None, GLIDER).options()
    inp = rpl.replay_inputs(rpl.read_replay_file(p), opts)
    t = np.arange(81) * 0.05
    np.testing.assert_allclose(inp.r_d, (2.0 - 0.75 * t) / 100.0, rtol=1e-12)  # cm -> m
    np.testing.assert_allclose(inp.vbd, -100.0 + 50.0 * t, rtol=1e-12)  # cc as logged
    np.testing.assert_allclose(inp.battery_roll, np.radians(10.0 - 10.0 * t), rtol=1e-12)
    assert inp.r_px0 == pytest.approx(0.02, rel=1e-12)
    assert (inp.z0, inp.theta0, inp.phi0, inp.psi0) == pytest.approx(
        (5.0, np.radians(-20.0), np.radians(3.0), np.radians(45.0)), rel=1e-12)
    assert inp.thrust is None and inp.delta is None and inp.rpm is None


def test_the_horizon_is_the_longest_log_in_whole_samples():
    files = [SimpleNamespace(duration=2.5, path="a.csv"), SimpleNamespace(duration=7.3, path="b.csv")]
    assert rpl.horizon(files, 1.0) == 7.0 and rpl.horizon(files, 2.0) == 6.0
    with pytest.raises(ConfigError, match=r"a.csv: lasts 0.5 s, shorter than scenario.output_every_s = 1 s"):
        rpl.horizon([SimpleNamespace(duration=0.5, path="a.csv")], 1.0)


def test_a_remus_replay_runs_neither_of_its_autopilot_laws():
    opts = load_config(None, ["vehicle.preset=remus100"]).options()
    assert rpl.open_loop_laws(opts) == {"depth_law": "pi_sat", "heading_law": "none"}
