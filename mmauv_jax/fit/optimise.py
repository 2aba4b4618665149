"""Fitting: Adam (optax, gradient clipping) on the batched replay loss from several starts, then
the Gauss-Newton uncertainty at the optimum and the per-log errors before / after.

    spec = parse_fit(cfg)                          # fit.spec
    train, held = load_logs(cfg, spec)             # fit.logs (replay files)
    result = run_fit(cfg, spec, train, held)       # FitResult

Coordinates: each parameter lives in the bounded transform of `tune.spec.GainSpec` (log or
sigmoid onto (lo, hi)). Every iteration is ONE batched value-and-grad over all (start, log)
pairs; a start's loss is the sum of its logs' losses (`fit.objective`) plus its priors
sum_p w_p (x_p - prior_p)^2. Start 0 is the spec's start; starts 1.. are uniform draws in the
transformed space (seeded by fit.seed). A row whose gradient is not finite, or that diverged,
is left out of that start's step (counted as dropped). The fitted values are the iterate with
the lowest recorded loss over all starts.

Uncertainty (`uncertainty`): with J_c = d sim_c / d x on the valid training samples, the loss
weights W_c = w_c / N_c and the residual variance s_c^2 = RSS_c / (N_c - P) per channel,

    A = sum_c W_c J_c^T J_c + diag(w_prior),   B = sum_c W_c^2 s_c^2 J_c^T J_c,
    Cov = A^-1 B A^-1

(the sandwich of weighted least squares; with W_c proportional to 1 / s_c^2 and no prior it is
the Fisher inverse (sum_c J_c^T J_c / s_c^2)^-1). sigma = sqrt(diag Cov); correlations =
Cov_ij / (sigma_i sigma_j). It assumes independent residuals between grid samples: model error
that is correlated in time makes sigma optimistic.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from mmauv_jax.config import replay as rpl
from mmauv_jax.config.loading import Config
from mmauv_jax.fit.groups import Layout, build_layout
from mmauv_jax.fit.logs import Grid, Log, grid_targets, replay_options, window_list
from mmauv_jax.fit.objective import FitProblem, residuals, segment_samples
from mmauv_jax.fit.spec import CHANNELS, FitSpec
from mmauv_jax.tune.optimise import scenario_batch
from mmauv_jax.tune.spec import logit
from mmauv_jax.xla.setup import check_dtype


@dataclasses.dataclass
class LogEval:
    """Errors of one parameter set on a batch of logs."""

    rms: list[dict]  # per log: channel -> rms (NaN where the channel has no valid sample)
    sse: np.ndarray  # (L, C)
    resid: np.ndarray  # (L, C, N) simulated minus logged (heading wrapped), 0 where masked
    sim: np.ndarray  # (L, C, N) simulated channels on the grid
    diverged: np.ndarray  # (L,)


@dataclasses.dataclass
class FitResult:
    spec: FitSpec
    keys: tuple[str, ...]  # (F,) the slots' names ("KEY", or "KEY@GROUP": fit.groups)
    start: np.ndarray  # (F,)
    fitted: np.ndarray  # (F,)
    sigma: np.ndarray  # (F,)
    correlation: np.ndarray  # (F, F)
    history: pd.DataFrame
    grid_t: np.ndarray  # (N,)
    train: dict  # {"logs": [names], "grid": Grid, "before": LogEval, "after": LogEval}
    held_out: dict  # same keys (empty lists without held-out logs)
    residual_sigma: dict  # channel -> s_c at the optimum (training)
    best_start: int
    loss_before: float
    loss_after: float
    compile_s: float
    search_wall_s: float
    layout: Layout | None = None  # fit.groups: which logs share which value
    logs: dict | None = None  # {"train": [Log], "held_out": [Log]}


def fit_options(cfg: Config, spec: FitSpec, logs: Sequence[Log], n_samples: int):
    """The Options of every run of the fit: a horizon that covers the grid, sampled at it; open
    loop on the logs' histories when they are replay files (`fit.logs.replay_options`)."""
    t_end = n_samples * spec.sample_every_s
    if all(lg.replay is not None for lg in logs):
        return replay_options(cfg, t_end, spec.sample_every_s)
    if any(lg.replay is not None for lg in logs):
        raise ValueError("a fit's logs are all replay files or none")
    opts = cfg.with_values({"scenario.t_end": t_end,
                            "scenario.output_every_s": spec.sample_every_s}).options()
    return dataclasses.replace(opts, smooth=False)


