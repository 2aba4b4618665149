"""`mmauv fit` bad input: every class is refused with exit 2 before any compute, naming the key or
the log; the [fit] table's parsing (folders, windows, priors, channels)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config.loading import ConfigError, load_config
from mmauv_jax.fit.logs import load_logs
from mmauv_jax.fit.spec import parse_fit

REMUS_HEAD = '[vehicle]\npreset = "remus100"\n[scenario]\ndt = 0.05\n'


def remus_log(path, rpm=True, n=41):
    t = np.arange(n) * 0.5
    df = pd.DataFrame({"t": t, "delta_dp_deg": 2.0 + 0 * t, "delta_rudder_deg": 0 * t,
                       "z": 0.05 * t, "theta_deg": -1.0 + 0 * t, "zdot": 0.05 + 0 * t})
    if rpm:
        df["rpm"] = 1000.0
    df.to_csv(path, index=False)
    return path


def write_cfg(tmp_path, fit_body, head=REMUS_HEAD):
    logs = tmp_path / "logs"
    logs.mkdir(exist_ok=True)
    for name in ("a", "b"):
        remus_log(logs / f"{name}.csv")
    remus_log(tmp_path / "held.csv")
    cfg = tmp_path / "fit.toml"
    cfg.write_text(head + fit_body.format(logs=logs, held=tmp_path / "held.csv"))
    return cfg


GOOD = '''[fit]
logs = ["{logs}"]
held_out = ["{held}"]
iterations = 2
sample_every_s = 0.5
[fit.params]
"vehicle.T_heave" = {{ lo = 2.0, hi = 100.0 }}
"vehicle.zeta_pitch" = {{ init = 0.5, lo = 0.1, hi = 3.0, prior = 0.8, weight = 2.0 }}
[fit.channels]
pitch_deg = 1.0
zdot = 100.0
[fit.windows]
a = [1.0, 15.0]
'''


def run_cli(cfg, tmp_path, *extra, out="out"):
    return main(["fit", str(cfg), "--out", str(tmp_path / out), *extra])


def test_good_config_parses_and_checks(tmp_path, capsys):
    cfg = write_cfg(tmp_path, GOOD)
    spec = parse_fit(load_config(cfg))
    assert [p.name for p in spec.logs] == ["a.csv", "b.csv"]  # a folder: its files, sorted
    assert spec.keys == ("vehicle.T_heave", "vehicle.zeta_pitch")
    assert spec.params[0].bounds.init == 20.0  # the REMUS preset's value is the start
    assert (spec.params[1].prior, spec.params[1].weight) == (0.8, 2.0)
    assert spec.window_of(spec.logs[0]) == (1.0, 15.0) and spec.window_of(spec.logs[1])[1] == np.inf
    assert spec.channels == {"pitch_deg": 1.0, "depth_m": 0.0, "zdot": 100.0, "roll_deg": 0.0,
                             "heading_deg": 0.0}
    assert spec.gradient == "forward"  # auto: 2 parameters
    train, held = load_logs(load_config(cfg), spec)
    assert [lg.name for lg in train] == ["a", "b"] and [lg.name for lg in held] == ["held"]
    assert set(train[0].channels) == {"pitch_deg", "depth_m", "zdot"}
    assert run_cli(cfg, tmp_path, "--check") == 0
    assert "config OK" in capsys.readouterr().out
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("change, needle", [
    # a parameter that is not a batchable key
    (('"vehicle.T_heave" = {{ lo = 2.0, hi = 100.0 }}', '"scenario.integrator" = {{ lo = 0, hi = 1 }}'),
     "'scenario.integrator' is a static setting"),
    (('"vehicle.T_heave" = {{ lo = 2.0, hi = 100.0 }}', '"vehicle.r_bg" = {{ lo = 0, hi = 1 }}'),
     "'vehicle.r_bg' is of kind vec3, not a batchable float key"),
    (('"vehicle.T_heave" = {{ lo = 2.0, hi = 100.0 }}', '"vehicle.T_heav" = {{ lo = 2.0, hi = 100.0 }}'),
     "unknown key 'vehicle.T_heav' (did you mean 'vehicle.T_heave'?)"),
    # bounds that exclude the start (the config value, or init)
    (('"vehicle.T_heave" = {{ lo = 2.0, hi = 100.0 }}', '"vehicle.T_heave" = {{ lo = 30.0, hi = 100.0 }}'),
     "fit.params.vehicle.T_heave: start value 20 (the config value of vehicle.T_heave) is outside"),
    (("init = 0.5", "init = 5.0"), "start value 5 (init) is outside the bounds [lo, hi] = [0.1, 3]"),
    (("prior = 0.8, weight = 2.0", "prior = 0.8"), "has no effect with weight = 0"),
    (("pitch_deg = 1.0\nzdot = 100.0", "pitch = 1.0"),
     "fit.channels.pitch: unknown channel; allowed pitch_deg, depth_m, zdot, roll_deg, heading_deg"),
    (("pitch_deg = 1.0\nzdot = 100.0", "pitch_deg = 1.0\nzdot = -1.0"), "fit.channels.zdot = -1 must be >= 0"),
    (("pitch_deg = 1.0\nzdot = 100.0", "pitch_deg = 0.0"),
     "fit.channels: every weight is 0; give at least one channel a weight > 0"),
    (("a = [1.0, 15.0]", "c = [1.0, 15.0]"), "fit.windows.c: no log of that name"),
    (("a = [1.0, 15.0]", "a = [15.0, 1.0]"), "need 0 <= t0 < t1"),
    (("sample_every_s = 0.5", "sample_every_s = 0.07"), "must be a whole multiple of scenario.dt"),
    (("iterations = 2", "iterations = 0"), "fit.iterations = 0 must be a positive integer"),
    (("iterations = 2", "iteration = 2"), "fit.iteration: unknown key (did you mean 'iterations'?)"),
])
def test_bad_config_exits_2_naming_it(tmp_path, capsys, change, needle):
    cfg = write_cfg(tmp_path, GOOD.replace(*change))
    assert run_cli(cfg, tmp_path) == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert not (tmp_path / "out").exists()


def test_held_out_log_also_fitted_is_refused(tmp_path, capsys):
    cfg = write_cfg(tmp_path, GOOD.replace('held_out = ["{held}"]', 'held_out = ["{logs}/b.csv"]'))
    assert run_cli(cfg, tmp_path) == 2
    err = capsys.readouterr().err
    assert "fit.held_out" in err and "b.csv" in err and "is also a fitted log" in err


def test_log_the_vehicle_cannot_replay_is_refused(tmp_path, capsys):
    cfg = write_cfg(tmp_path, GOOD)
    remus_log(tmp_path / "logs" / "b.csv", rpm=False)  # the REMUS needs its propeller's rpm
    assert run_cli(cfg, tmp_path) == 2
    err = capsys.readouterr().err
    assert "b.csv cannot be replayed on this vehicle" in err and "no column 'rpm'" in err
    # a thesis-vehicle log has no glider actuators
    cfg2 = write_cfg(tmp_path, GOOD.replace('"vehicle.T_heave"', '"vehicle.hd_a"').replace(
        "lo = 2.0, hi = 100.0", "lo = 0.001, hi = 0.01"), head='[vehicle]\npreset = "seaglider"\n'
        '[scenario]\ndt = 0.05\nreference = "glide"\n')
    assert run_cli(cfg2, tmp_path) == 2
    assert "cannot be replayed on this vehicle" in capsys.readouterr().err


def test_missing_log_and_empty_folder(tmp_path, capsys):
    cfg = write_cfg(tmp_path, GOOD.replace('held_out = ["{held}"]', 'held_out = ["nowhere.csv"]'))
    assert run_cli(cfg, tmp_path) == 2
    assert "fit.held_out: replay file 'nowhere.csv' not found" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    cfg = write_cfg(tmp_path, GOOD.replace('held_out = ["{held}"]', f'held_out = ["{tmp_path / "empty"}"]'))
    assert run_cli(cfg, tmp_path) == 2
    assert "holds no replay files" in capsys.readouterr().err


def test_existing_output_folder_needs_force(tmp_path, capsys):
    cfg = write_cfg(tmp_path, GOOD)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "old.txt").write_text("x")
    assert run_cli(cfg, tmp_path, "--check") == 2
    err = capsys.readouterr().err
    assert "--out" in err and "is not empty" in err and "--force" in err
    assert run_cli(cfg, tmp_path, "--check", "--force") == 0
    with pytest.raises(ConfigError, match="fit.logs: missing"):
        parse_fit(load_config(write_cfg(tmp_path, "[fit]\n[fit.params]\n"
                                        '"vehicle.T_heave" = {{ lo = 2.0, hi = 100.0 }}\n')))


GLIDER = '''[vehicle]
preset = "seaglider"
[scenario]
reference = "glide"
dt = 0.05
[fit]
logs = ["{d}/sg175_colvos_d013.eng", "{d}/sg195_tropics_d041_descent.eng"]
held_out = ["{d}/sg195_tropics_d137_apogee.eng", "{d}/sg194_colvos_d010.eng"]
[fit.params]
"vehicle.hd_a" = {{ lo = 0.001, hi = 0.02 }}
"vehicle.battery_zero_cm" = {{ lo = -1.5, hi = 1.5, per = "glider" }}
"vehicle.r_bg[2]" = {{ lo = 0.0005, hi = 0.02, per = "glider" }}
"vehicle.vbd_neutral_cc" = {{ lo = -100.0, hi = 100.0, per = "log" }}
'''


def glider_cfg(tmp_path, body=GLIDER):
    from mmauv_jax.output.seaglider import SAMPLE_DIR

    cfg = tmp_path / "glider.toml"
    cfg.write_text(body.format(d=SAMPLE_DIR))
    return cfg


def test_per_glider_parameters_and_their_starts(tmp_path):
    """Seaglider dives read from their .eng/.log; a per-glider key has one value per glider,
    starting at that glider's own log value; a held-out dive of a fitted glider uses its
    glider's value, one of an unseen glider its own."""
    from mmauv_jax.fit.groups import build_layout
    from mmauv_jax.output import seaglider as sg

    cfg = load_config(glider_cfg(tmp_path))
    spec = parse_fit(cfg)
    train, held = load_logs(cfg, spec)
    assert [lg.vehicle for lg in train + held] == ["sg175", "sg195", "sg195", "sg194"]
    lay = build_layout(spec, train, held)
    assert lay.names == ("vehicle.hd_a", "vehicle.battery_zero_cm@sg175",
                         "vehicle.battery_zero_cm@sg195", "vehicle.r_bg[2]@sg175",
                         "vehicle.r_bg[2]@sg195", "vehicle.vbd_neutral_cc@sg175_colvos_d013",
                         "vehicle.vbd_neutral_cc@sg195_tropics_d041_descent")
    own = {lg.name: sg.glider_overrides(lg.replay.metadata)["vehicle.r_bg"][2] for lg in train + held}
    assert lay.start[3] == pytest.approx(own["sg175_colvos_d013"])  # $PITCH_GAIN of sg175's log
    assert lay.start[4] == pytest.approx(own["sg195_tropics_d041_descent"])
    assert lay.start[0] == pytest.approx(0.0038) and lay.start[1] == lay.start[2] == 0.0  # config
    np.testing.assert_array_equal(lay.train_idx, [[0, 1, 3, 5], [0, 2, 4, 6]])
    x = np.arange(7.0) + 10.0
    held_values = lay.held_values(x)
    np.testing.assert_array_equal(held_values[0], [10.0, 12.0, 14.0, 0.0])  # sg195's; its own VBD 0
    assert held_values[1][:2].tolist() == [10.0, 0.0]  # sg194: the shared hd_a, its own zero
    assert held_values[1][2] == pytest.approx(own["sg194_colvos_d010"])
    # the per-row derivatives summed onto the slots
    jac = np.arange(1.0, 2 * 4 + 1).reshape(2, 1, 1, 4)
    np.testing.assert_array_equal(lay.free_jacobian(jac)[:, 0, 0], [[1, 2, 0, 3, 0, 4, 0],
                                                                  [5, 0, 6, 0, 7, 0, 8]])
    np.testing.assert_array_equal(lay.free_gradient(jac[:, 0, 0], np.array([True, True])),
                                  [6, 2, 6, 3, 7, 4, 8])  # the shared hd_a: both rows' sum
    np.testing.assert_array_equal(lay.free_gradient(jac[:, 0, 0], np.array([True, False])),
                                  [1, 2, 0, 3, 0, 4, 0])  # a dropped row adds nothing


