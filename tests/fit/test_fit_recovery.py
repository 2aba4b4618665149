"""`mmauv fit` on logs the simulator made with known parameters plus sensor noise: the fit recovers
each parameter within its stated tolerance from a start 30 % off, its reported uncertainty covers
the truth, the held-out errors fall, and the outputs hold what docs/fit.md says.

* the REMUS 100's damping (T_heave, zeta_pitch) from replays of its own closed-loop depth steps;
* the Seaglider's flight-model coefficients (hd_a, hd_b) from replays of its own dive cycles.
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
from mmauv_jax.sim.single import run_single

NOISE = {"z": 0.005, "theta_deg": 0.02, "zdot": 0.002}  # white sensor noise (m, deg, m/s)


def make_logs(tmp_path, base, variants, seed=0):
    """Closed-loop runs written as replay files, noise added to the logged outputs."""
    rng = np.random.default_rng(seed)
    paths = []
    for name, sets in variants.items():
        trace, metrics = run_single(load_config(None, base + sets))
        assert not metrics["diverged"]
        for c, s in NOISE.items():
            trace[c] = trace[c] + rng.normal(0.0, s, len(trace))
        paths.append(tmp_path / f"{name}.parquet")
        io.write_parquet(trace, paths[-1])
    return paths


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


REMUS = ["vehicle.preset=remus100", "control.depth_law=pi_sat", "scenario.integrator=semi_implicit_euler",
         "scenario.dt=0.05", "scenario.output_every_s=0.1", "scenario.t_end=20", "scenario.t_dive=2"]
REMUS_HEAD = ('[vehicle]\npreset = "remus100"\n[scenario]\nintegrator = "semi_implicit_euler"\n'
              "dt = 0.05\n")


def test_remus_damping_from_replays_of_its_own_runs(tmp_path):
    logs = make_logs(tmp_path, REMUS, {"step4": ["scenario.z_step=4"], "step8": ["scenario.z_step=8"],
                                       "step6": ["scenario.z_step=6"]})
    out, s = run_fit(tmp_path, REMUS_HEAD, logs[:2], logs[2:],
                     '"vehicle.T_heave" = { init = 14.0, lo = 2.0, hi = 100.0 }\n'
                     '"vehicle.zeta_pitch" = { init = 0.56, lo = 0.1, hi = 3.0 }\n',
                     "pitch_deg = 1.0\ndepth_m = 1.0\nzdot = 100.0\n",
                     "iterations = 3\nlearning_rate = 0.1\nsample_every_s = 0.1\n")
    check_recovery(s, {"vehicle.T_heave": 20.0, "vehicle.zeta_pitch": 0.8},
                   {"vehicle.T_heave": 0.08, "vehicle.zeta_pitch": 0.02})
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
