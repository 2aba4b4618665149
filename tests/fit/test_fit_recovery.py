"""`mmauv fit` on logs the simulator made with known parameters plus sensor noise: the fit recovers
each parameter within its stated tolerance from a start 30 % off, its reported uncertainty covers
the truth, the held-out errors fall, and the outputs hold what docs/fit.md says.

* the REMUS 100's damping (T_heave, zeta_pitch) from replays of its own plane steps (and, on the
  same batch, the reverse-mode gradient against the forward mode and central differences);
* the Seaglider's flight-model coefficients (hd_a, hd_b) and its battery zero (per glider) from
  replays of its own dives (a dive leg, a battery move, the apogee, a climb).
Each test's logs are made by the fit's own compiled program at the true values (one compile).
"""
from __future__ import annotations

import json
import tomllib

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config.loading import load_config
from mmauv_jax.output import io

NOISE = {"z": 0.005, "theta_deg": 0.02, "zdot": 0.002}  # white sensor noise (m, deg, m/s)
OUTPUTS = (("theta_deg", 0), ("z", 1), ("zdot", 2), ("phi_deg", 3), ("psi_deg", 4))  # CHANNELS order


def write_logs(tmp_path, inputs, start, meta=None, outputs=None):
    """Replay files of actuator histories `inputs[name]` (columns, rows every grid step); the
    logged channels `outputs[name]` (C, N) on those rows, else the start pose `start`."""
    paths = {}
    for name, cols in inputs.items():
        df = pd.DataFrame(cols)
        for col, ch in OUTPUTS:
            df[col] = outputs[name][ch] if outputs is not None else start.get(col, 0.0) + 0 * df["t"]
        paths[name] = tmp_path / f"{name}.parquet"
        io.write_parquet(df, paths[name], meta or {})
    return paths


def simulated_logs(tmp_path, cfg_path, inputs, start, truth, noise, meta=None, seed=0):
    """The logs the fit's own compiled program replays at the true parameter values (the
    batches as `fit.optimise.run_fit` forms them, so `mmauv fit` compiles nothing more), with
    white noise `noise[column]` on every sample but the first (the replay's start pose)."""
    from mmauv_jax.fit.logs import grid_targets, load_logs, window_list
    from mmauv_jax.fit.objective import FitProblem, segment_samples
    from mmauv_jax.fit.optimise import LogBatch, fit_options
    from mmauv_jax.fit.spec import parse_fit

    write_logs(tmp_path, inputs, start, meta)
    cfg = load_config(cfg_path)
    spec = parse_fit(cfg)
    train, held = load_logs(cfg, spec)
    logs = train + held
    dt = cfg.options().dt
    n = grid_targets(logs, spec.sample_every_s, dt, window_list(spec, logs)).n_samples
    opts = fit_options(cfg, spec, logs, n)
    rows = max(spec.starts * len(train), len(held))
    sim = {}
    for part in (train, held):
        grid = grid_targets(part, spec.sample_every_s, dt, window_list(spec, part), n)
        prob = FitProblem(opts, spec.gains, grid.steps_per_sample, n,
                          segment_samples(n, grid.steps_per_sample, spec.segment_steps),
                          spec.gradient, rows)
        values = np.tile([truth[k] for k in spec.keys], (len(part), 1))
        out = prob.evaluate(values, LogBatch(cfg, part, grid, opts).params, grid.target,
                            grid.mask, np.zeros(5))[3]
        sim.update({lg.name: out[i] for i, lg in enumerate(part)})
    rng = np.random.default_rng(seed)
    noisy = {}
    for name, y in sim.items():
        y = y[:, :len(inputs[name]["t"])].copy()
        for col, ch in OUTPUTS:
            if noise.get(col):
                y[ch, 1:] += rng.normal(0.0, noise[col], y.shape[1] - 1)
        noisy[name] = y
    return write_logs(tmp_path, inputs, start, meta, noisy), sim


