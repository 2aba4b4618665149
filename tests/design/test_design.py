"""`mmauv design`: a case with a known optimum (gradient vs grid), the outputs and their names,
and bad input refused before any compute."""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.cli import main as cli
from mmauv_jax.config.loading import ConfigError, config_from_dict, load_config
from mmauv_jax.design.cost import hardware_cost
from mmauv_jax.design.spec import parse_design
from mmauv_jax.output.io import dumps_toml

HERE = Path(__file__).parent
OPTIMUM = HERE / "optimum.toml"


def _raw():
    with open(OPTIMUM, "rb") as fh:
        return tomllib.load(fh)


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    out = tmp_path_factory.mktemp("design") / "out"
    assert cli.main(["design", str(OPTIMUM), "--out", str(out)]) == 0
    return out


def test_gradient_lands_within_one_grid_step_of_the_grids_unique_best(designed):
    s = json.loads((designed / "summary.json").read_text())
    (c,) = s["check"]
    # the bowl's centre is the middle grid point; the simulated objective does not move the best
    assert c["grid_best_unique"]
    assert c["grid_design"]["vehicle.m_p"] == pytest.approx(1.0)
    assert c["grid_design"]["vehicle.mma_force_max"] == pytest.approx(4.0)
    assert max(c["grid_steps"]) < 1.0, c  # within the grid spacing in every size
    g = pd.read_parquet(designed / "grid.parquet")
    assert len(g) == 25 and s["grid_best"]["runs"] == 25 * 2


def test_outputs_have_the_names_of_the_issue(designed):
    front = pd.read_parquet(designed / "designs.parquet")
    for col in ("vehicle.m_p", "vehicle.mma_force_max", "cost", "objective", "objective_held_out", "weight"):
        assert col in front.columns
    # the held-out objective is the mean of the held-out missions' (one column each)
    assert front.loc[0, "objective_held_out"] == pytest.approx(
        front.loc[0, ["objective_held_out.0", "objective_held_out.1"]].mean())
    s = json.loads((designed / "summary.json").read_text())
    for k in ("grid_best", "gradient_best"):
        assert set(s[k]) >= {"objective", "runs", "design"}
        assert set(s[k]["design"]) == {"vehicle.m_p", "vehicle.mma_force_max"}
    assert s["gradient_best"]["runs"] == (12 + 1) * 1 * 2  # (iterations + the pick) x runs
    best = tomllib.loads((designed / "best.toml").read_text())
    assert best["vehicle"]["m_p"] == pytest.approx(front.loc[0, "vehicle.m_p"])
    assert (designed / "design.png").stat().st_size > 10_000
    # the cost column is the configured bowl at the front's design
    spec = parse_design(load_config(str(OPTIMUM)))
    x = front.loc[0, ["vehicle.m_p", "vehicle.mma_force_max"]].to_numpy(float)
    assert front.loc[0, "cost"] == pytest.approx(20.0 * (((x[0] - 1.0) / 0.5) ** 2 + ((x[1] - 4.0) / 2.0) ** 2))
    assert front.loc[0, "cost"] == pytest.approx(float(hardware_cost(spec, x)))


def test_existing_out_is_refused_without_force(designed, capsys):
    assert cli.main(["design", str(OPTIMUM), "--out", str(designed)]) == 2
    assert "--force" in capsys.readouterr().err


def test_power_cost_is_the_product_of_powers():
    raw = _raw()
    raw["design"]["cost"] = {"motor": {"coef": 2.0, "of": {"vehicle.m_p": 1.0, "vehicle.mma_force_max": 2.0}},
                             "fixed": {"coef": 0.5, "of": {"vehicle.r_max": 1.0}}}
    spec = parse_design(config_from_dict(raw))
    # r_max is not designed: its config value (0.2 m) enters the fixed term
    assert float(hardware_cost(spec, np.array([1.5, 0.8]))) == pytest.approx(2.0 * 1.5 * 0.64 + 0.5 * 0.2)


def _set(path, value):
    def mutate(raw):
        node = raw
        for k in path[:-1]:
            node = node.setdefault(k, {})
        node[path[-1]] = value
    return mutate


