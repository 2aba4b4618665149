"""Every study of `mmauv report` runs with --quick: no error, its sweep's parquet files and its
PNG figures written, and every check evaluated (on runs that the quick grid has: checked without
compute).

One test per study (marker `all_studies`: ~2-4 min on 2 cores, mostly compiles; deselect with
`-m "not all_studies"` while working on something else)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.studies import checks, report
from mmauv_jax.sweep.grid import build_plan

ROOT = Path(__file__).resolve().parents[2]
STUDIES = report.discover(ROOT / "sweeps")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _selections(chk):
    """The run selections a config check reads: its `where`, and `than` / `relative_to` if any."""
    return [chk.get("where", {})] + [chk[k] for k in ("than", "relative_to") if k in chk]


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_checks_read_runs_of_the_quick_grid(name):
    """Each config check selects runs that the --quick grid has (no compute: the plan's axis values),
    so that --quick evaluates every check on real runs."""
    st, cfg = report.load_study(STUDIES[name], quick=True)
    if cfg is None:
        return
    plan = build_plan(cfg)
    runs = pd.DataFrame(plan.axis_columns(np.arange(plan.n_runs)))
    for chk in st.get("checks", []):
        for sel in _selections(chk):
            assert len(checks.select(runs, sel)) > 0, (chk["claim"], sel)


@pytest.mark.all_studies
@pytest.mark.parametrize("name", sorted(STUDIES))
def test_study_runs_quick(name, quick_studies):
    res = quick_studies.run(name)
    out = quick_studies.out
    assert res["error"] is None, res["error"]
    st = res["study"]
    sdir = out / name
    if st.get("run", True):
        plan = report.validate(STUDIES[name], quick=True)
        summary = pd.read_parquet(sdir / "summary.parquet")
        assert len(summary) == plan.n_runs
        assert {"run_id", "diverged"} <= set(summary.columns)
        if (sdir / "traces.parquet").is_file():
            assert set(pd.read_parquet(sdir / "traces.parquet", columns=["run_id"])["run_id"]) <= set(
                summary["run_id"]
            )
    assert res["figures"] or (not st.get("run", True) and res["tables"]), (
        "a study draws a figure (or prints a table)"
    )
    for p, caption in res["figures"]:
        p = Path(p)
        assert p.is_file() and p.stat().st_size > 5000, p
        assert p.read_bytes()[:8] == PNG_MAGIC, p
        assert caption
    assert len(res["checks"]) >= len(st.get("checks", []))
    for c in res["checks"]:
        assert c["claim"] in checks.CLAIMS
        assert c["verdict"] in checks.VERDICTS
    md = report.section_md(res, out)
    assert "FAILED" not in md
