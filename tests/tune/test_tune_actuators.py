"""Tuning with real actuators and noisy sensors (issue 18 item 7): the tuning path switches the
actuator and sensor models on from its scenarios, the smooth surrogates of the rate limit and
the rail speed clamp pass gradients where the hard clips pass none, the gradient through the
closed loop with every limit and noise on is finite and equals central differences, and a short
tune lowers the exact model's objective."""
from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.config.loading import config_from_dict
from mmauv_jax.control import actuators
from mmauv_jax.model.rail_drive import SOFT_WIDTH, soft_clip
from mmauv_jax.tune import optimise as tune
from mmauv_jax.tune.objective import get_problem
from mmauv_jax.tune.spec import TERMS, parse_tune

TINY = Path(__file__).parents[1] / "data" / "tune_tiny.toml"
# every limit binds on this manoeuvre (tests/actuators/test_actuator_limits.py), noise on
LIMITS = {"mma_force_max": 1.5, "mma_speed_max": 0.05, "dp_rate_max_deg": 20.0,
          "dp_time_constant": 0.3, "thrust_min": -2.0, "thrust_max": 8.0}


def _cfg(train_seeds=(0.0, 1.0), **tune_changes):
    raw = tomllib.loads(TINY.read_text())
    raw["vehicle"] = dict(LIMITS)
    raw["sensors"] = {"depth_sigma": 0.05, "pitch_sigma_deg": 0.2, "q_sigma_deg": 0.1}
    raw["tune"].update(tune_changes, gradient="forward")
    raw["tune"]["train"] = {"control.u_ref": [0.8, 1.8], "sensors.seed": list(train_seeds)}
    raw["tune"]["holdout"] = {"control.u_ref": [1.2], "sensors.seed": [7.0, 8.0]}
    return config_from_dict(raw)


def test_tune_options_switch_on_the_models_of_any_scenario():
    """A limit set only in a scenario (not in the config) switches its model on for the whole
    batch; cfg.options() alone would compile it out (and tune with ideal actuators)."""
    raw = tomllib.loads(TINY.read_text())
    raw["tune"]["train"] = {"control.u_ref": [0.8], "vehicle.mma_speed_max": [0.05, float("inf")]}
    raw["tune"]["holdout"] = {"vehicle.dp_rate_max_deg": [20.0], "sensors.depth_sigma": [0.1]}
    cfg = config_from_dict(raw)
    opts = tune.tune_options(cfg, parse_tune(cfg))
    assert (opts.mma_speed_limit, opts.dp_servo, opts.sensor_noise) == (True, True, True)
    assert (opts.mma_force_limit, opts.thrust_limit, opts.thrust_lag, opts.smooth) == (False,) * 4
    off = cfg.options()
    assert not (off.mma_speed_limit or off.dp_servo or off.sensor_noise)
    plain = config_from_dict(tomllib.loads(TINY.read_text()))
    assert tune.tune_options(plain, parse_tune(plain)) == plain.options()  # the thesis's program


def test_soft_clip_is_the_identity_below_the_limit_and_passes_a_gradient_beyond_it():
    v_max = 0.05
    v = jnp.linspace(-0.5 * v_max, 0.5 * v_max, 11)
    np.testing.assert_allclose(soft_clip(v, v_max), v, rtol=0, atol=1e-12 * v_max)
    big = jnp.array([-10.0, -1.1, 1.1, 10.0]) * v_max
    out = soft_clip(big, v_max)
    assert np.all(np.abs(out) <= v_max) and np.all(np.abs(out) > (1 - 1e-3) * v_max)
    # at the limit: v_max - w ln 2, slope 1/2 (hard clip: a kink)
    assert float(soft_clip(v_max, v_max)) == pytest.approx(v_max * (1 - SOFT_WIDTH * np.log(2)), rel=1e-12)
    assert float(jax.grad(soft_clip)(v_max, v_max)) == pytest.approx(0.5, rel=1e-12)
    assert 0 < float(jax.grad(soft_clip)(1.05 * v_max, v_max)) < 0.5
    assert float(jax.grad(lambda x: jnp.clip(x, -v_max, v_max))(1.05 * v_max)) == 0.0
    inf = jnp.inf
    assert float(soft_clip(3.0, inf)) == 3.0 and float(jax.grad(soft_clip)(3.0, inf)) == 1.0


def test_the_tuning_model_clamps_the_rail_speed_with_the_soft_corner():
    """With Options.smooth (the tuning model) the rail speed clamp is soft_clip: a mass driven
    into a 0.01 m/s limit stays strictly below it (the corner's gap), where the exact model
    holds it at the limit to rounding."""
    from mmauv_jax.config import params as P
    from mmauv_jax.config.options import default_options, model_switches
    from mmauv_jax.sim.rollout import simulate

    vals = {"vehicle.mma_speed_max": 0.01, "scenario.t_dive": 2.0, "scenario.z_step": 2.0}
    opts = default_options(t_end=10.0, output_every_s=0.01, **model_switches(vals))
    p = P.replace(P.default_params(), **vals)
    v = {sm: np.abs(np.asarray(jax.jit(lambda p, o=dataclasses.replace(opts, smooth=sm): simulate(p, o)[0])(p)["v_px"]))
         for sm in (False, True)}
    assert np.sum(v[False] > 0.01 - 1e-12) >= 10 and v[False].max() <= 0.01 + 1e-15  # hard: at the limit
    assert np.sum(v[True] > 0.0099) >= 10  # the smooth run saturates too ...
    assert v[True].max() < 0.01 - 1e-8  # ... below the limit: the softplus corner, never the clip


