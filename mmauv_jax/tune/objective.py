"""The tuning objective: a loss rollout that keeps its running loss in the scan carry.

One run is the same closed loop as `rollout.simulate` (it calls `rollout.prepare`,
`rollout.initial_carry` and `rollout.step`), but instead of traces and metrics it accumulates
the objective terms of `tune.spec.TERMS` over every step t_k, k = 0 .. n-1 (while the run is
alive, like the rollout metrics):

* ``ise``        sum e_z^2 dt, e_z = z_d - z (the same number as the metric `ise_e_z`), m^2 s
* ``overshoot``  sum max(0, s (z - z_ref))^2 dt with s = sign of the last depth step of the
                 baseline manoeuvre (before the dive: sign(0 - z0), so 0 from the surface;
                 during the dive sign(z_step); during the rise sign(-z_step)), m^2 s
* ``dp_drag``    dive-plane drag ENERGY, sum F_dp,drag U_r dt with F_dp,drag = q_dp delta^2, J
* ``mma_work``   sum |tau_p . v_bp| dt with a smooth abs sqrt(P^2 + eps^2) - eps, eps = 1e-4 W, J
* ``saturation`` sum [sig((|delta|/delta_max - 0.95)/0.01) + sig((|r_x|/r_max - 0.95)/0.01)] dt:
                 a smooth count of the time an actuator is within 5 % of its limit, s
The terms are the same function in the tuning (smooth) and the exact model; only the model
(`Options.smooth`) changes.

Memory: the loop is `sim.checkpointed.rollout_sums`: reverse mode stores one carry per
`jax.checkpoint`-ed segment (`tune.segment_steps`, default chosen from the horizon) and
recomputes one segment at a time (DESIGN.md "Gradients with checkpointed segments"; memory and
time in benchmarks/RESULTS.md).

The terms are computed from the step's own pre-step Observation (measurement, controls and
controller outputs, under the step's current): nothing is evaluated twice. The loss forward pass
costs about what `simulate` does, since it skips the traces (benchmarks/RESULTS.md, "Tuning").

A diverged run (rollout.step freezes its state) stops accumulating terms; so that divergence is
never rewarded it pays DIVERGENCE_PENALTY x sum(weights) x (lost fraction of the horizon).
"""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.options import Options, Reference, unknown
from mmauv_jax.config.params import Params
from mmauv_jax.sim import checkpointed, rollout
from mmauv_jax.sim.batch import device_mesh, pad_batch
from mmauv_jax.sim.trace import Observation
from mmauv_jax.xla.setup import check_dtype

N_TERMS = 5  # order of tune.spec.TERMS
DIVERGENCE_PENALTY = 10.0  # per full horizon lost, times the sum of the weights
_MMA_EPS = 1e-4  # W, smooth abs of the MMA power
_ABS_EPS = 1e-9
_SAT_LEVEL, _SAT_WIDTH = 0.95, 0.01


def _sabs(x, eps):
    return jnp.sqrt(x * x + eps * eps) - eps


def _safe_sqrt(x, tiny=1e-12):
    ok = x > tiny
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def step_terms(carry: rollout.Carry, obs: Observation, params: Params, consts: rollout.Consts,
               opts: Options):
    """The five objective integrands at t_k, times dt (a tuple of scalars), from the
    Observation that `rollout.step` returned for `carry` (the carry before that step)."""
    c, k = consts.plant, consts.gains
    sp = params.scenario
    dt = opts.dt
    t, x, m, u, out = obs.t, obs.x, obs.m, obs.u, obs.out
    z, r_x = x.z, x.r_px
    live = (~carry.diverged).astype(z.dtype) * dt

    ise = out.e_z * out.e_z
    if opts.reference == Reference.DEPTH_STEPS:
        prev = jnp.where(t < sp.t_dive, sp.z0, jnp.where(t < sp.t_rise, 0.0 * sp.z_step, sp.z_step))
        s = jnp.sign(out.z_ref - prev)
        over = jnp.maximum(s * (z - out.z_ref), 0.0)
        overshoot = over * over
    elif opts.reference in (Reference.PITCH_SINE, Reference.PITCH_CONST):
        overshoot = 0.0 * z
    else:
        raise unknown("scenario.reference", opts.reference)
    dp_drag = out.q_dp * u.delta * u.delta * _safe_sqrt(m.flow.U2)
    v = m.vel.v_bp
    power = u.tau_p[0] * v[0] + u.tau_p[1] * v[1] + u.tau_p[2] * v[2]
    mma_work = _sabs(power, _MMA_EPS)
    sat = jax.nn.sigmoid((_sabs(u.delta, _ABS_EPS) / k.delta_max - _SAT_LEVEL) / _SAT_WIDTH)
    sat = sat + jax.nn.sigmoid((_sabs(r_x, _ABS_EPS) / c.r_max - _SAT_LEVEL) / _SAT_WIDTH)
    return tuple(live * v_ for v_ in (ise, overshoot, dp_drag, mma_work, sat))


