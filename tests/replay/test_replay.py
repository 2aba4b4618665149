"""Replay (scenario.reference = "replay"): a closed-loop run's own recorded inputs reproduce it,
a batch of logs of different lengths equals its single runs, bad files exit 2 naming the file,
line and column."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config import replay as rpl
from mmauv_jax.config.loading import ConfigError, load_config
from mmauv_jax.output import io
from mmauv_jax.sim.replay import replay_errors, run_replays
from mmauv_jax.sim.single import run_single

STATE = ("z", "theta_deg", "phi_deg", "psi_deg", "u", "v", "w", "p", "q", "r", "x_n", "y_n", "r_px",
         "v_px")
THESIS = ("scenario.t_end=20", "scenario.dt=0.01", "scenario.output_every_s=0.01", "scenario.t_dive=2",
          "scenario.t_rise=14")
REMUS = ("vehicle.preset=remus100", "control.depth_law=pi_sat", "scenario.integrator=semi_implicit_euler",
         "scenario.dt=0.02",
         "scenario.output_every_s=0.02", "scenario.t_end=20", "scenario.t_dive=2", "scenario.z_step=5")

GLIDER = ("vehicle.preset=seaglider", "scenario.reference=glide", "scenario.dt=0.05",
          "scenario.output_every_s=0.05", "scenario.t_end=300", "scenario.glide_depth=15",
          "scenario.heading_cmd_deg=60")


def closed_loop(sets, path):
    trace, _ = run_single(load_config(None, sets))
    io.write_parquet(trace, path)
    return trace


def replayed(sets, path):
    return run_single(load_config(None, tuple(sets) + ("scenario.reference=replay",
                                                       f"scenario.replay_file={path}")))


@pytest.mark.parametrize("sets", [THESIS, REMUS, GLIDER], ids=["thesis", "remus100", "seaglider"])
def test_replay_of_a_closed_loop_run_reproduces_it(sets, tmp_path):
    path = tmp_path / "run.parquet"
    ref = closed_loop(sets, path)
    trace, metrics = replayed(sets, path)
    assert not metrics["diverged"]
    assert len(trace) == len(ref)
    # the run moves: a wrong replay cannot pass by standing still
    assert np.ptp(ref["z"]) > 0.5 and np.ptp(ref["theta_deg"]) > 3.0
    for c in STATE + ("delta_dp_deg", "thrust_N", "rpm", "delta_rudder_deg", "vbd_cc", "battery_x_cm",
                      "battery_roll_deg"):
        err = float(np.max(np.abs(trace[c].to_numpy() - ref[c].to_numpy())))
        assert err < 1e-9, (c, err)


def test_csv_and_batch_of_logs_of_different_lengths(tmp_path):
    path = tmp_path / "run.parquet"
    ref = closed_loop(THESIS, path)
    short = ref[ref["t"] <= 12.0 + 1e-9]
    short.to_csv(tmp_path / "short.csv", index=False)
    files = [rpl.read_replay_file(path), rpl.read_replay_file(tmp_path / "short.csv")]
    cfg = load_config(None, THESIS)
    opts = rpl.options_for(files, cfg.options())
    assert opts.t_end == pytest.approx(20.0)
    trace, log, metrics = run_replays(files, cfg.params(), opts)
    assert log.valid.shape == (2, opts.n_samples + 1)
    assert log.valid[0].all() and log.valid[1].sum() == len(short)
    # both reproduce the closed loop where they have data; the short one holds its last inputs
    n = len(short)
    for c in STATE:
        assert np.max(np.abs(trace[c][0] - ref[c].to_numpy())) < 1e-9, c
        assert np.max(np.abs(trace[c][1][:n] - ref[c].to_numpy()[:n])) < 1e-9, c
    assert np.max(np.abs(trace["thrust_N"][1][n:] - short["thrust_N"].iloc[-1])) == 0.0
    for k in ("rms_replay_depth_m", "rms_replay_pitch_deg", "rms_replay_zdot"):
        assert np.all(metrics[k] < 1e-9), (k, metrics[k])


def test_replay_errors_are_rms_over_valid_samples_with_wrapped_heading():
    t = np.zeros((1, 4))
    trace = {"z": t + [[1.0, 2.0, 3.0, 9.0]], "theta_deg": t, "phi_deg": t, "zdot": t,
             "psi_deg": t + [[359.0, 1.0, 0.0, 0.0]]}
    log = rpl.ReplayLog(z=t + [[1.0, 1.0, 1.0, 0.0]], theta_deg=t + [[np.nan, 2.0, 2.0, 2.0]],
                        phi_deg=t, psi_deg=t + [[1.0, 359.0, 0.0, 0.0]], zdot=t,
                        valid=np.array([[1.0, 1.0, 1.0, 0.0]]))
    e = {k: float(v[0]) for k, v in replay_errors(trace, log).items()}
    assert e["rms_replay_depth_m"] == pytest.approx(np.sqrt((0 + 1 + 4) / 3))  # 9 - 0 is beyond the log
    assert e["rms_replay_pitch_deg"] == pytest.approx(2.0)  # the NaN sample skipped
    assert e["rms_replay_heading_deg"] == pytest.approx(np.sqrt((4 + 4 + 0) / 3))  # 359 vs 1: 2 deg


def _write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, message", [
    ("t,thrust_N,r_px,delta_dp_deg\n0,1,0,0\n1,1,0,0\n1,1,0,0\n", "line 4: column 't' is not increasing"),
    ("t,thrust_N,r_px,delta_dp_deg\n0,1,0,0\n1,abc,0,0\n", "line 3: column 'thrust_N': 'abc' is not a number"),
    ("t,r_px,delta_dp_deg\n0,0,0\n1,0,0\n", "no column 'thrust_N'"),
    ("t,thrust_N,delta_dp_deg\n0,1,0\n1,1,0\n", "no mass column"),
    ("t,thrust_N,r_px,delta_dp_deg,rpm\n0,1,0,0,0\n1,1,0,0,900\n", "column 'rpm' is an actuator"),
    ("t,thrust_N,r_px,delta_dp_deg,vbd_cc\n0,1,0,0,0\n1,1,0,0,-100\n", "column 'vbd_cc' is an actuator"),
    ("time,thrust_N\n0,1\n", "no time column 't'"),
])
def test_bad_replay_files_exit_2_naming_file_line_and_column(text, message, tmp_path, capsys):
    p = _write(tmp_path, text)
    rc = main(["simulate", "--set", "scenario.reference=replay", "--set", f"scenario.replay_file={p}",
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and str(p) in err and message in err, err
    assert not (tmp_path / "o").exists()


def test_missing_file_and_missing_key_exit_2(tmp_path, capsys):
    rc = main(["simulate", "--check", "--set", "scenario.reference=replay", "--set",
               f"scenario.replay_file={tmp_path / 'nope.parquet'}"])
    assert rc == 2 and "nope.parquet" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="needs scenario.replay_file"):
        load_config(None, ["scenario.reference=replay"])


def test_a_remus_log_on_the_thesis_vehicle_is_refused(tmp_path):
    df = pd.DataFrame({"t": [0.0, 1.0], "delta_dp_deg": [0.0, 1.0], "delta_rudder_deg": [0.0, 2.0],
                       "rpm": [1000.0, 1000.0]})
    df.to_csv(tmp_path / "remus.csv", index=False)
    ok = load_config(None, ["vehicle.preset=remus100", "scenario.reference=replay",
                            f"scenario.replay_file={tmp_path / 'remus.csv'}", "scenario.dt=0.02"])
    assert ok.options().t_end == pytest.approx(1.0)  # the file's duration
    with pytest.raises(ConfigError, match="column 'delta_rudder_deg' is an actuator that vehicle.preset = "
                                          "'lovdal2021'"):
        load_config(None, ["scenario.reference=replay", f"scenario.replay_file={tmp_path / 'remus.csv'}"])
    with pytest.raises(ConfigError, match="open loop: control.heading_law = 'pid' is not allowed"):
        load_config(None, ["vehicle.preset=remus100", "control.heading_law=pid", "scenario.reference=replay",
                           f"scenario.replay_file={tmp_path / 'remus.csv'}", "scenario.dt=0.02"])


def test_sweep_and_tune_refuse_a_replay_before_any_compute(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text("t,thrust_N,r_px,delta_dp_deg\n0,10,0,0\n5,10,0,0\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[scenario]\nreference = "replay"\nreplay_file = "{log}"\n[sweep.axes]\n'
                   '"control.u_ref" = [1.0, 1.2]\n[tune]\n')
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "s")]) == 2
    assert "'replay' is not swept" in capsys.readouterr().err and not (tmp_path / "s").exists()
    assert main(["tune", str(cfg), "--out", str(tmp_path / "t")]) == 2
    assert "no gains to tune" in capsys.readouterr().err and not (tmp_path / "t").exists()
    # a replay_file without the replay reference has no effect: warned about
    assert main(["simulate", "--check", "--set", f"scenario.replay_file={log}"]) == 0
    assert "scenario.replay_file = " in capsys.readouterr().err


def test_the_run_starts_at_rest_in_the_first_rows_pose(tmp_path):
    # a 20 s log on THESIS's grid: the compiled replay of test_replay_..._reproduces_it[thesis]
    log = tmp_path / "pose.csv"
    log.write_text("t,thrust_N,r_px,delta_dp_deg,z,theta_deg,phi_deg,psi_deg\n"
                   "0,0,0.2,0,5.0,10.0,3.0,45.0\n20,0,-0.1,0,9.0,-4.0,-2.0,90.0\n")  # the LAST row differs
    trace, _ = run_single(load_config(None, [*THESIS, "scenario.reference=replay", f"scenario.replay_file={log}"]))
    first = trace.iloc[0]
    assert (first["z"], first["theta_deg"], first["phi_deg"], first["psi_deg"], first["r_px"]) == pytest.approx(
        (5.0, 10.0, 3.0, 45.0, 0.2), abs=1e-12)
    assert first["u"] == first["w"] == first["q"] == 0.0  # at rest
