"""The REMUS 100 studies (sweeps/remus_*.toml) run end to end with --quick (the dive moved to
t = 5 s so that it happens within the 60 s horizon) and show what they claim. Their sweeps are
the quick runs of tests/studies/conftest.py (shared with test_every_study_quick); `mmauv report
--reuse` then draws the report from them."""
from pathlib import Path

import pandas as pd

from mmauv_jax.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
NAMES = ["remus_speed", "remus_failsafe", "remus_sigma_rmax"]


def test_remus_studies_quick(quick_studies):
    for name in NAMES:
        assert quick_studies.run(name)["error"] is None, name
    out = quick_studies.out
    rc = main(["report", "--quick", "--reuse", "--out", str(out), "--sweeps", str(ROOT / "sweeps"),
               "--analysis", str(ROOT / "analysis"), "--only", *NAMES])
    assert rc == 0
    md = (out / "report.md").read_text()
    for name, png in (("remus_speed", "remus_speed.png"), ("remus_failsafe", "remus_failsafe_600rpm.png"),
                      ("remus_sigma_rmax", "remus_theta_max.png")):
        assert (out / name / png).is_file() and f"{name}/{png}" in md
    s = {n: pd.read_parquet(out / n / "summary.parquet") for n in NAMES}
    assert not any(d["diverged"].any() for d in s.values())
    # at ~0.5 m/s the mass holds depth better than the REMUS's stern planes
    sp = s["remus_speed"].set_index(["control.actuation", "control.rpm"])["rms_e_z"]
    assert sp[("mma", 300.0)] < sp[("dp", 300.0)]
    # planes stuck at 0 deg: the mass alone follows the 10 m dive
    fs = s["remus_failsafe"].set_index("failure.stuck_dp_deg")
    assert abs(fs.loc[0.0, "final_e_z"]) < 2.0 and fs.loc[0.0, "max_abs_r_px"] > 0.01
    # eq 5.1: more mass and more stroke, more pitch
    sr = s["remus_sigma_rmax"].set_index(["vehicle.sigma_p", "vehicle.r_max"])["max_abs_theta_deg"]
    assert sr[(0.1, 0.4)] > sr[(0.0125, 0.4)] and sr[(0.0125, 0.4)] > sr[(0.0125, 0.05)]
