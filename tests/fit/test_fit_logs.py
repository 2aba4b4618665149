"""The fit's comparison grid (`fit.logs.grid_targets`) on made-up logs: its length, the mask of
a log's window, end and gaps, unwrapped headings, zero targets where masked, counts; and what a
log carries from its replay file (battery inputs in cm, the vehicle's id, its own values)."""
from types import SimpleNamespace

import numpy as np
import pytest

from mmauv_jax.config import replay as rpl
from mmauv_jax.config.loading import ConfigError, load_config
from mmauv_jax.fit.logs import (
    Log,
    grid_targets,
    load_logs,
    log_from_replay,
    log_overrides,
    read_log_file,
    window_list,
)
from mmauv_jax.fit.spec import CHANNELS, parse_fit

PITCH, HEAD = list(CHANNELS).index("pitch_deg"), list(CHANNELS).index("heading_deg")


def _log(name, t, **channels):
    return Log(name, np.asarray(t, float), {k: np.asarray(v, float) for k, v in channels.items()}, {})


def _two_logs():
    # a: 0..5 s, pitch missing at 3 s, heading across north; b: 0..6 s, pitch only
    a = _log("a", np.arange(6.0), pitch_deg=[0, 1, 2, np.nan, 4, 5],
             heading_deg=[350, 10, 30, 50, 70, 90])
    b = _log("b", [0.0, 2.0, 4.0, 6.0], pitch_deg=[0, 2, 4, 6])
    return a, b


def test_grid_mask_follows_windows_ends_and_gaps():
    a, b = _two_logs()
    g = grid_targets([a, b], 0.5, 0.1, [(1.0, 4.5), (0.0, 10.0)])
    np.testing.assert_allclose(g.t, np.arange(13) * 0.5)  # to b's end, 6 s, included
    # a: 1.0, 1.5 and 4.5 inside the window [1, 4.5] (both ends kept); 2.5, 3.0, 3.5 next to the
    # missing sample; 5.0 .. 6.0 outside the window. (2.0 and 4.0, exactly on a sample beside
    # the gap, are left out of the check.)
    sure = np.ones(13, bool)
    sure[[4, 8]] = False
    want_a = np.isin(np.arange(13), [2, 3, 9]).astype(float)
    np.testing.assert_array_equal(g.mask[0, PITCH][sure], want_a[sure])
    np.testing.assert_array_equal(g.mask[1, PITCH], np.ones(13))  # b's last sample (6 s) counts
    np.testing.assert_allclose(g.target[0, PITCH], np.where(g.mask[0, PITCH] > 0, g.t, 0.0))  # 0 masked
    np.testing.assert_allclose(g.target[1, PITCH], g.t)
    assert not g.mask[1, HEAD].any() and not g.target[1, HEAD].any()  # b logged no heading
    # the heading interpolated through north: 350 -> 370 (= 10), so 380 at 1.5 s (not 20)
    np.testing.assert_array_equal(g.mask[0, HEAD], np.isin(np.arange(13), range(2, 10)))
    np.testing.assert_allclose(g.target[0, HEAD][2:10], [370, 380, 390, 400, 410, 420, 430, 440])
    counts = g.counts()
    assert counts.shape == (len(CHANNELS),)
    assert counts[HEAD] == 8 and counts[PITCH] == 4 + 13 and counts.sum() == 8 + 17


def test_grid_length_ends_at_the_longest_window_and_steps_round():
    a, _ = _two_logs()
    g = grid_targets([a], 0.5, 0.1, [(0.0, 4.0)])
    assert g.n_samples == 9 and g.t[-1] == 4.0  # min(the log's 5 s, its window's 4 s) / 0.5 + 1
    assert grid_targets([a], 0.5, 0.1, [(0.0, 1e9)]).n_samples == 11
    assert grid_targets([a], 0.3, 0.1, [(0.0, 1e9)]).steps_per_sample == 3  # 0.3 / 0.1 = 2.999...
    assert grid_targets([a], 0.5, 0.1, [(0.0, 1e9)], n_samples=20).n_samples == 20


def test_a_log_named_in_fit_windows_gets_its_own_window():
    spec = SimpleNamespace(windows={"b": (5.0, 9.0)}, window=(0.0, 1e9))
    assert window_list(spec, _two_logs()) == [(0.0, 1e9), (5.0, 9.0)]


def test_a_log_from_a_replay_file_keeps_battery_cm_and_the_vehicle_id():
    t = np.array([0.0, 1.0, 2.0])
    cols = {"battery_x_cm": np.array([1.5, 2.0, -0.5]), "vbd_cc": np.array([0.0, -100.0, 50.0]),
            "theta_deg": np.array([-20.0, -19.0, -18.0])}
    f = rpl.ReplayFile("/x/dive7.csv", t, cols, {"seaglider": {"log": {"ID": 5.0}}})
    lg = log_from_replay(f)
    np.testing.assert_allclose(lg.inputs["battery_x_cm"], [1.5, 2.0, -0.5])  # cm, as logged
    np.testing.assert_array_equal(lg.inputs["vbd_cc"], cols["vbd_cc"])
    np.testing.assert_array_equal(lg.channels["pitch_deg"], cols["theta_deg"])
    assert lg.name == "dive7" and lg.vehicle == "sg005"  # $ID 5 as the basestation names it
    f2 = rpl.ReplayFile("/x/d.csv", t, cols, {"vehicle_id": "auv-2", "seaglider": {"log": {"ID": 5.0}}})
    assert log_from_replay(f2).vehicle == "auv-2"  # vehicle_id first


def test_a_log_shorter_than_the_sample_step_is_refused(tmp_path):
    from tests.fit.test_fit_input import GOOD, write_cfg

    cfg = load_config(write_cfg(tmp_path, GOOD.replace("sample_every_s = 0.5", "sample_every_s = 25.0")))
    with pytest.raises(ConfigError, match=r"fit.logs: .*a.csv lasts 20 s, shorter than "
                                          r"fit.sample_every_s = 25 s"):
        load_logs(cfg, parse_fit(cfg))


def test_a_dives_own_values_skip_keys_set_or_fitted(tmp_path):
    """log_overrides: the glider's .log values, except a key the config sets (rho_w) or the fit
    fits (hd_a); the others (hd_b) are the log's."""
    from mmauv_jax.output import seaglider as sg
    from tests.fit.test_fit_input import GLIDER, glider_cfg

    body = GLIDER.replace("[scenario]", "[environment]\nrho_w = 1020.0\n[scenario]")
    cfg = load_config(glider_cfg(tmp_path, body))
    spec = parse_fit(cfg)
    dive = read_log_file(spec.logs[0])
    own = sg.glider_overrides(dive.metadata)
    over = log_overrides(cfg, spec, dive)
    assert "environment.rho_w" in own and "environment.rho_w" not in over
    assert "vehicle.hd_a" in own and "vehicle.hd_a" not in over
    assert over["vehicle.hd_b"] == own["vehicle.hd_b"] == dive.metadata["seaglider"]["log"]["HD_B"]