def rollout_terms(params: Params, opts: Options, segment_steps: int | None = None,
                  terms_fn=step_terms, n_terms: int = N_TERMS):
    """Objective terms of ONE run over the horizon (`checkpointed.rollout_sums`, segments of
    `segment_steps`, default chosen from the horizon by `checkpointed.segment_plan`).

    `terms_fn(carry, obs, params, consts, opts)` gives the `n_terms` integrands of a step
    (default: `step_terms`, the five of tune.spec.TERMS). Returns (terms (n_terms,), diverged,
    t_diverged). Differentiable w.r.t. every leaf of `params`.
    """
    zero = jnp.zeros((), opts.jnp_dtype)
    integrand = lambda cr, obs, p, consts: terms_fn(cr, obs, p, consts, opts)  # noqa: E731
    plan = checkpointed.segment_plan(opts.n_steps, segment_steps)
    terms, carry = checkpointed.rollout_sums(params, opts, integrand, (zero,) * n_terms, plan)
    return jnp.stack(terms), carry.diverged, carry.t_diverged


def apply_gains(params: Params, keys: Sequence[str], values, tie_lookahead: bool = False) -> Params:
    """Params with the tuned gains set (`values` a (G,) array); optionally Delta = 1/K_pz."""
    sections = {}
    for i, key in enumerate(keys):
        section, name = key.split(".", 1)
        sections.setdefault(section, {})[name] = values[i]
    if tie_lookahead:
        kp = sections["control"]["K_pz"]
        ok = kp > 0
        sections["control"]["lookahead"] = jnp.where(ok, 1.0 / jnp.where(ok, kp, 1.0), 1.0)
    changes = {}
    for section, body in sections.items():
        old = getattr(params, section)
        changes[section] = dataclasses.replace(
            old, **{n: jnp.asarray(v, dtype=getattr(old, n).dtype) for n, v in body.items()})
    return dataclasses.replace(params, **changes)


def weighted(terms, weights, scales):
    """Objective of one run: sum_i w_i T_i / scale_i."""
    return jnp.sum(weights * terms / scales)



def value_and_grad_aux(f, y, mode: str):
    """(J, aux, dJ/dy) of `f(y) -> (J, aux)` (J a scalar, y (G,)): `mode` "forward" takes one
    tangent per coordinate and stores no trajectory (memory O(1) in time), else reverse mode."""
    if mode == "forward":
        def f_aux(yy):
            j, aux = f(yy)
            return j, (j, aux)

        g, (j, aux) = jax.jacfwd(f_aux, has_aux=True)(y)
        return j, aux, g
    (j, aux), g = jax.value_and_grad(f, has_aux=True)(y)
    return j, aux, g

