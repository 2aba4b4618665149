"""Which logs share a fitted value: the free parameters ("slots") of a fit.

A `[fit.params]` entry with `per = "all"` (the default) is ONE value shared by every log; with
`per = "glider"` one value per vehicle (`fit.logs.vehicle_id`: a Seaglider dive's $ID); with
`per = "log"` one value per training log. Slot f is parameter `param[f]` of group `group[f]`
(None: shared). A grouped slot starts at its group's own value (the first training log of the
group whose metadata sets the key, e.g. a Seaglider's $HD_A or its CG height from $PITCH_GAIN),
else at the parameter's start; `init` given in the config starts every group there.

A held-out log uses its group's fitted value; a group no training log has (a glider the fit
never saw, every held-out log of a `per = "log"` key) keeps the log's own value, else the
parameter's start: its offsets cannot be known from other vehicles' logs.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from mmauv_jax.config.errors import ConfigError
from mmauv_jax.fit.logs import Log
from mmauv_jax.fit.spec import FitSpec


@dataclasses.dataclass(frozen=True)
class Layout:
    param: np.ndarray  # (F,) index into spec.params
    group: tuple  # (F,) group name of the slot; None: shared by all logs
    start: np.ndarray  # (F,)
    prior: np.ndarray  # (F,)
    weight: np.ndarray  # (F,) prior weight (0: none)
    train_idx: np.ndarray  # (L, P) slot of each training log's parameter
    held_idx: np.ndarray  # (H, P) slot, -1 where the log's group was not fitted
    held_own: np.ndarray  # (H, P) the value used where held_idx is -1
    names: tuple  # (F,) "KEY" (shared) or "KEY@GROUP"

    @property
    def n_free(self) -> int:
        return len(self.param)

    def train_values(self, x) -> np.ndarray:
        """(L, P) parameter values of the training logs from the slot values x (F,)."""
        return np.asarray(x, float)[self.train_idx]

    def held_values(self, x) -> np.ndarray:
        """(H, P) values of the held-out logs: their group's slot, else their own value."""
        x = np.asarray(x, float)
        return np.where(self.held_idx >= 0, x[np.maximum(self.held_idx, 0)], self.held_own)

    def free_jacobian(self, jac) -> np.ndarray:
        """d/d slots (L, C, N, F) of a per-row Jacobian d/d values (L, C, N, P) of training logs."""
        out = np.zeros(jac.shape[:-1] + (self.n_free,))
        for r in range(jac.shape[0]):
            for p in range(jac.shape[-1]):
                out[r, ..., self.train_idx[r, p]] += jac[r, ..., p]
        return out

    def free_gradient(self, g, rows_ok) -> np.ndarray:
        """sum over the rows (L, P) of a per-row gradient onto the slots (F,), rows with
        rows_ok False left out."""
        out = np.zeros(self.n_free)
        for r in np.flatnonzero(rows_ok):
            np.add.at(out, self.train_idx[r], g[r])
        return out

    def slots_of(self, p: int) -> list[int]:
        return [f for f in range(self.n_free) if self.param[f] == p]


def group_of(param, lg: Log):
    """The group of log `lg` for a parameter (`fit.spec.FitParam`): None when shared."""
    if param.per == "glider":
        return lg.vehicle
    if param.per == "log":
        return lg.name
    return None


def check_groups(spec: FitSpec, logs: Sequence[Log]) -> None:
    """A per-glider parameter needs every log's vehicle: ConfigError naming the first without."""
    for p in spec.params:
        if p.per != "glider":
            continue
        for lg in logs:
            if lg.vehicle is None:
                raise ConfigError(f"fit.params.{p.key}: per = 'glider', but log {lg.name!r} does not "
                                  "say which vehicle logged it (no vehicle_id in its metadata, not "
                                  "a Seaglider dive): use per = 'log' or 'all'")


def _inside(g, v: float) -> float:
    """v moved 0.1 % of the bounds inside them (the transforms map R onto the open interval)."""
    u = (g.to_unbounded(min(max(v, g.lo + 1e-3 * (g.hi - g.lo)), g.hi - 1e-3 * (g.hi - g.lo))))
    return float(g.to_gain(u))


def build_layout(spec: FitSpec, train: Sequence[Log], held: Sequence[Log] = ()) -> Layout:
    """The slots of `spec` on these logs; ConfigError (before any compute) when a group's own
    start lies outside the parameter's bounds, naming the key and the log."""
    check_groups(spec, list(train) + list(held))
    param, group, start, prior, weight, names = [], [], [], [], [], []
    index: dict[tuple, int] = {}
    train_idx = np.zeros((len(train), len(spec.params)), int)
    for p_i, p in enumerate(spec.params):
        g = p.bounds
        for r, lg in enumerate(train):
            key = (p_i, group_of(p, lg))
            if key not in index:
                s = g.init
                if key[1] is not None and not p.explicit_init and p.key in lg.own:
                    s = lg.own[p.key]
                    if not g.lo <= s <= g.hi:
                        raise ConfigError(f"fit.params.{p.key}: the start of {key[1]!r} is its log's "
                                          f"own value {s:g} (log {lg.name!r}), outside the bounds "
                                          f"[lo, hi] = [{g.lo:g}, {g.hi:g}]; widen them or give init")
                    s = _inside(g, s)
                index[key] = len(param)
                param.append(p_i)
                group.append(key[1])
                start.append(s)
                prior.append(p.prior if (p.explicit_prior or key[1] is None) else s)
                weight.append(p.weight)
                names.append(p.key if key[1] is None else f"{p.key}@{key[1]}")
            train_idx[r, p_i] = index[key]
    held_idx = np.full((len(held), len(spec.params)), -1, int)
    held_own = np.zeros((len(held), len(spec.params)))
    for r, lg in enumerate(held):
        for p_i, p in enumerate(spec.params):
            held_idx[r, p_i] = index.get((p_i, group_of(p, lg)), -1)
            held_own[r, p_i] = p.bounds.init if p.explicit_init else lg.own.get(p.key, p.bounds.init)
    return Layout(np.asarray(param, int), tuple(group), np.asarray(start, float),
                  np.asarray(prior, float), np.asarray(weight, float), train_idx, held_idx,
                  held_own, tuple(names))
