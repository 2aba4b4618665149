"""analysis/stability.py on a stubbed stability map (no compute): a mode whose map found no trim
at any speed has measured no boundary (Untested, said in the text), a mode with trims keeps its
measured boundary."""
import types
from pathlib import Path

import numpy as np
import pandas as pd

from mmauv_jax.studies import report

ROOT = Path(__file__).resolve().parents[2]


def _module():
    """A fresh copy of the analysis module (its stability_map is patched per test)."""
    return report.load_analysis(ROOT / "analysis", "stability")


def _summary():
    return pd.DataFrame([{"control.actuation": a, "control.u_ref": u, "diverged": u > 3.0,
                          "t_diverged": 40.0 if u > 3.0 else np.nan}
                         for a in ("dp", "combined") for u in (1.0, 2.0, 4.0)])


def _map(cfg, us, acts, settle_s):
    rows = []
    for a in acts:
        for u, re in zip(us, (-0.03, -0.01, 0.4)):
            found = a == "combined"  # the dive-planes-only map never settles
            rows.append(dict(actuation=a, u_ref=float(u), trim_found=found, max_real=re if found else np.nan,
                             frequency=0.5 if found else np.nan, mode="H_y" if found else "",
                             lateral_max_real=np.nan, lateral_mode="", residual=np.nan,
                             trim_theta_deg=np.nan, trim_u=np.nan))
    return pd.DataFrame(rows)


def test_a_mode_without_any_trim_has_no_measured_boundary(tmp_path, monkeypatch):
    mod = _module()
    monkeypatch.setattr(mod, "stability_map", _map)
    ctx = types.SimpleNamespace(out_dir=tmp_path, quick=True, cfg=None, result=types.SimpleNamespace(summary=_summary()))
    res = mod.analyse(ctx)
    dp, comb = res["checks"]
    assert dp["measure"].startswith("dp:") and dp["verdict"] == "Untested" and dp["ours"] == "– m/s"
    assert comb["measure"].startswith("combined:") and comb["ours"] == "4 m/s" and comb["verdict"] == "Partly"
    text = " ".join(res["sentences"])
    assert "dp: no trim found at any speed of this grid" in text
    assert "combined: longitudinal max Re > 0 from u_ref = 4 m/s" in text
    assert "No unstable longitudinal trim on this grid" not in text
    boundary = {r[0]: r for r in res["tables"][0][2]}
    assert np.isnan(boundary["dp"][2]) and boundary["combined"][2] == 4.0
