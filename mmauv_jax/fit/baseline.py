"""The field's method, fitted on the training logs and evaluated on every log: the baseline a
dynamic fit must beat.

* Pitch: a static linear regression, pitch_deg = c0 + c1 battery_x_cm + c2 vbd_cc, least squares
  over the training logs' samples (Seaglider's basestation regresses the pitch on the battery
  position the same way: $C_PITCH, $PITCH_GAIN).
* Vertical speed: Eriksen et al. (2001)'s steady flight model (`model.glider.flight_model_solve`)
  fed the LOGGED pitch and buoyancy, net weight -g rho 1e-6 vbd_cc (neutral at vbd_cc = 0, the
  preset's convention), with hd_a, hd_b, hd_c regressed (Levenberg-Marquardt in log space) on the
  training logs' steady segments: at least `STEADY_S` since the last battery or VBD change,
  deeper than `STEADY_DEPTH_M`, pitch rate below `STEADY_RATE_DEG_S`.
* Depth: the flight model's vertical speed integrated from the log's first depth.

It needs the glider's inputs (battery_x_cm, vbd_cc): for another vehicle it is None, and the
summary says why. Samples where the flight model has no solution (nose up while heavy, ...) are
left out of its errors (counted).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mmauv_jax.config.loading import Config
from mmauv_jax.fit.logs import Log
from mmauv_jax.fit.spec import FitSpec

STEADY_S = 60.0  # s since the last battery / VBD move
STEADY_DEPTH_M = 5.0
STEADY_RATE_DEG_S = 0.05
MOVE_CM, MOVE_CC = 0.02, 1.0  # a change larger than this is a move
HD_KEYS = ("vehicle.hd_a", "vehicle.hd_b", "vehicle.hd_c")


def _in_window(lg: Log, spec: FitSpec) -> np.ndarray:
    t0, t1 = spec.window_of(lg.path) if lg.path is not None else spec.window
    return (lg.t >= t0) & (lg.t <= t1)


def steady_mask(lg: Log) -> np.ndarray:
    """Samples of steady flight (module docstring)."""
    t = lg.t
    moved = np.zeros(len(t), bool)
    for name, tol in (("battery_x_cm", MOVE_CM), ("vbd_cc", MOVE_CC)):
        v = lg.inputs[name]
        moved[1:] |= np.abs(np.diff(v)) > tol
    last = np.maximum.accumulate(np.where(moved, t, -np.inf))
    since = t - last
    pitch = lg.channels["pitch_deg"]
    rate = np.abs(np.gradient(pitch, t))
    depth = lg.channels.get("depth_m", np.full(len(t), np.inf))
    zdot = lg.channels.get("zdot", np.full(len(t), np.nan))
    return (since >= STEADY_S) & (depth > STEADY_DEPTH_M) & (rate < STEADY_RATE_DEG_S) \
        & np.isfinite(pitch) & np.isfinite(zdot)


def flight_model_zdot(pitch_deg, vbd_cc, values, hd) -> np.ndarray:
    """The steady flight model's vertical speed (m/s, down) at each logged pitch and VBD volume;
    NaN where it has no solution."""
    from mmauv_jax.model import glider

    g, rho, length = values["environment.g"], values["environment.rho_w"], values["vehicle.length"]
    out = np.full(len(pitch_deg), np.nan)
    for i, (th, v) in enumerate(zip(pitch_deg, vbd_cc)):
        w_net = -rho * g * v * 1e-6
        if not (np.isfinite(th) and np.isfinite(w_net)) or w_net == 0 or th == 0:
            continue
        try:
            U, _alpha, gamma = glider.flight_model_solve(w_net, th, rho, length, *hd, tol=1e-10)
        except (ValueError, TypeError, ZeroDivisionError, OverflowError):  # no steady glide there
            continue
        out[i] = U * math.sin(math.radians(gamma))  # gamma > 0 below the horizontal: down
    return out


def _regress_hd(logs, masks, values, start, iterations=30):
    """hd_a, hd_b, hd_c minimising the steady samples' squared vertical-speed error (LM in log)."""
    pitch = np.concatenate([lg.channels["pitch_deg"][m] for lg, m in zip(logs, masks)])
    vbd = np.concatenate([lg.inputs["vbd_cc"][m] for lg, m in zip(logs, masks)])
    w_log = np.concatenate([lg.channels["zdot"][m] for lg, m in zip(logs, masks)])
    if len(w_log) < 4:
        return np.asarray(start, float), 0

    def resid(logp):
        # a sample without a steady solution counts as predicting 0 (not as no error: else the
        # regression drifts to coefficients that solve nothing)
        r = flight_model_zdot(pitch, vbd, values, np.exp(logp)) - w_log
        return np.where(np.isfinite(r), r, -w_log)

    p = np.log(np.asarray(start, float))
    # within a decade of the start: hd_a and hd_c are nearly degenerate when the flight model is
    # fed the logged pitch (the glide angle ~ the pitch), and drifted to 1e3 and 1e-11 unbounded
    lo, hi = p - math.log(10.0), p + math.log(10.0)
    lam, r = 1e-2, resid(p)
    for _ in range(iterations):
        J = np.stack([(resid(p + h) - r) / 1e-6 for h in np.eye(3) * 1e-6], axis=1)
        A, grad = J.T @ J, J.T @ r
        step = np.clip(p - np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), grad), lo, hi) - p
        r_new = resid(p + step)
        if r_new @ r_new < r @ r:
            p, r, lam = p + step, r_new, lam / 3
            if np.linalg.norm(step) < 1e-8:
                break
        else:
            lam *= 4
    return np.exp(p), len(w_log)