def _rms(sse, mask) -> list[dict]:
    counts = mask.sum(axis=2)
    out = []
    for i in range(sse.shape[0]):
        out.append({c: (float(np.sqrt(sse[i, k] / counts[i, k])) if counts[i, k] > 0 else math.nan)
                    for k, c in enumerate(CHANNELS)})
    return out


class LogBatch:
    """One batch of logs on the shared grid, as the rows of a FitProblem."""

    def __init__(self, cfg: Config, logs: Sequence[Log], grid: Grid, opts):
        self.logs, self.grid = list(logs), grid
        self.params = scenario_batch(cfg, [lg.overrides for lg in logs], opts.jnp_dtype)
        if logs[0].replay is not None:  # the histories on the controller grid (config/replay.py)
            inputs, _log = rpl.replay_batch([lg.replay for lg in logs], opts, opts.jnp_dtype)
            self.params = rpl.with_replay(self.params, inputs)

    def repeat(self, k: int):
        """The batch repeated k times (rows: start-major)."""
        rep = lambda x: jnp.concatenate([jnp.asarray(x)] * k, axis=0)  # noqa: E731
        return (jax.tree_util.tree_map(rep, self.params), np.concatenate([self.grid.target] * k),
                np.concatenate([self.grid.mask] * k))


def run_fit(cfg: Config, spec: FitSpec, train: Sequence[Log], held: Sequence[Log] = (),
            log: Callable[[str], None] = print) -> FitResult:
    """Fit `spec.params` on the `train` logs; evaluate before/after on train and `held`."""
    check_dtype(cfg.options())
    lay = build_layout(spec, train, held)
    dt = cfg.options().dt
    all_logs = list(train) + list(held)
    n = grid_targets(all_logs, spec.sample_every_s, dt, window_list(spec, all_logs)).n_samples
    gtrain = grid_targets(train, spec.sample_every_s, dt, window_list(spec, train), n)
    gheld = grid_targets(held, spec.sample_every_s, dt, window_list(spec, held), n) if held else None
    opts = fit_options(cfg, spec, all_logs, n)
    seg = segment_samples(n, gtrain.steps_per_sample, spec.segment_steps)
    rows = max(spec.starts * len(train), len(held))  # every batch padded to one shape
    prob = FitProblem(opts, spec.gains, gtrain.steps_per_sample, n, seg, spec.gradient, rows)
    counts = gtrain.counts()
    w = spec.channel_weights()
    w_norm = np.where(counts > 0, w / np.maximum(counts, 1.0), 0.0)
    btrain = LogBatch(cfg, train, gtrain, opts)
    bheld = LogBatch(cfg, held, gheld, opts) if held else None

    t0 = time.perf_counter()
    start = lay.start
    before = _evaluate(prob, btrain, lay.train_values(start), w_norm)
    compile_s = time.perf_counter() - t0
    rows: list[dict] = []
    t1 = time.perf_counter()
    fitted, best_start = _adam(spec, lay, prob, btrain, w_norm, rows, log)
    fitted, after = _gauss_newton(spec, lay, prob, btrain, fitted, w_norm, rows, t1)
    search_wall = time.perf_counter() - t1
    sigma, corr, s_c, inert = uncertainty(prob, btrain, fitted, after, lay, w_norm)
    for key in inert:
        log(f"warning: fit.params.{key} has no effect on the compared channels of these logs "
            "(its Jacobian is 0: a key this vehicle or replay does not read?)")
    heldd = {"logs": [lg.name for lg in held], "grid": gheld}
    if bheld is not None:
        heldd.update(before=_evaluate(prob, bheld, lay.held_values(start), w_norm),
                     after=_evaluate(prob, bheld, lay.held_values(fitted), w_norm))
    loss = lambda ev, x: _loss(ev, lay, x, w_norm)  # noqa: E731
    return FitResult(spec, lay.names, start, np.asarray(fitted, float), sigma, corr,
                     pd.DataFrame(rows), gtrain.t,
                     {"logs": [lg.name for lg in train], "grid": gtrain, "before": before,
                      "after": after}, heldd, s_c, best_start, loss(before, start),
                     loss(after, fitted), compile_s, search_wall, lay,
                     {"train": list(train), "held_out": list(held)})


