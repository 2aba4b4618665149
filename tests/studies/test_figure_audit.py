"""The figure audit: thesis figure ranges parsed from the study configs, every figure of ch. 3-5
and appendix A drawn by a study of sweeps/, and the checks' verdicts counted per figure."""

from pathlib import Path

import pytest

from mmauv_jax.studies import figure_audit as fa
from mmauv_jax.studies import report

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "text, figs, new",
    [
        ("4.1-4.10, 4.13", {f"4.{i}" for i in range(1, 11)} | {"4.13"}, False),
        ("5.1, A.1-A.3", {"5.1", "A.1", "A.2", "A.3"}, False),
        ("5.9-5.12 (new law)", {"5.9", "5.10", "5.11", "5.12"}, True),
        ("new (eq 5.11, 5.15-5.17)", set(), True),  # equations, not figures
        ("new (s5.3, beside new_current_grid)", set(), True),  # a section, not Fig 5.3
        ("- (eq 5.7-5.17)", set(), False),
    ],
)
def test_parse_figures(text, figs, new):
    assert fa.parse_figures(text) == (figs, new)


def test_every_thesis_figure_has_a_study():
    tables = {n: report.study_table(p) for n, p in report.discover(ROOT / "sweeps").items()}
    rows = fa.audit(tables)
    assert [r[0] for r in rows] == [f"Fig {f}" for f in fa.THESIS_FIGURES]
    assert [r[0] for r in rows if r[2] == "NONE"] == []
    assert {r[0]: r[2] for r in rows}["Fig 5.5"] == "fig5_5_pitch_sine"


def test_verdicts_counted_per_claim_figure():
    checks = [
        ("s", {"claim": "fig5_5_combined_smaller", "verdict": "Agrees"}),
        ("s", {"claim": "fig5_5_combined_smaller", "verdict": "Disagrees"}),
        ("t", {"claim": "fig5_2_divergence_time", "verdict": "Partly"}),
    ]
    rows = {r[0]: r for r in fa.audit({"s": {"thesis_figures": "5.5-5.8"}}, checks)}
    assert rows["Fig 5.7"][2:] == ["s", "–", "1 Agrees, 1 Disagrees", "fig5_5_combined_smaller (s)"]
    assert rows["Fig 5.2"][2:] == ["NONE", "–", "1 Partly", "fig5_2_divergence_time (t)"]
    assert rows["Fig 3.1"][4] == "no claim checked"


def test_consistency_checks_are_counted_apart():
    checks = [("a", {"claim": "figA4_lift_curve", "verdict": "Agrees", "kind": "consistency"}),
              ("a", {"claim": "figA4_lift_curve", "verdict": "Agrees", "kind": "consistency"})]
    rows = {r[0]: r for r in fa.audit({}, checks)}
    assert rows["Fig A.4"][4] == "no claim checked (2 consistency)"
