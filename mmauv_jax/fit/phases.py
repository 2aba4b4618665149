"""Where a fit gains: the errors of the start values, the fitted model and the baseline split by
the phase of the flight, on the fit's comparison grid (a glider's logs: battery and VBD inputs).

Each grid sample of a log falls in one phase, the first that applies:
* "surface": shallower than SURFACE_M (the dive's start and the climb's end);
* "apogee": within APOGEE_S of the log's deepest sample (the VBD pump and the pitch-up);
* "after a battery move": within MOVE_S after the battery moved by more than MOVE_CM;
* "steady": the rest (the glide legs).
"""
from __future__ import annotations

import math

import numpy as np

from mmauv_jax.fit.spec import CHANNELS

SURFACE_M = 20.0
APOGEE_S = 300.0
MOVE_S = 120.0
MOVE_CM = 0.1
PHASES = ("steady", "after a battery move", "apogee", "surface")
COMPARED = ("pitch_deg", "zdot")


def phase_of_samples(lg, grid_t) -> np.ndarray:
    """(N,) phase index (into PHASES) of each grid sample of log `lg`; -1 without the inputs."""
    if "battery_x_cm" not in lg.inputs or "depth_m" not in lg.channels:
        return np.full(len(grid_t), -1)
    depth = np.interp(grid_t, lg.t, np.nan_to_num(lg.channels["depth_m"], nan=0.0))
    t_deep = lg.t[int(np.nanargmax(lg.channels["depth_m"]))]
    bx = lg.inputs["battery_x_cm"]
    moves = lg.t[1:][np.abs(np.diff(bx)) > MOVE_CM]
    since = np.full(len(grid_t), np.inf)
    for tm in moves:
        d = grid_t - tm
        since = np.where((d >= 0) & (d < since), d, since)
    phase = np.zeros(len(grid_t), int)
    phase[since <= MOVE_S] = 1
    phase[np.abs(grid_t - t_deep) <= APOGEE_S] = 2
    phase[depth < SURFACE_M] = 3
    return phase


def phase_errors(result, part: str, baseline: dict | None, only=None) -> dict:
    """{phase: {"samples": n, CHANNEL: {"before", "after", "baseline"} rms}} pooled over the logs
    of `part` ("held_out" or "train") of a FitResult (`only`: those log names); the baseline's
    predictions come from `fit.baseline.run_baseline(..., grids)["grid"]`."""
    d = getattr(result, part)
    if not d.get("logs") or "before" not in d:
        return {}
    grid = d["grid"]
    chan = list(CHANNELS)
    sums: dict = {ph: {c: {"before": 0.0, "after": 0.0, "baseline": 0.0, "n": 0, "nb": 0}
                       for c in COMPARED} for ph in PHASES}
    logs = {lg.name: lg for lg in result.logs[part]} if hasattr(result, "logs") else {}
    for i, name in enumerate(d["logs"]):
        lg = logs.get(name)
        if lg is None or (only is not None and name not in only):
            continue
        phase = phase_of_samples(lg, grid.t)
        for c in COMPARED:
            k = chan.index(c)
            m = grid.mask[i, k] > 0
            pred = ((baseline or {}).get("grid", {}).get(name) or {}).get(c)
            for p_i, ph in enumerate(PHASES):
                sel = m & (phase == p_i)
                if not sel.any():
                    continue
                acc = sums[ph][c]
                acc["before"] += float(np.sum(d["before"].resid[i, k][sel] ** 2))
                acc["after"] += float(np.sum(d["after"].resid[i, k][sel] ** 2))
                acc["n"] += int(sel.sum())
                if pred is not None:
                    r = pred[sel] - grid.target[i, k][sel]
                    r = r[np.isfinite(r)]
                    acc["baseline"] += float(np.sum(r ** 2))
                    acc["nb"] += len(r)
    out = {}
    for ph in PHASES:
        n = sums[ph][COMPARED[0]]["n"]
        if n == 0:
            continue
        out[ph] = {"samples": n}
        for c in COMPARED:
            a = sums[ph][c]
            rms = lambda s, k: math.sqrt(s / k) if k else math.nan  # noqa: E731
            out[ph][c] = {"before": rms(a["before"], a["n"]), "after": rms(a["after"], a["n"]),
                          "baseline": rms(a["baseline"], a["nb"])}
    return out
