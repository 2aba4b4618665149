"""`mmauv report`: every study config validates (full and --quick) without compute, and a few
studies run end to end with --quick."""
from pathlib import Path

import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.studies import report

ROOT = Path(__file__).resolve().parents[2]
STUDIES = report.discover(ROOT / "sweeps")


def test_studies_found():
    assert len(STUDIES) >= 15


@pytest.mark.parametrize("name", sorted(STUDIES))
@pytest.mark.parametrize("quick", [False, True])
def test_study_validates(name, quick):
    plan = report.validate(STUDIES[name], quick=quick)
    if plan is not None and quick:
        assert plan.n_runs <= 16


def test_md_table():
    t = report.md_table(["a", "b"], [[1.0, "x|y"], [float("nan"), True]])
    assert t.splitlines()[1] == "|---|---|"
    assert "x\\|y" in t and "yes" in t


def test_report_quick(tmp_path):
    out = tmp_path / "rep"
    rc = main(["report", "--quick", "--out", str(out), "--sweeps", str(ROOT / "sweeps"),
               "--analysis", str(ROOT / "analysis"),
               "--only", "fig5_1_actuation", "fig4_14_saturation", "s5_5_analytic"])
    assert rc == 0
    md = (out / "report.md").read_text()
    assert "![" in md and "fig5_1_actuation/fig5_1.png" in md
    assert (out / "fig5_1_actuation" / "fig5_1.png").is_file()
    assert (out / "fig4_14_saturation" / "fig4_14.png").is_file()
    assert "Reproduced within 1 %" in md
    # --reuse keeps the finished sweep (same summary file, not rewritten) and redraws the figures
    summary = out / "fig5_1_actuation" / "summary.parquet"
    stamp = summary.stat().st_mtime_ns
    (out / "fig5_1_actuation" / "fig5_1.png").unlink()
    rc = main(["report", "--quick", "--reuse", "--out", str(out), "--sweeps", str(ROOT / "sweeps"),
               "--analysis", str(ROOT / "analysis"), "--only", "fig5_1_actuation"])
    assert rc == 0
    assert summary.stat().st_mtime_ns == stamp
    assert (out / "fig5_1_actuation" / "fig5_1.png").is_file()
