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
from mmauv_jax.fit.logs import Grid, Log, grid_targets, replay_options, window_list
from mmauv_jax.fit.objective import FitProblem, residuals, segment_samples
from mmauv_jax.fit.spec import CHANNELS, FitSpec
from mmauv_jax.tune.optimise import scenario_batch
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
    keys: tuple[str, ...]
    start: np.ndarray  # (P,)
    fitted: np.ndarray  # (P,)
    sigma: np.ndarray  # (P,)
    correlation: np.ndarray  # (P, P)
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
    dt = cfg.options().dt
    all_logs = list(train) + list(held)
    n = grid_targets(all_logs, spec.sample_every_s, dt, window_list(spec, all_logs)).n_samples
    gtrain = grid_targets(train, spec.sample_every_s, dt, window_list(spec, train), n)
    gheld = grid_targets(held, spec.sample_every_s, dt, window_list(spec, held), n) if held else None
    opts = fit_options(cfg, spec, all_logs, n)
    seg = segment_samples(n, gtrain.steps_per_sample, spec.segment_steps)
    prob = FitProblem(opts, spec.gains, gtrain.steps_per_sample, n, seg, spec.gradient)
    counts = gtrain.counts()
    w = spec.channel_weights()
    w_norm = np.where(counts > 0, w / np.maximum(counts, 1.0), 0.0)
    btrain = LogBatch(cfg, train, gtrain, opts)
    bheld = LogBatch(cfg, held, gheld, opts) if held else None

    t0 = time.perf_counter()
    start = spec.start_vector()
    before = _evaluate(prob, btrain, start, w_norm)
    compile_s = time.perf_counter() - t0
    rows: list[dict] = []
    t1 = time.perf_counter()
    fitted, best_start = _adam(spec, prob, btrain, w_norm, rows, log)
    fitted, after = _gauss_newton(spec, prob, btrain, fitted, w_norm, rows, t1)
    search_wall = time.perf_counter() - t1
    sigma, corr, s_c, inert = uncertainty(prob, btrain, fitted, after, spec, w_norm)
    for key in inert:
        log(f"warning: fit.params.{key} has no effect on the compared channels of these logs "
            "(its Jacobian is 0: a key this vehicle or replay does not read?)")
    heldd = {"logs": [lg.name for lg in held], "grid": gheld}
    if bheld is not None:
        heldd.update(before=_evaluate(prob, bheld, start, w_norm),
                     after=_evaluate(prob, bheld, fitted, w_norm))
    loss = lambda ev, x: _loss(ev, spec, x, w_norm)  # noqa: E731
    return FitResult(spec, spec.keys, start, np.asarray(fitted, float), sigma, corr,
                     pd.DataFrame(rows), gtrain.t,
                     {"logs": [lg.name for lg in train], "grid": gtrain, "before": before,
                      "after": after}, heldd, s_c, best_start, loss(before, start),
                     loss(after, fitted), compile_s, search_wall)


def _evaluate(prob: FitProblem, batch: LogBatch, values, w_norm) -> LogEval:
    vals = np.tile(np.asarray(values, float), (len(batch.logs), 1))
    _j, sse, div, sim = prob.evaluate(vals, batch.params, batch.grid.target, batch.grid.mask,
                                      w_norm)
    resid = np.where(batch.grid.mask > 0, np.asarray(residuals(sim, batch.grid.target)), 0.0)
    return LogEval(_rms(sse, batch.grid.mask), sse, resid, sim, div)


def prior_loss(spec: FitSpec, x, xp=np):
    """sum_p w_p (x_p - prior_p)^2 over the parameters with a prior (`xp`: numpy or jax.numpy)."""
    total = xp.zeros(())
    for i, p in enumerate(spec.params):
        if p.weight > 0:
            total = total + p.weight * (x[i] - p.prior) ** 2
    return total


def _starts(spec: FitSpec) -> np.ndarray:
    """(S, P) optimiser coordinates: the spec's start, then uniform draws in the transform."""
    rng = np.random.default_rng(spec.seed)
    ys = [np.array([g.to_unbounded(g.init) for g in spec.gains], float)]
    for _ in range(spec.starts - 1):
        u = rng.uniform(0.02, 0.98, size=len(spec.gains))
        ys.append(np.log(u) - np.log1p(-u))
    return np.stack(ys)