def run_fit(tmp_path, head, logs, held, params, channels, extra=""):
    cfg = tmp_path / "fit.toml"
    cfg.write_text(head + f"[fit]\nlogs = {[str(p) for p in logs]}\nheld_out = {[str(p) for p in held]}\n"
                   + extra + "[fit.params]\n" + params + "[fit.channels]\n" + channels)
    out = tmp_path / "out"
    assert main(["fit", str(cfg), "--out", str(out)]) == 0
    return out, json.loads((out / "summary.json").read_text())


def check_recovery(summary, truth, tolerance):
    for key, value in truth.items():
        p = summary["params"][key]
        assert abs(p["start"] / value - 1.0) == pytest.approx(0.3, abs=1e-9)  # 30 % off
        err = abs(p["fitted"] - value)
        assert err < tolerance[key] * value, (key, p)  # the stated tolerance
        assert err < 3.0 * p["sigma"], (key, p)  # the uncertainty covers the truth
        assert p["sigma"] < tolerance[key] * value, (key, p)  # and is informative


REMUS_HEAD = ('[vehicle]\npreset = "remus100"\n[scenario]\nintegrator = "semi_implicit_euler"\n'
              "dt = 0.05\n")
REMUS_TRUTH = {"vehicle.T_heave": 20.0, "vehicle.zeta_pitch": 0.8}


def remus_inputs(t, plane_deg, t_flip):
    """Propeller at 1500 rpm from rest, the stern planes at +plane_deg, then -plane_deg/2."""
    return {"t": t, "rpm": 1500.0 + 0 * t, "delta_rudder_deg": 0 * t,
            "delta_dp_deg": np.where(t < 2.0, 0.0, np.where(t < t_flip, plane_deg, -0.5 * plane_deg))}


