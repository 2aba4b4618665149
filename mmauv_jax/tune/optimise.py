"""Gain tuning: gradient descent through the closed loop (optax Adam with clipping) or random
search, over a batch of training scenarios, checked on held-out scenarios with the exact model.

    cfg = load_config("sweeps/tune_depth.toml")
    spec = parse_tune(cfg)                     # the [tune] table, validated (tune.spec)
    result = run_tune(cfg, spec)               # history DataFrame, tuned gains, evaluations
    tuned_cfg = tuned_config(cfg, spec, result.tuned)

Gradient method. Gains live in a transformed space that keeps them inside (lo, hi):
``log``: x = exp(log lo + (log hi - log lo) sigmoid(y)), ``sigmoid``: x = lo + (hi - lo)
sigmoid(y). Each iteration is one value-and-grad of the batch-mean objective over the training
scenarios with the tuning model (`Options.smooth = tune.smooth`), in reverse mode through the
checkpointed segments (sim.checkpointed) or in forward mode (`tune.gradient`; "auto" = forward for <= 3
gains, where it is faster and leaner: benchmarks/tune_memory.py, benchmarks/RESULTS.md); the
gradient is taken per scenario and scenarios whose gradient is not finite are left out of that
step (counted in the history as dropped_runs), and so are diverged runs (their state is frozen;
the objective charges them a penalty instead, see `tune.objective`). The tuned gains are the
iterate with the lowest recorded training objective.

Random search (the baseline for "does the gradient pay?"): the start gains, then uniform draws
in the same transformed space (log-uniform for ``log`` gains), each evaluated on the training
scenarios with the exact model; the tuned gains are the best draw. With the same
`tune.iterations` both methods simulate the same number of runs (iterations x training
scenarios); a value-and-grad costs several forward passes of wall time, which the summary
reports.

Final evaluation: the config (baseline, e.g. Table 4.3) gains and the tuned gains, exact model,
on the training and the held-out scenarios.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from mmauv_jax.config import schema
from mmauv_jax.config.loading import Config
from mmauv_jax.config.options import SWITCH_KEYS, Options, model_switches
from mmauv_jax.config.params import params_from_values, resolve_derived
from mmauv_jax.tune.objective import Problem, get_problem
from mmauv_jax.tune.spec import TERM_FLOOR, TERMS, TuneSpec, logit, parse_tune
from mmauv_jax.xla.setup import check_dtype

__all__ = ["TuneResult", "parse_tune", "run_tune", "scenario_batch", "tune_options", "tuned_config"]


def scenario_batch(cfg: Config, scenarios, dtype=None):
    """Params with a leading scenario axis: the config's values with each scenario's overrides."""
    dtype = dtype or cfg.options().jnp_dtype
    rows = []
    for sc in scenarios:
        values = dict(cfg.values)
        values.update(sc)
        rows.append(resolve_derived(values))
    stacked = {f.key: np.stack([np.asarray(r[f.key], dtype=float) for r in rows])
               for f in schema.FIELDS if not f.is_static}
    return params_from_values(stacked, dtype)


def tune_options(cfg: Config, spec: TuneSpec) -> Options:
    """The exact model's Options of a tuning run: the config's, with each actuator and sensor
    model switched on (`options.model_switches`) where the config or ANY training or held-out
    scenario has it on, so one program serves both batches (an inf limit is a no-op)."""
    return options_for(cfg, spec.train + spec.holdout)


def options_for(cfg: Config, scenarios) -> Options:
    """The exact model's Options for the config and a list of scenario overrides (dicts): each
    model switched on where the config or any scenario has it on (`tune_options`)."""
    values = {}
    for key in SWITCH_KEYS:
        seen = [cfg.values.get(key)] + [sc[key] for sc in scenarios if key in sc]
        seen = [v for v in seen if v is not None]
        if seen:
            values[key] = np.asarray(seen, float)
    return dataclasses.replace(cfg.options(), smooth=False, **model_switches(values))


def tuned_config(cfg: Config, spec: TuneSpec, values) -> Config:
    """The config with the tuned gains written in (Delta stays derived when it was)."""
    changes = {g.key: float(v) for g, v in zip(spec.gains, values)}
    return cfg.with_values(changes)


@dataclasses.dataclass
class TuneResult:
    method: str
    history: pd.DataFrame
    baseline: np.ndarray  # config gain values
    start: np.ndarray  # optimiser start
    tuned: np.ndarray  # tuned gain values
    scales: np.ndarray  # normalisation of the terms
    weights: np.ndarray
    evaluation: dict  # {"train"|"holdout": {"baseline"|"tuned": {"objective", terms..., "diverged"}}}
    runs: int  # simulated runs spent by the search (not counting the final evaluation)
    search_wall_s: float
    compile_s: float

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"method": self.method, "runs": self.runs,
                               "search_wall_s": self.search_wall_s, "compile_s": self.compile_s,
                               "scales": dict(zip(TERMS, self.scales.tolist())),
                               "weights": dict(zip(TERMS, self.weights.tolist())),
                               "evaluation": self.evaluation}
        for name, ev in self.evaluation.items():
            b, t = ev["baseline"]["objective"], ev["tuned"]["objective"]
            out[f"{name}_change_pct"] = 100.0 * (t - b) / b if b else float("nan")
        return out


def _progress(total: int, desc: str, enabled: bool | None):
    from tqdm.auto import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, dynamic_ncols=True)


def _eval_dict(j, terms, div, weights, scales) -> dict:
    d = {"objective": float(np.mean(j)), "diverged": int(np.sum(div)),
         "per_scenario": [float(v) for v in j]}
    for i, name in enumerate(TERMS):
        d[name] = float(np.mean(terms[:, i]))
    return d


def run_tune(cfg: Config, spec: TuneSpec | None = None, progress: bool | None = None,
             log: Callable[[str], None] = print) -> TuneResult:
    """Tune `spec.gains` on `spec.train` with `spec.method`; evaluate on train and holdout."""
    spec = spec or parse_tune(cfg)
    check_dtype(cfg.options())  # before the scenario batches are made in that dtype
    opts_exact = tune_options(cfg, spec)
    opts_tune = dataclasses.replace(opts_exact, smooth=spec.smooth)
    dtype = opts_exact.jnp_dtype
    train = scenario_batch(cfg, spec.train, dtype)
    holdout = scenario_batch(cfg, spec.holdout, dtype) if spec.holdout else None
    exact = get_problem(opts_exact, spec.gains, spec.tie_lookahead, spec.segment_steps,
                        spec.devices, spec.gradient)
    tuning = get_problem(opts_tune, spec.gains, spec.tie_lookahead, spec.segment_steps,
                         spec.devices, spec.gradient)
    weights = np.array([spec.weights[t] for t in TERMS], float)
    baseline = spec.baseline_vector()

    # the normalisation: training-batch means at the config gains, exact model
    t0 = time.perf_counter()
    _j, terms, _div = exact.evaluate(baseline, train, weights, np.ones(len(TERMS)))
    compile_s = time.perf_counter() - t0
    if spec.normalise:
        scales = np.array([max(float(np.mean(terms[:, i])), TERM_FLOOR[t])
                           for i, t in enumerate(TERMS)])
    else:
        scales = np.ones(len(TERMS))
    base_train = _eval_dict(*exact.evaluate(baseline, train, weights, scales), weights, scales)

    rows = []
    t_search = time.perf_counter()
    if spec.method == "grad":
        tuned, runs = _grad_search(spec, tuning, train, weights, scales, rows, progress, log)
    else:
        tuned, runs = _random_search(spec, exact, train, weights, scales, rows, progress)
    search_wall = time.perf_counter() - t_search
    history = pd.DataFrame(rows)

    evaluation = {"train": {"baseline": base_train,
                            "tuned": _eval_dict(*exact.evaluate(tuned, train, weights, scales),
                                                weights, scales)}}
    if holdout is not None:
        evaluation["holdout"] = {
            "baseline": _eval_dict(*exact.evaluate(baseline, holdout, weights, scales), weights, scales),
            "tuned": _eval_dict(*exact.evaluate(tuned, holdout, weights, scales), weights, scales)}
    return TuneResult(spec.method, history, baseline, spec.init_vector(), np.asarray(tuned, float),
                      scales, weights, evaluation, runs, search_wall, compile_s)


def _row(it, method, j, terms, div, values, keys, runs, wall, **extra):
    r = {"iteration": it, "method": method, "objective": float(np.mean(j))}
    for i, name in enumerate(TERMS):
        r[name] = float(np.mean(terms[:, i]))
    r["diverged"] = int(np.sum(div))
    for k, v in zip(keys, values):
        r[k] = float(v)
    r["runs"] = runs
    r["wall_s"] = wall
    r.update(extra)
    return r


def _grad_search(spec: TuneSpec, prob: Problem, train, weights, scales, rows, progress, log):
    import optax

    keys = spec.keys
    y = np.array([g.to_unbounded(g.init) for g in spec.gains], float)
    opt = optax.chain(optax.clip_by_global_norm(spec.clip_norm), optax.adam(spec.learning_rate))
    state = opt.init(y)
    n = len(spec.train)
    best_j, best_x = math.inf, None
    t0 = time.perf_counter()
    bar = _progress(spec.iterations, "tune (grad)", progress)
    for it in range(spec.iterations):
        x = np.array([g.to_gain(y[i]) for i, g in enumerate(spec.gains)])
        j, terms, div, g = prob.value_and_grad(y, train, weights, scales)
        ok = np.all(np.isfinite(g), axis=1) & np.isfinite(j) & ~np.asarray(div, bool)
        n_bad = int(np.sum(~ok))
        grad = np.mean(g[ok], axis=0) if ok.any() else np.zeros_like(y)
        jm = float(np.mean(j)) if np.all(np.isfinite(j)) else math.inf
        rows.append(_row(it, "grad", j, terms, div, x, keys, (it + 1) * n, time.perf_counter() - t0,
                         grad_norm=float(np.linalg.norm(grad)), dropped_runs=n_bad))
        if jm < best_j:
            best_j, best_x = jm, x
        updates, state = opt.update(grad, state, y)
        y = np.asarray(optax.apply_updates(y, updates))
        bar.set_postfix(J=f"{jm:.4g}", best=f"{best_j:.4g}")
        bar.update(1)
    bar.close()
    if best_x is None:
        log("tune: no iterate had a finite objective; keeping the start gains")
        best_x = spec.init_vector()
    return best_x, spec.iterations * n


def _random_search(spec: TuneSpec, prob: Problem, train, weights, scales, rows, progress):
    keys = spec.keys
    rng = np.random.default_rng(spec.seed)
    n = len(spec.train)
    best_j, best_x = math.inf, spec.init_vector()
    t0 = time.perf_counter()
    bar = _progress(spec.iterations, "tune (random)", progress)
    for it in range(spec.iterations):
        if it == 0:
            x = spec.init_vector()
        else:
            u = rng.uniform(size=len(spec.gains))
            x = np.array([g.to_gain(logit(ui)) for g, ui in zip(spec.gains, u)])
        j, terms, div = prob.evaluate(x, train, weights, scales)
        jm = float(np.mean(j)) if np.all(np.isfinite(j)) else math.inf
        if jm < best_j:
            best_j, best_x = jm, x
        rows.append(_row(it, "random", j, terms, div, x, keys, (it + 1) * n,
                         time.perf_counter() - t0, best_objective=best_j))
        bar.set_postfix(J=f"{jm:.4g}", best=f"{best_j:.4g}")
        bar.update(1)
    bar.close()
    return best_x, spec.iterations * n


def held_out_traces(cfg: Config, spec: TuneSpec, tuned, scenario: dict | None = None):
    """(scenario, baseline trace, tuned trace) DataFrames of one held-out (else training) run."""
    from mmauv_jax.sim.single import run_single

    sc = scenario if scenario is not None else (spec.holdout or spec.train)[0]
    base_cfg = cfg.with_values(sc)
    tuned_cfg = tuned_config(base_cfg, spec, tuned)
    return sc, run_single(base_cfg)[0], run_single(tuned_cfg)[0]