def _adam(spec: FitSpec, prob: FitProblem, batch: LogBatch, w_norm, rows, log):
    import optax

    gains = spec.gains
    to_x = lambda y: np.array([g.to_gain(y[i]) for i, g in enumerate(gains)])  # noqa: E731
    prior_vg = jax.jit(jax.value_and_grad(
        lambda y: prior_loss(spec, jnp.stack([g.to_gain(y[i], jnp) for i, g in enumerate(gains)]),
                             jnp)))
    ys = _starts(spec)
    S, L = ys.shape[0], len(batch.logs)
    opt = optax.chain(optax.clip_by_global_norm(spec.clip_norm), optax.adam(spec.learning_rate))
    states = [opt.init(y) for y in ys]
    params_r, target_r, mask_r = batch.repeat(S)
    best = (math.inf, None, 0)
    t0 = time.perf_counter()
    for it in range(spec.iterations):
        y_rows = np.repeat(ys, L, axis=0)
        j, sse, div, g = prob.value_and_grad(y_rows, params_r, target_r, mask_r, w_norm)
        for s in range(S):
            sl = slice(s * L, (s + 1) * L)
            ok = np.all(np.isfinite(g[sl]), axis=1) & np.isfinite(j[sl]) & ~np.asarray(div[sl], bool)
            pj, pg = prior_vg(jnp.asarray(ys[s]))
            js = float(np.sum(j[sl]) + pj) if np.all(np.isfinite(j[sl])) else math.inf
            grad = np.sum(g[sl][ok], axis=0) + np.asarray(pg)
            x = to_x(ys[s])
            mse = sse[sl].sum(0) / np.maximum(batch.grid.counts(), 1.0)
            row = {"iteration": it, "start": s, "loss": js}
            row.update({f"mse_{c}": float(mse[k]) for k, c in enumerate(CHANNELS)
                        if spec.channels[c] > 0})
            row.update({k: float(v) for k, v in zip(spec.keys, x)})
            row.update(grad_norm=float(np.linalg.norm(grad)), dropped_runs=int(np.sum(~ok)),
                       wall_s=time.perf_counter() - t0)
            rows.append(row)
            if js < best[0]:
                best = (js, x, s)
            updates, states[s] = opt.update(grad, states[s], ys[s])
            ys[s] = np.asarray(optax.apply_updates(ys[s], updates))
    if best[1] is None:
        log("fit: no iterate had a finite loss; keeping the start values")
        return spec.start_vector(), 0
    return best[1], best[2]


def _normal_equations(spec: FitSpec, jac, ev: LogEval, mask, w_norm, x):
    """(A, g, B) of the weighted least squares at x: A = sum_c W_c J_c^T J_c + diag(w_prior),
    g = the loss gradient / 2, B = sum_c W_c^2 s_c^2 J_c^T J_c; and s_c per channel."""
    P = len(x)
    counts = mask.sum(axis=(0, 2))
    A = np.diag([p.weight for p in spec.params]).astype(float)
    g = np.array([p.weight * (x[i] - p.prior) for i, p in enumerate(spec.params)], float)
    B = np.zeros((P, P))
    s_c = {}
    for k, c in enumerate(CHANNELS):
        if w_norm[k] <= 0 or counts[k] <= 0:
            continue
        sel = mask[:, k] > 0
        Jc = jac[:, k][sel]  # (M, P)
        rc = ev.resid[:, k][sel]
        JtJ = Jc.T @ Jc
        var = float(ev.sse[:, k].sum() / max(counts[k] - P, 1.0))
        s_c[c] = math.sqrt(var)
        A += w_norm[k] * JtJ
        g += w_norm[k] * Jc.T @ rc
        B += w_norm[k] ** 2 * var * JtJ
    return A, g, B, s_c


def _gauss_newton(spec: FitSpec, prob: FitProblem, batch: LogBatch, x, w_norm, rows, t0):
    """`spec.polish` Gauss-Newton steps from Adam's best iterate, each halved until the loss
    falls (and kept inside the bounds): Adam's constant step circles the optimum; Gauss-Newton
    converges there in a few steps. Returns (x, LogEval at x)."""
    lo = np.array([g.lo for g in spec.gains])
    hi = np.array([g.hi for g in spec.gains])
    x = np.asarray(x, float)
    ev = _evaluate(prob, batch, x, w_norm)
    loss = _loss(ev, spec, x, w_norm)
    for it in range(spec.polish):
        jac = prob.jacobian(np.tile(x, (len(batch.logs), 1)), batch.params)
        A, g, _B, _s = _normal_equations(spec, jac, ev, batch.grid.mask, w_norm, x)
        try:
            step = -np.linalg.solve(A, g)
        except np.linalg.LinAlgError:
            break
        accepted = False
        for _half in range(6):
            xn = np.clip(x + step, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
            evn = _evaluate(prob, batch, xn, w_norm)
            ln = _loss(evn, spec, xn, w_norm)
            if np.isfinite(ln) and ln <= loss:
                accepted = True
                break
            step = step / 2.0
        if not accepted:
            break
        x, ev, loss = xn, evn, ln
        row = {"iteration": spec.iterations + it, "start": -1, "loss": loss}
        row.update({k: float(v) for k, v in zip(spec.keys, x)})
        row.update(grad_norm=float(np.linalg.norm(2 * g)), dropped_runs=0,
                   wall_s=time.perf_counter() - t0)
        rows.append(row)
    return x, ev


def _loss(ev: LogEval, spec: FitSpec, x, w_norm) -> float:
    return float(np.sum(w_norm * ev.sse.sum(0)) + prior_loss(spec, np.asarray(x, float)))


def uncertainty(prob: FitProblem, batch: LogBatch, x, ev: LogEval, spec: FitSpec, w_norm):
    """(sigma (P,), correlation (P, P), residual sigma per channel, the keys whose Jacobian is
    0 on every valid sample) at x (module docstring)."""
    jac = prob.jacobian(np.tile(np.asarray(x, float), (len(batch.logs), 1)), batch.params)
    live = batch.grid.mask[..., None] * np.nan_to_num(jac)
    inert = [k for i, k in enumerate(spec.keys) if not np.any(live[..., i])]
    A, _g, B, s_c = _normal_equations(spec, jac, ev, batch.grid.mask, w_norm, np.asarray(x, float))
    try:
        Ainv = np.linalg.inv(A)
        cov = Ainv @ B @ Ainv
    except np.linalg.LinAlgError:
        cov = np.full(A.shape, np.nan)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sigma, sigma)
    return sigma, corr, s_c, inert
