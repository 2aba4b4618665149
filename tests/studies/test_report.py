"""`mmauv report`: every study config validates (full and --quick) without compute, and a few
studies run end to end with --quick, their tables checked against values computed here."""
import math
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
    plan = report.validate(STUDIES[name], quick=quick, analysis_dir=ROOT / "analysis")
    if plan is not None and quick:
        assert plan.n_runs <= 16


def test_md_table():
    t = report.md_table(["a", "b"], [[1.0, "x|y"], [float("nan"), True]])
    assert t.splitlines()[1] == "|---|---|"
    assert "x\\|y" in t and "yes" in t


def test_long_key_table_summarised(tmp_path):
    """91 rows: 9 evenly spaced ones (first and last) plus each metric's extremes are printed, every
    row goes to key_numbers.csv."""
    import pandas as pd

    rows = [[float(a), 1, 0, -abs(a - 37.0), float(a % 7)] for a in range(-45, 46)]
    header = ["scenario.pitch_cmd_deg", "runs", "diverged", "final_zdot", "x"]
    title, h, shown = report.write_key_table(header, rows, 3, tmp_path)
    keys = [r[0] for r in shown]
    assert keys[0] == -45.0 and keys[-1] == 45.0 and 37.0 in keys  # the max of final_zdot
    assert -43.0 in keys and -42.0 in keys  # x: its first largest (6) and smallest (0) value
    assert len(shown) <= 9 + 4 and f"{len(shown)} of 91 rows" in title
    full = pd.read_csv(tmp_path / "key_numbers.csv")
    assert len(full) == 91 and list(full.columns) == header
    assert report.write_key_table(header, rows[:16], 3, tmp_path / "none")[2] == rows[:16]


def md_rows(md, title):
    """The body rows (lists of cell strings) of the markdown table after the line `**title**`."""
    lines = md.splitlines()
    start = lines.index(f"**{title}**")
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            if rows:
                break
            continue
        rows.append([c.strip() for c in line.strip("|").split(" | ")])
    return rows[2:]  # past the header and |---|


def _s5_5_expected():
    """eq 5.7-5.17 from Table 4 (rho 997, A_dp 0.1, C_dp 0.4, r_bdp,x = -l/2 = -1.01, m_p 1,
    g 9.81, r_max = l/2 = 1.01): the stroke coefficient of eq 5.8 for the vehicle's arm and
    for a unit arm, the stroke of eq 5.7, and the limits of eq 5.10, 5.12, 5.17 (eq 5.6)."""
    k_unit = 0.5 * 997.0 * 0.1 * 0.4 / (1.0 * 9.81)
    k = k_unit * 1.01
    d45, d10 = math.radians(45.0), math.radians(10.0)
    return {"5.7": (k * 25.0 * d45, k_unit * 25.0 * d45), "5.8": (k, k_unit),
            "5.10": (math.sqrt(1.01 / (k * d45)),) * 2, "5.17": (math.sqrt(1.01 / (k * d10)) / 1.1,) * 2}


def test_report_quick(quick_studies):
    """The report of three quick studies: fig5_1_actuation's sweep is the shared quick run
    (tests/studies/conftest.py), which the report reuses (--reuse); the two analyses run here."""
    names = ["fig5_1_actuation", "fig4_14_saturation", "s5_5_analytic"]
    assert quick_studies.run(names[0])["error"] is None
    out = quick_studies.out
    rc = main(["report", "--quick", "--reuse", "--out", str(out), "--sweeps", str(ROOT / "sweeps"),
               "--analysis", str(ROOT / "analysis"), "--only", *names])
    assert rc == 0
    md = (out / "report.md").read_text()
    assert "![" in md and "fig5_1_actuation/fig5_1.png" in md
    assert (out / "fig5_1_actuation" / "fig5_1.png").is_file()
    assert (out / "fig4_14_saturation" / "fig4_14.png").is_file()
    # s5.5: the computed columns are eq 5.6-5.17 for this vehicle; "reproduced" is within 1 %
    rows = md_rows(md, "Printed vs computed (this vehicle: r_bdp,x = -l/2; and with |r_bdp,x| = r_max = 1 m)")
    expected = _s5_5_expected()
    for eq, (computed, unit_arm) in expected.items():
        (row,) = [r for r in rows if r[0] == eq]
        assert float(row[3]) == pytest.approx(computed, rel=6e-4), row
        assert float(row[4]) == pytest.approx(unit_arm, rel=6e-4), row
    for row in rows:
        within = abs(float(row[4]) - float(row[2])) <= 0.01 * abs(float(row[2]))
        assert row[5] == ("yes" if within else "no"), row
    reproduced = ", ".join(r[0] for r in rows if r[5] == "yes")
    missed = ", ".join(r[0] for r in rows if r[5] == "no")
    assert f"Reproduced within 1 %: eq {reproduced}; not reproduced: eq {missed}." in md
    assert "5.10" in missed and "5.17" in missed and "5.7" in reproduced
    # Fig 4.14: eq 4.39 at x = x_lim and 2 x_lim, sat(x) = x / (1 + x^(2o))^(1/(2o))
    for order, sat1, dsat1, sat2 in md_rows(md, "Values at x = x_lim and 2 x_lim"):
        o = float(order)
        assert float(sat1) == pytest.approx(2 ** (-1 / (2 * o)), rel=6e-4)
        assert float(dsat1) == pytest.approx(2 ** (-1 - 1 / (2 * o)), rel=6e-4)
        assert float(sat2) == pytest.approx(2 / (1 + 4 ** o) ** (1 / (2 * o)), rel=6e-4)
    # --reuse keeps the finished sweep (same summary file, not rewritten) and redraws the figures
    summary = out / "fig5_1_actuation" / "summary.parquet"
    stamp = summary.stat().st_mtime_ns
    (out / "fig5_1_actuation" / "fig5_1.png").unlink()
    rc = main(["report", "--quick", "--reuse", "--out", str(out), "--sweeps", str(ROOT / "sweeps"),
               "--analysis", str(ROOT / "analysis"), "--only", "fig5_1_actuation"])
    assert rc == 0
    assert summary.stat().st_mtime_ns == stamp
    assert (out / "fig5_1_actuation" / "fig5_1.png").is_file()


def test_claims_table_counts_consistency_checks_apart(tmp_path):
    """The report's opening line counts the checks against the thesis's results apart from the
    consistency checks, and lists the latter in a table of their own."""
    from mmauv_jax.studies.checks import row

    claim = row("fig5_2_divergence_time", "t", 70.0, 75.0, "~", 10.0)
    cons = [row("figA4_lift_curve", "C_L", 1.0, 1.0, "~", 1e-6, kind="consistency"),
            row("fig4_14_saturation", "sat", 0.97, 1.0, "~", 0.05, kind="consistency")]
    res = [dict(name="s", study={"title": "s"}, figures=[], tables=[], sentences=[], checks=[claim] + cons,
                error=None, seconds=1.0)]
    report.write_report(tmp_path, res, [], 1.0, ["s"])
    md = (tmp_path / "report.md").read_text()
    assert ("1 checks against the thesis's results: 1 Agrees, 0 Partly, 0 Disagrees; 2 consistency "
            "checks (true by the model's construction, below the claims): 2 Agrees, 0 Partly, 0 Disagrees.") in md
    claims_table, rest = md.split("**Consistency checks**", 1)
    assert "fig5_2_divergence_time" in claims_table and "figA4_lift_curve (§" not in claims_table
    assert "figA4_lift_curve (§" in rest.split("## ", 1)[0]
    assert "Agrees (consistency)" in md  # the study's own table marks them
