"""The design loss of one run, and the compiled batch of runs (design points x scenarios).

One run is the tuning loss rollout (`tune.objective.rollout_terms`) with four more integrands
(times dt, while the run is alive):

* ``sat_hard``   time with |delta| >= 0.95 delta_max plus time with |r_x| >= 0.95 r_max plus
                 time with |tau_p,x| >= 0.95 mma_force_max (s): the hard count of the smooth
                 `saturation` term and `sat_force` (the constraint's check)
* ``sat_force``  the motor-force margin: max(0, (|tau_p,x| / mma_force_max - 0.8) / 0.2)^2
                 (s; 1 at the limit, 0 below 80 % of it): a smooth count of the motor's
                 saturation that starts before the limit, so the gradient sees a motor that is
                 about to saturate (a cliff in the exact objective: the loop fails past it)
* ``fs_excess``  1[t >= failure.stuck_from_s] max(0, |e_z| - e_z_train)^2 (m^2 s): the
                 failsafe's smooth stand-in, e_z_train = margin x e_z_max (0 for mission runs,
                 which never stick)
* ``fs_hard``    1[t >= failure.stuck_from_s] 1[|e_z| > e_z_max] (s): the failsafe's hard check
* ``power``      dive-plane drag power + MMA power (W s, = dp_drag + mma_work; the energy cost)

The loss of a run r of design point p (cost weight w_p), with a_r = 1 / (number of runs of its
kind):

    mission run:  a_r [sum_i w_i T_i / s_i + P_sat + P_F + P_div + w_p c_E (T_dp + T_mma) / t_end]
    failsafe run: a_r [W_fs fs_excess / (e_z_train^2 (t_end - t_stuck)) + P_div]

with P_sat = W_sat max(0, T_sat / t_end - f_max)^2 / f_max^2 (T_sat the smooth `saturation`
term plus `sat_force`), P_F = W_F sat_force / t_end (the motor's margin, W_F =
`design.constraints.force_margin`), P_div = W_div sum_i w_i x (lost fraction of the horizon) (the tuning's divergence charge
with the weight of `design.constraints.divergence`). A design point's objective is the sum over
its runs plus w_p times the analytic hardware cost (design.cost).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.options import Options
from mmauv_jax.design.coords import Coords
from mmauv_jax.sim import rollout
from mmauv_jax.sim.batch import device_mesh, pad_batch
from mmauv_jax.tune.objective import N_TERMS, apply_gains, rollout_terms, step_terms
from mmauv_jax.xla.setup import check_dtype

EXTRA = ("sat_hard", "fs_excess", "fs_hard", "power", "sat_force")
N_ALL = N_TERMS + len(EXTRA)
I_SAT, I_DP, I_MMA = 4, 2, 3  # indices of tune.spec.TERMS used here
I_SAT_HARD, I_FS_EXCESS, I_FS_HARD, I_POWER, I_SAT_FORCE = range(N_TERMS, N_ALL)


def design_step_terms(carry: rollout.Carry, obs, params, consts: rollout.Consts, opts: Options,
                      e_z_max: float, e_z_train: float):
    """The five tuning integrands of `step_terms` and the four of EXTRA, times dt."""
    base = step_terms(carry, obs, params, consts, opts)
    z = obs.x.z
    live = (~carry.diverged).astype(z.dtype) * opts.dt
    k, c = consts.gains, consts.plant
    f_max = params.vehicle.mma_force_max
    f_ratio = jnp.where(jnp.isfinite(f_max), jnp.abs(obs.u.tau_p[0]) / jnp.where(
        jnp.isfinite(f_max), f_max, 1.0), 0.0)
    hard = ((jnp.abs(obs.u.delta) >= 0.95 * k.delta_max).astype(z.dtype)
            + (jnp.abs(obs.x.r_px) >= 0.95 * c.r_max).astype(z.dtype)
            + (f_ratio >= 0.95).astype(z.dtype))
    soft_force = jnp.square(jnp.maximum(f_ratio - 0.8, 0.0) / 0.2)
    after = (obs.t >= params.failure.stuck_from_s).astype(z.dtype)
    ez = jnp.abs(obs.out.e_z)
    exc = jnp.maximum(ez - e_z_train, 0.0)
    return base + (live * hard, live * after * exc * exc,
                   live * after * (ez > e_z_max).astype(z.dtype), base[I_DP] + base[I_MMA],
                   live * soft_force)


class Weights(NamedTuple):
    """The static weights of the loss (numbers, not traced)."""
    divergence: float
    saturation_max: float
    saturation_weight: float
    failsafe_weight: float
    e_z_max: float  # m, the hard check
    energy_coef: float
    e_z_train: float  # m, where the smooth stand-in starts (margin x e_z_max)
    force_margin: float  # weight of the motor-force margin term


def run_loss(terms, diverged, t_div, params, is_fs, coef, w, term_w, scales, lw: Weights,
             t_end: float):
    """The loss of one run from its terms (N_ALL,) (the module docstring's formula)."""
    lost = jnp.where(diverged, 1.0 - t_div / t_end, 0.0)
    p_div = lw.divergence * jnp.sum(term_w) * lost
    frac = (terms[I_SAT] + terms[I_SAT_FORCE]) / t_end
    p_sat = lw.saturation_weight * jnp.maximum(frac - lw.saturation_max, 0.0) ** 2 \
        / lw.saturation_max ** 2
    p_force = lw.force_margin * terms[I_SAT_FORCE] / t_end
    mission = (jnp.sum(term_w * terms[:N_TERMS] / scales) + p_sat + p_force + p_div
               + w * lw.energy_coef * terms[I_POWER] / t_end)
    window = jnp.maximum(t_end - params.failure.stuck_from_s, 1e-9)
    fs = lw.failsafe_weight * terms[I_FS_EXCESS] / (lw.e_z_train ** 2 * window) + p_div
    return coef * jnp.where(is_fs > 0.5, fs, mission)


class DesignProblem:
    """Compiled batches of design runs (one leading axis of runs: points x scenarios, flattened).

    * `evaluate(values (R, D), params_r, is_fs (R,), coef (R,), w (R,), term_w (5,), scales (5,))`
      -> (L (R,), terms (R, N_ALL), diverged (R,), lost fraction of the horizon (R,)) at design
      values, no gradient;
    * `value_and_grad(y (R, D), ...)` -> (L, terms, diverged, lost, dL/dy (R, D)) at optimiser
      coordinates y (`coords`, a design.coords.Coords of `spec.params`), reverse mode through
      the checkpointed scan (or forward mode, `jacfwd`): the program differentiates at the values x(y) along
      dx/dy (the transforms act per key, so dL/dy_i = dL/dx_i dx_i/dy_i).

    With `shared`, `evaluate` runs the gradient's program too (tangents along 0, discarded):
    one compile instead of two, each evaluated run costing about (1 + D) runs in forward mode
    (worth it when the evaluations are few, `front.SHARED_EVAL_MAX`).
    """

    def __init__(self, opts: Options, params_spec, lw: Weights, tie_lookahead: bool,
                 segment_steps: int, devices: int = 1, mode: str = "reverse",
                 shared: bool = False):
        if mode not in ("reverse", "forward"):
            raise ValueError(f"gradient mode {mode!r}: allowed 'reverse', 'forward'")
        check_dtype(opts)
        self.opts, self.gains, self.lw, self.mode = opts, tuple(params_spec), lw, mode
        self.keys = tuple(g.key for g in self.gains)
        self.tie, self.segment_steps = tie_lookahead, segment_steps
        self.devices = max(1, int(devices))
        self.shared = bool(shared)
        self._eval = self._compile(self._eval_one, 5)
        self._vg = self._compile(self._vg_one, 6)

    def _loss(self, values, params, is_fs, coef, w, term_w, scales):
        p = apply_gains(params, self.keys, values, self.tie)
        fn = functools.partial(design_step_terms, e_z_max=self.lw.e_z_max,
                               e_z_train=self.lw.e_z_train)
        terms, div, t_div = rollout_terms(p, self.opts, self.segment_steps, fn, N_ALL)
        j = run_loss(terms, div, t_div, p, is_fs, coef, w, term_w, scales, self.lw,
                     self.opts.t_end)
        return j, (terms, div, jnp.where(div, 1.0 - t_div / self.opts.t_end, 0.0))

    def _eval_one(self, values, params, is_fs, coef, w, term_w, scales):
        j, (terms, div, lost) = self._loss(values, params, is_fs, coef, w, term_w, scales)
        return j, terms, div, lost

    def _vg_one(self, values, dxdy, params, is_fs, coef, w, term_w, scales):
        def f(e):  # the loss along the coordinates' directions, at e = 0 the values themselves
            j, aux = self._loss(values + dxdy * e, params, is_fs, coef, w, term_w, scales)
            return j, (j, aux)

        e0 = jnp.zeros_like(values)
        if self.mode == "forward":
            g, (j, (terms, div, lost)) = jax.jacfwd(f, has_aux=True)(e0)
        else:
            g, (j, (terms, div, lost)) = jax.grad(f, has_aux=True)(e0)
        return j, terms, div, lost, g

    def _compile(self, fn, n_rows: int):
        """`fn` vmapped over its first `n_rows` arguments (the rest: term_w, scales)."""
        batched = jax.vmap(fn, in_axes=(0,) * n_rows + (None, None))
        if self.devices <= 1:
            return jax.jit(batched)
        from jax.sharding import NamedSharding, PartitionSpec

        mesh = device_mesh(self.devices, "design.devices")
        rep, shard = NamedSharding(mesh, PartitionSpec()), NamedSharding(mesh, PartitionSpec("runs"))
        return jax.jit(batched, in_shardings=(shard,) * n_rows + (rep, rep), out_shardings=shard)

    def _call(self, fn, xs, params_r, is_fs, coef, w, term_w, scales, chunk):
        """`fn(*xs, params, is_fs, coef, w, term_w, scales)` over the rows in chunks of `chunk`
        rows (padded: one compile per chunk size)."""
        n = len(is_fs)
        chunk = -(-max(1, int(chunk)) // self.devices) * self.devices
        lead = [np.asarray(a, float) for a in xs]
        rows = [np.asarray(a, float) for a in (is_fs, coef, w)]
        outs = []
        for a in range(0, n, chunk):
            sl = slice(a, min(a + chunk, n))
            p, s = pad_batch(jax.tree_util.tree_map(lambda v: v[sl], params_r), chunk)
            first = [jnp.asarray(_pad_rows(r[sl], chunk)) for r in lead]
            args = [jnp.asarray(_pad_rows(r[sl], chunk)) for r in rows]
            out = fn(*first, p, *args, jnp.asarray(term_w), jnp.asarray(scales))
            outs.append([np.asarray(o)[:s] for o in out])
        return tuple(np.concatenate(parts) for parts in zip(*outs))

    def evaluate(self, values, params_r, is_fs, coef, w, term_w, scales, chunk=4096):
        if self.shared:
            zero = np.zeros_like(np.asarray(values, float))
            return self._call(self._vg, (values, zero), params_r, is_fs, coef, w, term_w, scales,
                              chunk)[:4]
        return self._call(self._eval, (values,), params_r, is_fs, coef, w, term_w, scales, chunk)

    def value_and_grad(self, y, params_r, is_fs, coef, w, term_w, scales, chunk=4096, *,
                       coords: Coords):
        x, dxdy = coords.values_and_slopes(y)
        return self._call(self._vg, (x, dxdy), params_r, is_fs, coef, w, term_w, scales, chunk)


def _pad_rows(a: np.ndarray, size: int) -> np.ndarray:
    n = a.shape[0]
    return a if n == size else np.concatenate([a, np.repeat(a[-1:], size - n, axis=0)])


@functools.lru_cache(maxsize=8)
def get_problem(opts: Options, params_spec: tuple, lw: Weights, tie_lookahead: bool,
                segment_steps: int, devices: int = 1, mode: str = "reverse",
                shared: bool = False) -> DesignProblem:
    """A cached `DesignProblem` (one compile per distinct static setup within a process)."""
    return DesignProblem(opts, params_spec, lw, tie_lookahead, segment_steps, devices, mode,
                         shared)