def _rms(a, b) -> float:
    d = a - b
    ok = np.isfinite(d)
    return float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() else math.nan


def _on_grid(pred, lg: Log, grid) -> np.ndarray:
    """A prediction at the log's times on the grid's times (NaN where it has none)."""
    ok = np.isfinite(pred)
    return np.interp(grid.t, lg.t[ok], pred[ok]) if ok.sum() >= 2 else np.full(len(grid.t), np.nan)


def _grid_rms(pred, lg: Log, grid, i: int, channel: str) -> float:
    """rms of the prediction (at the log's times) against the log on the fit's comparison grid
    (the same samples and mask as the fitted model's errors)."""
    from mmauv_jax.fit.spec import CHANNELS

    c = list(CHANNELS).index(channel)
    ok = np.isfinite(pred)
    if ok.sum() < 2:
        return math.nan
    p = np.interp(grid.t, lg.t[ok], pred[ok])
    m = grid.mask[i, c] > 0
    return float(np.sqrt(np.mean((p[m] - grid.target[i, c][m]) ** 2))) if m.any() else math.nan


def run_baseline(cfg: Config, train: Sequence[Log], held: Sequence[Log], spec: FitSpec,
                 grids: dict | None = None) -> dict:
    """{"model": {pitch regression coefficients, hd_a/b/c, samples, or "skipped": reason},
    "train"|"held_out": {LOG: {rms_pitch_deg, rms_depth_m, rms_zdot}}}. With `grids`
    ({"train"|"held_out": fit.logs.Grid}), the errors are on the fit's comparison grid, else on
    the log's own samples within its window; with grids, "grid": {LOG: {channel: (N,)}} holds the
    predictions on the grid (not for summary.json)."""
    need = ("battery_x_cm", "vbd_cc")
    if cfg.options().preset.value != "seaglider" or not train or not all(
            all(k in lg.inputs for k in need) for lg in list(train) + list(held)):
        return {"model": {"skipped": "the field's baseline is a glider's (a Seaglider with "
                                     "battery_x_cm and vbd_cc histories)"}, "train": {}, "held_out": {}}
    values = cfg.resolved()
    wins = [_in_window(lg, spec) for lg in train]
    X = np.concatenate([np.stack([np.ones(w.sum()), lg.inputs["battery_x_cm"][w],
                                  lg.inputs["vbd_cc"][w]], 1) for lg, w in zip(train, wins)])
    y = np.concatenate([lg.channels["pitch_deg"][w] for lg, w in zip(train, wins)])
    ok = np.isfinite(y) & np.all(np.isfinite(X), axis=1)
    coef, *_ = np.linalg.lstsq(X[ok], y[ok], rcond=None)
    steady = [steady_mask(lg) & w for lg, w in zip(train, wins)]
    start = [float(values[k]) for k in HD_KEYS]
    hd, n_steady = _regress_hd(train, steady, values, start)
    model = {"pitch_coef": {"c0_deg": float(coef[0]), "c1_deg_per_cm": float(coef[1]),
                            "c2_deg_per_cc": float(coef[2])},
             "hd": dict(zip(HD_KEYS, map(float, hd))), "steady_samples": int(n_steady)}
    out = {"model": model, "train": {}, "held_out": {}}
    for part, logs in (("train", list(train)), ("held_out", list(held))):
        for lg in logs:
            w = _in_window(lg, spec)
            pitch_hat = coef[0] + coef[1] * lg.inputs["battery_x_cm"] + coef[2] * lg.inputs["vbd_cc"]
            zdot_hat = flight_model_zdot(lg.channels["pitch_deg"], lg.inputs["vbd_cc"], values, hd)
            # depth: the model's vertical speed integrated (trapezoid) from the first depth,
            # holding the last solution where there is none
            zd = zdot_hat.copy()
            good = np.isfinite(zd)
            if good.any():
                idx = np.where(good, np.arange(len(zd)), 0)
                zd = zd[np.maximum.accumulate(idx)] if good[0] else np.where(good, zd, 0.0)
            depth0 = lg.channels.get("depth_m", np.zeros(len(lg.t)))[0]
            depth_hat = depth0 + np.concatenate([[0.0], np.cumsum(0.5 * (zd[1:] + zd[:-1])
                                                                  * np.diff(lg.t))])
            grid = (grids or {}).get(part)
            if grid is not None:
                i = logs.index(lg)
                out.setdefault("grid", {})[lg.name] = {  # the predictions on the fit's grid
                    c: _on_grid(pred, lg, grid) for c, pred in
                    (("pitch_deg", pitch_hat), ("depth_m", depth_hat), ("zdot", zdot_hat))}
                entry = {"rms_pitch_deg": _grid_rms(pitch_hat, lg, grid, i, "pitch_deg"),
                         "rms_depth_m": _grid_rms(depth_hat, lg, grid, i, "depth_m"),
                         "rms_zdot": _grid_rms(zdot_hat, lg, grid, i, "zdot")}
            else:
                entry = {"rms_pitch_deg": _rms(pitch_hat[w], lg.channels["pitch_deg"][w]),
                         "rms_depth_m": _rms(depth_hat[w], lg.channels.get("depth_m", np.nan * lg.t)[w]),
                         "rms_zdot": _rms(zdot_hat[w], lg.channels.get("zdot", np.nan * lg.t)[w])}
            entry["zdot_unsolved"] = int(np.sum(~np.isfinite(zdot_hat[w])))
            out[part][lg.name] = entry
    return out