def test_smooth_servo_follows_the_hard_one_and_passes_a_gradient_when_rate_limited():
    step_max, d_max = np.deg2rad(20.0) * 0.01, np.deg2rad(45.0)  # 20 deg/s over dt = 0.01 s, no lag
    inf = jnp.inf
    lim = actuators.ActuatorLimits(force_max=inf, servo_gain=1.0, servo_step_max=step_max,
                                   thrust_min=-inf, thrust_max=inf, thrust_gain=1.0)

    def nxt(cmd, smooth):
        return actuators.servo_step(0.1, cmd, lim, d_max, smooth)

    small = 0.1 + 0.3 * step_max  # within the rate limit: both reach it (0.1 % apart at most)
    assert float(nxt(small, False)) == pytest.approx(small, rel=1e-15)
    assert float(nxt(small, True)) == pytest.approx(small, abs=1e-3 * step_max)
    far = 0.1 + 2.0 * step_max  # twice the rate limit: the hard step has no gradient
    assert float(nxt(far, False)) == pytest.approx(0.1 + step_max, rel=1e-15)
    assert abs(float(nxt(far, True)) - (0.1 + step_max)) < 0.01 * step_max
    assert float(jax.grad(nxt)(far, False)) == 0.0
    assert 1e-3 < float(jax.grad(nxt)(far, True)) < 0.1
    # never beyond the deflection limit: from the limit towards a command at the limit
    assert float(nxt(d_max, True)) <= d_max and float(actuators.servo_step(d_max, d_max, lim, d_max, True)) == d_max


@pytest.fixture(scope="module")
def limited():
    cfg = _cfg()
    spec = parse_tune(cfg)
    opts = tune.tune_options(cfg, spec)
    prob = get_problem(dataclasses.replace(opts, smooth=True), spec.gains, spec.tie_lookahead,
                       spec.segment_steps, 1, spec.gradient)
    return cfg, spec, opts, prob, tune.scenario_batch(cfg, spec.train)


def test_gradient_with_every_limit_and_noise_is_finite_and_equals_differences(limited):
    cfg, spec, opts, prob, batch = limited
    assert opts.mma_force_limit and opts.mma_speed_limit and opts.dp_servo and opts.thrust_limit
    assert opts.sensor_noise and spec.gradient == "forward"
    w = np.array([spec.weights[t] for t in TERMS])
    s = np.ones(len(TERMS))
    y = np.array([g.to_unbounded(v) for g, v in zip(spec.gains, (1.0, 0.05, 0.5))])
    j, _terms, div, g = prob.value_and_grad(y, batch, w, s)
    assert not np.any(div) and np.all(np.isfinite(g)) and np.all(np.abs(g).max(axis=0) > 1e-6)
    # the seeds give different noise, hence different objectives (u_ref 0.8: seeds 0 and 1)
    assert j[0] != j[1]
    h = 1e-4
    gain = lambda yy: np.array([gg.to_gain(v) for gg, v in zip(spec.gains, yy)])  # noqa: E731
    for i in range(len(y)):
        e = np.zeros_like(y)
        e[i] = h
        fd = (prob.evaluate(gain(y + e), batch, w, s)[0] - prob.evaluate(gain(y - e), batch, w, s)[0]) / (2 * h)
        np.testing.assert_allclose(g[:, i], fd, rtol=1e-4, atol=1e-6 * np.abs(g).max(), err_msg=spec.gains[i].key)


def test_short_tune_with_limits_and_noise_lowers_the_exact_objective(limited):
    cfg, spec, _opts, _prob, _batch = limited
    res = tune.run_tune(cfg, spec, progress=False, log=lambda s: None)
    tr = res.evaluation["train"]
    assert tr["tuned"]["objective"] < 0.99 * tr["baseline"]["objective"], tr
    assert tr["tuned"]["diverged"] == 0 and np.all(np.isfinite(res.history["grad_norm"]))
    assert not np.allclose(res.tuned, res.baseline)


def test_the_actuator_tuning_config_tunes_table_4_3_gains_with_limits_and_held_out_seeds():
    """sweeps/tune_actuators.toml (no compute): the Table 4.3 gains from their printed values,
    every limit of its actuator set on in the tuning program, held-out seeds not trained on."""
    from mmauv_jax.config.loading import load_config

    cfg = load_config(Path(__file__).parents[2] / "sweeps" / "tune_actuators.toml")
    spec = parse_tune(cfg)
    assert {g.key: g.config_value for g in spec.gains} == {
        "control.K_pz": 1.0, "control.kappa": 0.0, "control.omega_mma": 0.5, "control.zeta_mma": 2.0}
    opts = tune.tune_options(cfg, spec)
    assert opts.mma_force_limit and opts.mma_speed_limit and opts.dp_servo and opts.sensor_noise
    assert not opts.smooth and spec.smooth
    seeds = lambda scs: {sc["sensors.seed"] for sc in scs}  # noqa: E731
    assert len(seeds(spec.train)) >= 2 and not seeds(spec.train) & seeds(spec.holdout)