def test_component_key_sets_one_component():
    from mmauv_jax.fit.objective import apply_values

    p = load_config(None, ["vehicle.preset=seaglider"]).params()
    q = apply_values(p, ("vehicle.r_bg[2]", "vehicle.hd_a"), np.array([0.007, 0.002]))
    np.testing.assert_allclose(np.asarray(q.vehicle.r_bg), [0.0, 0.0, 0.007])
    assert float(q.vehicle.hd_a) == 0.002 and float(q.vehicle.hd_b) == float(p.vehicle.hd_b)


@pytest.mark.parametrize("change, needle", [
    (('per = "log"', 'per = "dive"'), "fit.params.vehicle.vbd_neutral_cc.per = 'dive': allowed 'all', 'glider', 'log'"),
    (('"vehicle.r_bg[2]"', '"vehicle.hd_a[2]"'), "'vehicle.hd_a' is not a vec3 key"),
    (("lo = 0.0005, hi = 0.02", "lo = 0.0025, hi = 0.02"),
     "fit.params.vehicle.r_bg[2]: the start of 'sg175' is its log's own value"),
    (("sg175_colvos_d013.eng", "sg175_colvos_d013.log"), "is not a replay file"),
])
def test_bad_glider_config_exits_2_naming_it(tmp_path, capsys, change, needle):
    cfg = glider_cfg(tmp_path, GLIDER.replace(*change))
    assert run_cli(cfg, tmp_path, "--check") == 2
    err = capsys.readouterr().err
    assert needle in err, err


