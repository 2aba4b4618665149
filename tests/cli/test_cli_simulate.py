"""`mmauv simulate` end to end, as a user runs it (console script in a subprocess)."""
import json
import shutil
import subprocess
import sys

import pandas as pd

from mmauv_jax.output.io import read_parquet_metadata

REQUIRED = ["t", "z", "z_ref", "z_d", "e_z", "theta_deg", "theta_d_deg", "u", "w", "q", "r_px",
            "delta_dp_deg", "thrust_N", "dp_drag_N"]


def _mmauv():
    exe = shutil.which("mmauv")
    return [exe] if exe else [sys.executable, "-m", "mmauv_jax.cli.main"]


def test_simulate_writes_trace_summary_and_figure(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text('[control]\nactuation = "mma"\n[scenario]\nt_end = 60\nt_dive = 10\n')
    out = tmp_path / "out"
    res = subprocess.run(_mmauv() + ["simulate", str(cfg), "--set", "control.u_ref=1.5",
                                     "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "simulated 60 s (6000 steps, euler)" in res.stdout
    trace = pd.read_parquet(out / "trace.parquet")
    assert set(REQUIRED) <= set(trace.columns)
    assert len(trace) == 61 and trace["t"].iloc[-1] == 60.0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["diverged"] is False
    assert summary["config"]["control"]["u_ref"] == 1.5
    assert summary["config"]["control"]["actuation"] == "mma"
    assert read_parquet_metadata(out / "trace.parquet")["config"]["scenario"]["t_end"] == 60.0
    png = (out / "simulate.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_simulate_bad_config_exits_2(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[vehicle]\nr_max = 3.0\n")
    res = subprocess.run(_mmauv() + ["simulate", str(cfg), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "vehicle.r_max = 3.0 m is longer than the hull allows" in res.stderr