class Problem:
    """Compiled loss functions for fixed static choices (options, gain keys, transforms).

    * `evaluate(values, params_b, weights, scales)` -> (J (S,), terms (S, 5), diverged (S,))
      at gain values `values` (G,), no gradient.
    * `value_and_grad(y, params_b, weights, scales)` -> (J (S,), terms, diverged, dJ/dy (S, G))
      at optimiser coordinates y (G,), per scenario (so one bad scenario can be dropped).
      `mode` "reverse" (default): reverse mode through the checkpointed segments of `sim.checkpointed`;
      "forward": forward mode (`jacfwd`, one tangent per gain, nothing stored over time), which
      for a handful of gains can be cheaper; both give the same gradient.
    Batch arrays are numpy/jax arrays with a leading scenario axis; with `devices` > 1 the batch
    axis is split over that many CPU devices (it is padded to a multiple of `devices`).
    """

    def __init__(self, opts: Options, gains, tie_lookahead: bool, segment_steps: int | None,
                 devices: int = 1, mode: str = "reverse"):
        if mode not in ("reverse", "forward"):
            raise ValueError(f"gradient mode {mode!r}: allowed 'reverse', 'forward'")
        check_dtype(opts)
        self.mode = mode
        self.opts = opts
        self.gains = tuple(gains)
        self.keys = tuple(g.key for g in self.gains)
        self.tie = tie_lookahead
        self.segment_steps = segment_steps
        self.devices = max(1, int(devices))
        self._eval = self._compile(self._eval_one)
        self._vg = self._compile(self._vg_one)

    # one scenario ---------------------------------------------------------------------------
    def _loss_values(self, values, params, weights, scales):
        p = apply_gains(params, self.keys, values, self.tie)
        terms, diverged, t_div = rollout_terms(p, self.opts, self.segment_steps)
        # A diverged run stops accumulating its terms (its state is frozen), which would reward
        # divergence: it pays DIVERGENCE_PENALTY x sum(weights) per unit of lost horizon instead.
        # (Constant in the gains: no gradient; the tuner also drops diverged runs from a step.)
        lost = jnp.where(diverged, 1.0 - t_div / self.opts.t_end, 0.0)
        j = weighted(terms, weights, scales) + DIVERGENCE_PENALTY * jnp.sum(weights) * lost
        return j, (terms, diverged)

    def _to_values(self, y):
        return jnp.stack([g.to_gain(y[i], jnp) for i, g in enumerate(self.gains)])

    def _eval_one(self, values, params, weights, scales):
        j, (terms, div) = self._loss_values(values, params, weights, scales)
        return j, terms, div

    def _vg_one(self, y, params, weights, scales):
        f = lambda yy: self._loss_values(self._to_values(yy), params, weights, scales)
        j, (terms, div), g = value_and_grad_aux(f, y, self.mode)
        return j, terms, div, g

    # batch ----------------------------------------------------------------------------------
    def _compile(self, fn):
        batched = jax.vmap(fn, in_axes=(None, 0, None, None))
        if self.devices <= 1:
            return jax.jit(batched)
        from jax.sharding import NamedSharding, PartitionSpec

        mesh = device_mesh(self.devices, "tune.devices")
        rep, shard = NamedSharding(mesh, PartitionSpec()), NamedSharding(mesh, PartitionSpec("runs"))
        return jax.jit(batched, in_shardings=(rep, shard, rep, rep), out_shardings=shard)

    def evaluate(self, values, params_b, weights, scales):
        params_b, s = pad_batch(params_b, self.devices)
        out = self._eval(jnp.asarray(values), params_b, jnp.asarray(weights), jnp.asarray(scales))
        return tuple(np.asarray(o)[:s] for o in out)

    def value_and_grad(self, y, params_b, weights, scales):
        params_b, s = pad_batch(params_b, self.devices)
        out = self._vg(jnp.asarray(y), params_b, jnp.asarray(weights), jnp.asarray(scales))
        return tuple(np.asarray(o)[:s] for o in out)


@functools.lru_cache(maxsize=16)
def get_problem(opts: Options, gains: tuple, tie_lookahead: bool, segment_steps: int | None,
                devices: int = 1, mode: str = "reverse") -> Problem:
    """A cached `Problem` (one compile per distinct static setup within a process)."""
    return Problem(opts, tuple(gains), tie_lookahead, segment_steps, devices, mode)