def test_remus_damping_from_replays_of_its_own_runs(tmp_path):
    """The REMUS 100's heave and pitch damping from open-loop replays of its own plane steps; the
    same batch gives the reverse-mode gradient (`loss_sums`, sim.checkpointed) equal to the
    forward-mode one and to central differences."""
    # 200 samples: 400 steps, whole checkpointed segments (sim.checkpointed.SEGMENT) and whole
    # fit segments; a remainder would add a second copy of the step to the reverse-mode program
    # (a third more compile time)
    t = np.arange(0.0, 19.9 + 1e-9, 0.1)
    inputs = {"step4": remus_inputs(t, 6.0, 10.0), "step8": remus_inputs(t, -8.0, 12.0),
              "step6": remus_inputs(t, 4.0, 8.0)}
    cfg = tmp_path / "fit.toml"
    cfg.write_text(REMUS_HEAD + f"[fit]\nlogs = {[str(tmp_path / n) + '.parquet' for n in ('step4', 'step8')]}\n"
                   f"held_out = {[str(tmp_path / 'step6.parquet')]}\n"
                   "iterations = 3\nlearning_rate = 0.1\nsample_every_s = 0.1\n[fit.params]\n"
                   '"vehicle.T_heave" = { init = 14.0, lo = 2.0, hi = 100.0 }\n'
                   '"vehicle.zeta_pitch" = { init = 0.56, lo = 0.1, hi = 3.0 }\n'
                   "[fit.channels]\npitch_deg = 1.0\ndepth_m = 1.0\nzdot = 100.0\n")
    _paths, sim = simulated_logs(tmp_path, cfg, inputs, {"z": 2.0}, REMUS_TRUTH, NOISE)
    assert np.ptp(sim["step8"][0]) > 5.0 and np.ptp(sim["step8"][1]) > 1.0  # it pitches and dives
    out = tmp_path / "out"
    assert main(["fit", str(cfg), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    check_recovery(s, REMUS_TRUTH, {"vehicle.T_heave": 0.08, "vehicle.zeta_pitch": 0.02})
    held = s["held_out"]["step6"]
    for m in ("rms_pitch_deg", "rms_depth_m", "rms_zdot"):
        assert held["after"][m] < held["before"][m], m
    # after the fit the held-out errors are the sensor noise (the model is exact)
    assert held["after"]["rms_pitch_deg"] < 1.5 * NOISE["theta_deg"]
    assert held["baseline"] is None and "skipped" in s["baseline_model"]  # no glider inputs
    # fitted.toml holds only the fitted keys and drops into a config
    fitted = tomllib.loads((out / "fitted.toml").read_text())
    assert fitted == {"vehicle": {"T_heave": s["params"]["vehicle.T_heave"]["fitted"],
                                  "zeta_pitch": s["params"]["vehicle.zeta_pitch"]["fitted"]}}
    h = pd.read_parquet(out / "history.parquet")
    assert {"iteration", "start", "loss", "vehicle.T_heave", "vehicle.zeta_pitch"} <= set(h.columns)
    assert h["loss"].iloc[-1] < h["loss"].iloc[0]
    assert (out / "fit.png").stat().st_size > 10_000
    assert -1.0 <= s["correlations"]["vehicle.T_heave"]["vehicle.zeta_pitch"] <= 1.0
    check_reverse_equals_forward(cfg)


def check_reverse_equals_forward(cfg_path):
    """Reverse mode (the grid residuals as an integrand of the checkpointed rollout) and forward
    mode (the sampled channels, the fit's compiled program) give the same loss, per-channel sums
    and gradient on the fit's training batch, and the gradient equals central differences."""
    from mmauv_jax.fit.logs import grid_targets, load_logs, window_list
    from mmauv_jax.fit.objective import FitProblem, segment_samples
    from mmauv_jax.fit.optimise import LogBatch, fit_options
    from mmauv_jax.fit.spec import parse_fit

    cfg = load_config(cfg_path)
    spec = parse_fit(cfg)
    train, held = load_logs(cfg, spec)
    dt = cfg.options().dt
    n = grid_targets(train + held, spec.sample_every_s, dt, window_list(spec, train + held)).n_samples
    opts = fit_options(cfg, spec, train + held, n)
    grid = grid_targets(train, spec.sample_every_s, dt, window_list(spec, train), n)
    seg = segment_samples(n, grid.steps_per_sample, spec.segment_steps)
    batch = LogBatch(cfg, train, grid, opts)
    w = np.array([1.0, 2.0, 100.0, 1.0, 0.5]) / np.maximum(grid.counts(), 1.0)
    y = np.array([[g.to_unbounded(0.9 * REMUS_TRUTH[g.key]) for g in spec.gains]] * len(train))
    out = {m: FitProblem(opts, spec.gains, grid.steps_per_sample, n, seg, m, 2).value_and_grad(
        y, batch.params, grid.target, grid.mask, w) for m in ("reverse", "forward")}
    np.testing.assert_allclose(out["reverse"][1], out["forward"][1], rtol=1e-10)  # sums per channel
    np.testing.assert_allclose(out["reverse"][0], out["forward"][0], rtol=1e-10)
    np.testing.assert_allclose(out["reverse"][3], out["forward"][3], rtol=1e-7)
    fwd = FitProblem(opts, spec.gains, grid.steps_per_sample, n, seg, "forward", 2)
    h = 1e-5
    for k, g in enumerate(spec.gains):
        yp, ym = y.copy(), y.copy()
        yp[:, k] += h
        ym[:, k] -= h
        vals = lambda yy: np.array([[gg.to_gain(v) for gg, v in zip(spec.gains, row)] for row in yy])  # noqa: E731
        jp = fwd.evaluate(vals(yp), batch.params, grid.target, grid.mask, w)[0]
        jm = fwd.evaluate(vals(ym), batch.params, grid.target, grid.mask, w)[0]
        np.testing.assert_allclose(out["reverse"][3][:, k], (jp - jm) / (2 * h), rtol=1e-5)
        assert np.all(np.abs(out["reverse"][3][:, k]) > 1e-3)  # each parameter matters


GLIDER_HEAD = '[vehicle]\npreset = "seaglider"\n[scenario]\nreference = "glide"\ndt = 0.05\n'
GLIDER_NOISE = {"theta_deg": 0.1, "zdot": 0.002}  # deg, m/s (by the replay file's columns)
GLIDER_TRUTH = {"vehicle.hd_a": 0.003, "vehicle.hd_b": 0.012, "vehicle.battery_zero_cm": 0.2}


def glide_inputs(t, battery, vbd, t_move, t_apogee):
    """Battery (cm, > 0 forward) and VBD (cc) histories of a dive leg, a battery move, an apogee
    (VBD pumped, battery aft) and a climb, on the rows t (every 5 s)."""
    bx = np.where(t < t_move, battery, 0.6 * battery)
    bx = np.where(t < t_apogee, bx, -battery)
    return {"t": t, "battery_x_cm": bx, "battery_roll_deg": 0 * t,
            "vbd_cc": np.where(t < t_apogee, -vbd, vbd)}


def test_seaglider_flight_model_and_battery_zero_from_its_own_glides(tmp_path):
    """Glides replayed at known hd_a, hd_b and battery zero (per glider) and logged with noise:
    the fit recovers them from 30 % off, its uncertainty covers the truth."""
    t = np.arange(0.0, 600.0 + 1e-9, 5.0)
    inputs = {"g1": glide_inputs(t, 1.0, 150.0, 150.0, 320.0),
              "g2": glide_inputs(t, 0.8, 120.0, 200.0, 380.0),
              "g3": glide_inputs(t, 0.9, 180.0, 100.0, 300.0)}
    cfg = tmp_path / "fit.toml"
    cfg.write_text(GLIDER_HEAD + f"[fit]\nlogs = {[str(tmp_path / 'g1.parquet'), str(tmp_path / 'g2.parquet')]}\n"
                   f"held_out = {[str(tmp_path / 'g3.parquet')]}\n"
                   "iterations = 3\nlearning_rate = 0.1\npolish = 5\nwindow = [100.0, 1e9]\n[fit.params]\n"
                   '"vehicle.hd_a" = { init = 0.0039, lo = 0.001, hi = 0.02 }\n'
                   '"vehicle.hd_b" = { init = 0.0084, lo = 0.002, hi = 0.05 }\n'
                   '"vehicle.battery_zero_cm" = { init = 0.26, lo = -1.5, hi = 1.5, per = "glider" }\n'
                   "[fit.channels]\npitch_deg = 1.0\nzdot = 1e4\n")
    _paths, sim = simulated_logs(tmp_path, cfg, inputs, {"z": 50.0, "theta_deg": -20.0, "psi_deg": 90.0},
                                 GLIDER_TRUTH, GLIDER_NOISE, {"vehicle_id": "sim1"}, seed=1)
    assert np.ptp(sim["g1"][0]) > 30.0 and np.ptp(sim["g1"][2]) > 0.2  # dive, apogee and climb
    out = tmp_path / "out"
    assert main(["fit", str(cfg), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    bz = s["params"]["vehicle.battery_zero_cm"]
    assert bz["per"] == "glider" and set(bz["groups"]) == {"sim1"}
    bz.update(bz["groups"]["sim1"])
    check_recovery(s, GLIDER_TRUTH, {"vehicle.hd_a": 0.03, "vehicle.hd_b": 0.03,
                                     "vehicle.battery_zero_cm": 0.05})
    held_e = s["held_out"]["g3"]
    assert held_e["after"]["rms_pitch_deg"] < 1.5 * GLIDER_NOISE["theta_deg"] < held_e["before"]["rms_pitch_deg"]
    assert held_e["after"]["rms_zdot"] < 1.5 * GLIDER_NOISE["zdot"] < held_e["before"]["rms_zdot"]
    assert (out / "fitted.toml").read_text().count("battery_zero_cm") == 1  # one glider