def _evaluate(prob: FitProblem, batch: LogBatch, values, w_norm) -> LogEval:
    """Errors of the per-log parameter values (L, P) on the batch."""
    vals = np.asarray(values, float)
    _j, sse, div, sim = prob.evaluate(vals, batch.params, batch.grid.target, batch.grid.mask,
                                      w_norm)
    resid = np.where(batch.grid.mask > 0, np.asarray(residuals(sim, batch.grid.target)), 0.0)
    return LogEval(_rms(sse, batch.grid.mask), sse, resid, sim, div)


def prior_loss(lay: Layout, x, xp=np):
    """sum_f w_f (x_f - prior_f)^2 over the slots with a prior (`xp`: numpy or jax.numpy)."""
    return xp.sum(xp.asarray(lay.weight) * (x - xp.asarray(lay.prior)) ** 2)


def _slot_gains(spec: FitSpec, lay: Layout):
    return [spec.gains[p] for p in lay.param]


def _starts(spec: FitSpec, lay: Layout) -> np.ndarray:
    """(S, F) optimiser coordinates: the layout's start, then uniform draws in the transform."""
    rng = np.random.default_rng(spec.seed)
    gains = _slot_gains(spec, lay)
    ys = [np.array([g.to_unbounded(x) for g, x in zip(gains, lay.start)], float)]
    for _ in range(spec.starts - 1):
        u = rng.uniform(0.02, 0.98, size=len(gains))
        ys.append(logit(u))
    return np.stack(ys)


