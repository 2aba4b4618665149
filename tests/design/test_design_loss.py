"""The design loss of one run (`design.objective.run_loss`) against its formula written out here
(the module docstring's), on made-up terms: each penalty switches on where the formula says, and
a failsafe run pays only its failsafe stand-in and divergence."""
from __future__ import annotations

from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.design.objective import (
    I_FS_EXCESS,
    I_POWER,
    I_SAT,
    I_SAT_FORCE,
    N_ALL,
    N_TERMS,
    Weights,
    run_loss,
)

T_END, T_STUCK = 100.0, 40.0
LW = Weights(divergence=10.0, saturation_max=0.25, saturation_weight=3.0, failsafe_weight=7.0,
             e_z_max=1.5, energy_coef=0.05, e_z_train=1.2, force_margin=2.0)
TERM_W = np.array([1.0, 0.5, 0.1, 0.1, 0.2])
SCALES = np.array([2.0, 1.0, 4.0, 8.0, 1.0])
PARAMS = SimpleNamespace(failure=SimpleNamespace(stuck_from_s=T_STUCK))


def terms(mission=(3.0, 1.0, 2.0, 4.0, 10.0), sat_force=5.0, fs_excess=0.6, power=120.0):
    t = np.zeros(N_ALL)
    t[:N_TERMS] = mission
    t[I_SAT_FORCE], t[I_FS_EXCESS], t[I_POWER] = sat_force, fs_excess, power
    return t


def expected(t, diverged, t_div, is_fs, coef, w):
    """The docstring's formula, term by term."""
    p_div = LW.divergence * TERM_W.sum() * ((1.0 - t_div / T_END) if diverged else 0.0)
    if is_fs:
        return coef * (LW.failsafe_weight * t[I_FS_EXCESS] / (LW.e_z_train**2 * (T_END - T_STUCK)) + p_div)
    frac = (t[I_SAT] + t[I_SAT_FORCE]) / T_END
    p_sat = LW.saturation_weight * max(frac - LW.saturation_max, 0.0) ** 2 / LW.saturation_max**2
    p_force = LW.force_margin * t[I_SAT_FORCE] / T_END
    energy = w * LW.energy_coef * t[I_POWER] / T_END
    return coef * (float(np.sum(TERM_W * t[:N_TERMS] / SCALES)) + p_sat + p_force + p_div + energy)


def loss(t, diverged=False, t_div=T_END, is_fs=0.0, coef=0.5, w=0.3):
    return float(run_loss(jnp.asarray(t), jnp.asarray(diverged), jnp.asarray(t_div), PARAMS,
                          jnp.asarray(is_fs), jnp.asarray(coef), jnp.asarray(w), jnp.asarray(TERM_W),
                          jnp.asarray(SCALES), LW, T_END))


@pytest.mark.parametrize("case", [
    dict(),                                                    # below the saturation share: no P_sat
    dict(t=terms(mission=(3.0, 1.0, 2.0, 4.0, 30.0))),         # 35 % saturated: P_sat > 0
    dict(diverged=True, t_div=60.0),                           # 40 % of the horizon lost
    dict(w=0.0),                                               # no energy price at weight 0
    dict(is_fs=1.0),                                           # a failsafe run
    dict(is_fs=1.0, diverged=True, t_div=80.0),
])
def test_the_loss_is_the_formula(case):
    t = case.pop("t", terms())
    args = dict(diverged=False, t_div=T_END, is_fs=0.0, coef=0.5, w=0.3) | case
    assert loss(t, **args) == pytest.approx(expected(t, args["diverged"], args["t_div"],
                                                     bool(args["is_fs"]), args["coef"], args["w"]), rel=1e-12)


def test_each_penalty_switches_on_where_the_formula_says():
    base = loss(terms())
    assert loss(terms(mission=(3.0, 1.0, 2.0, 4.0, 20.0))) == pytest.approx(
        base + 0.5 * TERM_W[4] * 10.0 / SCALES[4], rel=1e-12)  # 25 % exactly: still no P_sat
    assert loss(terms(mission=(3.0, 1.0, 2.0, 4.0, 30.0))) > base + 0.5 * TERM_W[4] * 20.0 / SCALES[4]
    # a failsafe run does not see the mission terms, the saturation or the energy
    fs = loss(terms(), is_fs=1.0)
    assert fs == loss(terms(mission=(9.0,) * 5, sat_force=50.0, power=1e4), is_fs=1.0)
    assert fs == pytest.approx(0.5 * 7.0 * 0.6 / (1.2**2 * 60.0), rel=1e-12)
