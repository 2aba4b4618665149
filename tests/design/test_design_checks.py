"""The design's exact-model checks (`design.checks`) and cost pricing, without simulating: the
hard constraints on a made-up evaluation (each one alone makes a point infeasible, and each reads
only its own kind of run), the chosen point's rule, and the energy term priced at its
coefficient per W of the mission runs' mean power."""
from __future__ import annotations

import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.config.loading import config_from_dict
from mmauv_jax.design.checks import choose, hard
from mmauv_jax.design.cost import energy_coef, hardware_cost
from mmauv_jax.design.front import Designer, Evaluation
from mmauv_jax.design.objective import I_FS_HARD, I_SAT_HARD, N_ALL
from mmauv_jax.design.spec import parse_design

OPTIMUM = Path(__file__).parent / "optimum.toml"
T_END, SAT_MAX = 100.0, 0.25


def _evaluation(sat_s, fs_s, diverged):
    """P points on two mission runs and one failsafe run: sat_s (P, 3) the saturated seconds,
    fs_s (P, 3) the failsafe violation seconds, diverged (P, 3)."""
    sat_s, fs_s = np.asarray(sat_s, float), np.asarray(fs_s, float)
    P = len(sat_s)
    terms = np.zeros((P, 3, N_ALL))
    terms[..., I_SAT_HARD], terms[..., I_FS_HARD] = sat_s, fs_s
    return Evaluation(sim=np.zeros(P), objective=np.zeros(P), power=np.zeros(P), terms=terms,
                      diverged=np.asarray(diverged, bool), runs=3 * P, is_fs=np.array([0.0, 0.0, 1.0]),
                      missions=np.zeros((P, 2)))


D = SimpleNamespace(opts=SimpleNamespace(t_end=T_END),
                    spec=SimpleNamespace(constraints=SimpleNamespace(saturation_max=SAT_MAX)))


def test_each_hard_constraint_alone_makes_a_point_infeasible():
    ev = _evaluation(sat_s=[[10, 20, 0], [10, 30, 0], [0, 0, 0], [0, 0, 0], [0, 0, 90]],
                     fs_s=[[0, 0, 0], [0, 0, 0], [0, 0, 2.5], [0, 0, 0], [0, 0, 0]],
                     diverged=[[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0]])
    h = hard(D, ev)
    # the worst mission run's saturated share of the horizon; the failsafe run's is not a mission's
    np.testing.assert_allclose(h["saturation_frac"], [0.2, 0.3, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(h["failsafe_violation_s"], [0.0, 0.0, 2.5, 0.0, 0.0])
    np.testing.assert_array_equal(h["diverged"], [0, 0, 0, 1, 0])
    np.testing.assert_array_equal(h["feasible"], [True, False, False, False, True])


def test_the_failsafe_reads_only_the_stuck_plane_runs():
    ev = _evaluation(sat_s=np.zeros((1, 3)), fs_s=[[5.0, 5.0, 0.0]], diverged=np.zeros((1, 3)))
    assert hard(D, ev)["feasible"].tolist() == [True]


def _front(feasible, held):
    return pd.DataFrame({"weight": [0.0, 0.3, 1.0, 3.0], "total": [4.0, 3.0, 5.0, 6.0],
                         "feasible": feasible, "feasible_held_out": held})


@pytest.mark.parametrize("feasible, held, chosen", [
    ([True, True, True, False], [True, True, True, True], 2),     # the largest weight feasible on both
    ([True, False, False, False], [False, True, True, False], 2),  # else the largest held-out feasible
    ([False] * 4, [False] * 4, 1),                                 # else the lowest total
])
def test_the_chosen_point_is_the_cheapest_that_keeps_every_limit(feasible, held, chosen):
    assert choose(_front(feasible, held)) == chosen


def test_without_held_out_runs_the_training_checks_choose():
    front = _front([True, True, False, False], [True] * 4).drop(columns="feasible_held_out")
    assert choose(front) == 1


def test_the_energy_term_costs_its_coefficient_per_watt():
    with open(OPTIMUM, "rb") as fh:
        raw = tomllib.load(fh)
    raw["design"]["cost"]["energy"] = {"coef": 0.05, "form": "energy"}
    raw["design"]["cost"]["more_energy"] = {"coef": 0.02, "form": "energy"}
    spec = parse_design(config_from_dict(raw))
    assert energy_coef(spec) == pytest.approx(0.07)
    d = Designer(config_from_dict(raw), spec)
    values, power = np.array([[1.2, 3.0], [0.8, 6.0]]), np.array([2.0, 10.0])
    bowl = np.array([float(hardware_cost(spec, v)) for v in values])
    np.testing.assert_allclose(d.cost(values, power), bowl + 0.07 * power)
    terms = d.cost_terms(values, power)  # bowl, energy, more_energy
    np.testing.assert_allclose(terms[:, 1:], np.outer(power, [0.05, 0.02]))
    np.testing.assert_allclose(terms.sum(axis=1), d.cost(values, power))
    assert d.lw.energy_coef == pytest.approx(0.07)  # the optimiser prices it the same