def _adam(spec: FitSpec, lay: Layout, prob: FitProblem, batch: LogBatch, w_norm, rows, log):
    import optax

    gains = _slot_gains(spec, lay)
    to_x = lambda y: np.array([g.to_gain(y[i]) for i, g in enumerate(gains)])  # noqa: E731
    prior_vg = jax.jit(jax.value_and_grad(
        lambda y: prior_loss(lay, jnp.stack([g.to_gain(y[i], jnp) for i, g in enumerate(gains)]),
                             jnp)))
    ys = _starts(spec, lay)
    S, L = ys.shape[0], len(batch.logs)
    opt = optax.chain(optax.clip_by_global_norm(spec.clip_norm), optax.adam(spec.learning_rate))
    states = [opt.init(y) for y in ys]
    params_r, target_r, mask_r = batch.repeat(S)
    best = (math.inf, None, 0)
    t0 = time.perf_counter()
    for it in range(spec.iterations):
        y_rows = np.concatenate([y[lay.train_idx] for y in ys])  # (S L, P): each log's slots
        j, sse, div, g = prob.value_and_grad(y_rows, params_r, target_r, mask_r, w_norm)
        for s in range(S):
            sl = slice(s * L, (s + 1) * L)
            ok = np.all(np.isfinite(g[sl]), axis=1) & np.isfinite(j[sl]) & ~np.asarray(div[sl], bool)
            pj, pg = prior_vg(jnp.asarray(ys[s]))
            js = float(np.sum(j[sl]) + pj) if np.all(np.isfinite(j[sl])) else math.inf
            grad = lay.free_gradient(g[sl], ok) + np.asarray(pg)
            x = to_x(ys[s])
            mse = sse[sl].sum(0) / np.maximum(batch.grid.counts(), 1.0)
            row = {"iteration": it, "start": s, "loss": js}
            row.update({f"mse_{c}": float(mse[k]) for k, c in enumerate(CHANNELS)
                        if spec.channels[c] > 0})
            row.update({k: float(v) for k, v in zip(lay.names, x)})
            row.update(grad_norm=float(np.linalg.norm(grad)), dropped_runs=int(np.sum(~ok)),
                       wall_s=time.perf_counter() - t0)
            rows.append(row)
            if js < best[0]:
                best = (js, x, s)
            updates, states[s] = opt.update(grad, states[s], ys[s])
            ys[s] = np.asarray(optax.apply_updates(ys[s], updates))
        if it == 0 or (it + 1) % max(1, spec.iterations // 5) == 0:
            log(f"fit: iteration {it + 1}/{spec.iterations}: best loss {best[0]:.6g} "
                f"({time.perf_counter() - t0:.0f} s)")
    if best[1] is None:
        log("fit: no iterate had a finite loss; keeping the start values")
        return lay.start.copy(), 0
    return best[1], best[2]


def _normal_equations(lay: Layout, jac, ev: LogEval, mask, w_norm, x):
    """(A, g, B) of the weighted least squares at the slot values x: A = sum_c W_c J_c^T J_c +
    diag(w_prior), g = the loss gradient / 2, B = sum_c W_c^2 s_c^2 J_c^T J_c; and s_c per
    channel. `jac` (L, C, N, F) is d sim / d slots."""
    F = len(x)
    counts = mask.sum(axis=(0, 2))
    A = np.diag(lay.weight).astype(float)
    g = lay.weight * (np.asarray(x, float) - lay.prior)
    B = np.zeros((F, F))
    s_c = {}
    for k, c in enumerate(CHANNELS):
        if w_norm[k] <= 0 or counts[k] <= 0:
            continue
        sel = mask[:, k] > 0
        Jc = jac[:, k][sel]  # (M, F)
        rc = ev.resid[:, k][sel]
        JtJ = Jc.T @ Jc
        var = float(ev.sse[:, k].sum() / max(counts[k] - F, 1.0))
        s_c[c] = math.sqrt(var)
        A += w_norm[k] * JtJ
        g += w_norm[k] * Jc.T @ rc
        B += w_norm[k] ** 2 * var * JtJ
    return A, g, B, s_c


def _free_jacobian(prob: FitProblem, batch: LogBatch, lay: Layout, x):
    return lay.free_jacobian(prob.jacobian(lay.train_values(x), batch.params))


def _gauss_newton(spec: FitSpec, lay: Layout, prob: FitProblem, batch: LogBatch, x, w_norm, rows,
                  t0):
    """`spec.polish` Gauss-Newton steps from Adam's best iterate, each halved until the loss
    falls (and kept inside the bounds): Adam's constant step circles the optimum; Gauss-Newton
    converges there in a few steps. Returns (x, LogEval at x)."""
    gains = _slot_gains(spec, lay)
    lo = np.array([g.lo for g in gains])
    hi = np.array([g.hi for g in gains])
    x = np.asarray(x, float)
    ev = _evaluate(prob, batch, lay.train_values(x), w_norm)
    loss = _loss(ev, lay, x, w_norm)
    for it in range(spec.polish):
        jac = _free_jacobian(prob, batch, lay, x)
        A, g, _B, _s = _normal_equations(lay, jac, ev, batch.grid.mask, w_norm, x)
        try:
            step = -np.linalg.solve(A, g)
        except np.linalg.LinAlgError:
            break
        accepted = False
        for _half in range(6):
            xn = np.clip(x + step, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
            evn = _evaluate(prob, batch, lay.train_values(xn), w_norm)
            ln = _loss(evn, lay, xn, w_norm)
            if np.isfinite(ln) and ln <= loss:
                accepted = True
                break
            step = step / 2.0
        if not accepted:
            break
        x, ev, loss = xn, evn, ln
        row = {"iteration": spec.iterations + it, "start": -1, "loss": loss}
        row.update({k: float(v) for k, v in zip(lay.names, x)})
        row.update(grad_norm=float(np.linalg.norm(2 * g)), dropped_runs=0,
                   wall_s=time.perf_counter() - t0)
        rows.append(row)
    return x, ev


def _loss(ev: LogEval, lay: Layout, x, w_norm) -> float:
    return float(np.sum(w_norm * ev.sse.sum(0)) + prior_loss(lay, np.asarray(x, float)))


def uncertainty(prob: FitProblem, batch: LogBatch, x, ev: LogEval, lay: Layout, w_norm):
    """(sigma (F,), correlation (F, F), residual sigma per channel, the slots whose Jacobian is
    0 on every valid sample) at the slot values x (module docstring)."""
    jac = _free_jacobian(prob, batch, lay, np.asarray(x, float))
    live = batch.grid.mask[..., None] * np.nan_to_num(jac)
    inert = [k for i, k in enumerate(lay.names) if not np.any(live[..., i])]
    A, _g, B, s_c = _normal_equations(lay, jac, ev, batch.grid.mask, w_norm, np.asarray(x, float))
    try:
        Ainv = np.linalg.inv(A)
        cov = Ainv @ B @ Ainv
    except np.linalg.LinAlgError:
        cov = np.full(A.shape, np.nan)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sigma, sigma)
    return sigma, corr, s_c, inert