def test_eng_without_log_and_per_glider_without_vehicle(tmp_path, capsys):
    from mmauv_jax.output.seaglider import SAMPLE_DIR

    (tmp_path / "d.eng").write_text((SAMPLE_DIR / "sg175_colvos_d013.eng").read_text())
    cfg = glider_cfg(tmp_path, GLIDER.replace("{d}/sg175_colvos_d013.eng", str(tmp_path / "d.eng")))
    assert run_cli(cfg, tmp_path, "--check") == 2
    assert "without its .log beside it (d.log not found)" in capsys.readouterr().err
    cfg = write_cfg(tmp_path, GOOD.replace("lo = 2.0, hi = 100.0 }}", 'lo = 2.0, hi = 100.0, per = "glider" }}'))
    assert run_cli(cfg, tmp_path, "--check") == 2
    assert "per = 'glider', but log 'a' does not say which vehicle" in capsys.readouterr().err


def test_sample_dives_import_and_stay_small():
    """Every sample dive reads (its .eng with its .log), the README names it and its source
    file, and the whole sample set stays under 1 MB."""
    from mmauv_jax.output import seaglider as sg

    readme = (sg.SAMPLE_DIR / "README.md").read_text()
    for name in sg.SAMPLE_DIVES:
        df, meta, _ = sg.import_dive(*sg.sample_dive(name))
        assert len(df) > 50 and np.all(np.diff(df["t"]) > 0), name
        assert f"`{name}`" in readme and meta["seaglider"]["log"]["ID"] in (175, 194, 195)
        dive = int(meta["seaglider"]["log"]["DIVE"])
        assert f"p{int(meta['seaglider']['log']['ID'])}{dive:04d}.eng" in readme, name
    assert sum(p.stat().st_size for p in sg.SAMPLE_DIR.iterdir()) < 1_000_000