BAD = {
    "static hardware key": (_set(["design", "hardware", "vehicle.preset"], {"lo": 0.0, "hi": 1.0}),
                            "design.hardware.vehicle.preset: 'vehicle.preset' is a static setting"),
    "not a vehicle key": (_set(["design", "hardware", "control.u_ref"], {"lo": 0.5, "hi": 1.0}),
                          "'control.u_ref' is not a hardware size"),
    "bounds outside range": (_set(["design", "hardware", "vehicle.m_p"], {"lo": -1.0, "hi": 2.0}),
                             "design.hardware.vehicle.m_p.lo: vehicle.m_p = -1"),
    "cost names unknown key": (_set(["design", "cost", "bowl", "of"], {"vehicle.m_pp": 1.0}),
                               "design.cost.bowl.of: unknown key 'vehicle.m_pp'"),
    "cost key inf in the config": (_set(["design", "cost", "servo"], {"coef": 1.0, "of": {"vehicle.dp_rate_max_deg": 1.0}}),
                                   "design.cost.servo.of: vehicle.dp_rate_max_deg = inf"),
    "unknown constraint": (_set(["design", "constraints", "stall"], 1.0), "design.constraints.stall: unknown key"),
    "failsafe time past the horizon": (_set(["design", "constraints", "failsafe"], {"from_s": 50.0, "e_z_max": 1.0}),
                                       "design.constraints.failsafe.from_s = 50 must lie in [0, scenario.t_end = 20)"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_cli_bad_design_input_exits_2_before_compute(case, tmp_path, capsys):
    mutate, needle = BAD[case]
    raw = _raw()
    mutate(raw)
    p = tmp_path / "bad.toml"
    p.write_text(dumps_toml(raw))
    with pytest.raises(ConfigError, match=None) as exc:
        parse_design(config_from_dict(raw))
    assert needle in str(exc.value)
    assert cli.main(["design", str(p), "--out", str(tmp_path / "out")]) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_remus_forward_mode_is_finite_and_equals_central_differences(designed):
    """The REMUS 100's tangents w.r.t. its moving mass and motor force (runs start at rest,
    where sqrt and atan2 are guarded): forward mode is finite, non-zero and equals central
    differences of the loss, on two mission runs (the design case's compiled problem, after
    the `designed` run; away from the saturations, where the exact model is smooth)."""
    from mmauv_jax.design import front

    cfg = load_config(str(OPTIMUM))
    spec = parse_design(cfg)
    d = front.Designer(cfg, spec)
    params, is_fs, coef = front.tile(d.train, 1)
    n = d.train.n
    y0 = np.array([g.to_unbounded(g.init) for g in spec.params])  # 1.7 kg, 10 N: no saturation
    prob = d.tuning
    assert prob.mode == "forward"
    args = (params, is_fs, coef, np.ones(n), d.term_w, np.ones(5), d.chunk)
    g = prob.value_and_grad(np.repeat(y0[None], n, axis=0), *args)[-1]
    # finite in both keys (a NaN at rest would spread to every tangent); the mass matters, the
    # unsaturated motor's limit does not (0 on both sides)
    assert np.all(np.isfinite(g)) and np.all(np.abs(g[:, 0]) > 1e-3), g
    h = 1e-5
    for i in range(len(y0)):
        ys = [y0 + s * h * np.eye(len(y0))[i] for s in (1.0, -1.0)]
        jp, jm = (prob.evaluate(np.repeat(d.to_values(y), n, axis=0), *args)[0] for y in ys)
        np.testing.assert_allclose(g[:, i], (jp - jm) / (2 * h), rtol=1e-4, atol=1e-9)


def test_step_rule_approaches_a_cliff_edge_without_stepping_over():
    """The optimiser's step rule on an objective that falls linearly towards a cliff (where it
    jumps to 100 with a zero gradient, as the exact objective past a motor's saturation): the
    point ends just above the edge, never on the cliff, and every trial past it was rejected."""
    import types

    from mmauv_jax.design import front
    from mmauv_jax.tune.spec import GainSpec

    g = GainSpec("vehicle.m_p", 1.0, -10.0, 10.0, "sigmoid", 1.0)
    y0 = float(g.to_unbounded(1.0))
    edge = y0 - 1.0

    class Problem:
        def value_and_grad(self, y, *args):
            y = np.asarray(y)[:, 0]
            on = y >= edge
            return (np.where(on, y - edge, 100.0), None, np.zeros(len(y)), None,
                    np.where(on, 1.0, 0.0)[:, None])

    spec = types.SimpleNamespace(cost_weights=(0.0,), restarts=1, params=(g,), hardware=(g,),
                                 keys=(g.key,), learning_rate=0.3, clip_norm=1.0, iterations=25,
                                 seed=0, restart_spread=1.0)
    d = types.SimpleNamespace(spec=spec, n_points=1, tuning=Problem(), to_values=lambda y: np.asarray(y),
                              train=front.Batch({"a": np.zeros(1)}, np.zeros(1), np.ones(1), ()),
                              _hw=lambda y: (np.zeros(1), np.zeros((1, 1))), term_w=None,
                              scales=None, chunk=1)
    best, hist = front._gradient(d, log=lambda *a: None)
    assert 0.0 <= best[0, 0] - edge < 0.05, best
    assert (hist["objective"] >= 100).any() and not hist.loc[hist["objective"] >= 100, "accepted"].any()


def test_overshoot_scale_is_floored_by_the_depth_step(monkeypatch):
    """A start that does not overshoot in training: the overshoot's scale is (1 % of the depth
    step)^2 x t_end, not the tuning's 1e-4 floor (no simulation: the start's terms are zeros)."""
    from types import SimpleNamespace

    from mmauv_jax.design.front import Designer
    from mmauv_jax.design.objective import N_ALL
    from mmauv_jax.tune.spec import TERM_FLOOR, TERMS

    cfg = load_config(str(OPTIMUM), ["scenario.z_step=3.0"])
    d = Designer(cfg, parse_design(cfg))
    assert d.overshoot_floor() == pytest.approx((0.01 * 3.0) ** 2 * 20.0)
    zeros = SimpleNamespace(terms=np.zeros((1, d.train.n, N_ALL)))
    monkeypatch.setattr(d, "evaluate", lambda *a, **k: zeros)
    d.normalise()
    scales = dict(zip(TERMS, d.scales))
    assert scales["overshoot"] == pytest.approx(0.018)
    assert scales["ise"] == TERM_FLOOR["ise"]  # the other terms keep the tuning's floors
