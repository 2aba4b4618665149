"""The fit's loss: the simulated channels on the comparison grid against the logged ones.

`sampled_channels(params, opts, steps_per_sample, n_samples, segment)` runs ONE replay (the same
step as `rollout.simulate`: `rollout.prepare`, `initial_carry`, `step`) and returns the
compared channels of `fit.spec.CHANNELS` at t_n = n * steps_per_sample * dt, (C, N). The horizon
is a nested scan: the outer scan runs over `jax.checkpoint`-ed segments of `segment` samples,
each a scan over its samples, each sample a loop over its steps that keeps the first step's
observation. Reverse mode stores one carry per segment and recomputes one segment at a time
(memory ~ n_samples / segment carries + segment * steps_per_sample steps of residuals). The
loss, the forward-mode gradient and the Jacobian use it; the reverse-mode gradient uses
`loss_sums` (the same sums as a per-step integrand of `sim.checkpointed.rollout_sums`, whose
short segments keep the backward pass's residuals in cache).

Loss of one log (padded logs: the mask is 0 beyond a log's end, in gaps and outside its window):

    J_log = sum_c w_c / N_c * sum_n mask_cn (sim_cn - log_cn)^2

with N_c the valid samples of channel c over the whole training batch, so sum over logs of
J_log is the weighted per-channel mean squared error; heading residuals are wrapped to
[-180, 180) deg. The parameter priors are added by `fit.optimise`.
"""
from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.options import Options
from mmauv_jax.config.params import Params
from mmauv_jax.fit.spec import CHANNELS, component_of
from mmauv_jax.sim import checkpointed as ck
from mmauv_jax.sim import rollout
from mmauv_jax.sim.trace import sample
from mmauv_jax.tune.objective import apply_gains, value_and_grad_aux
from mmauv_jax.tune.spec import GainSpec
from mmauv_jax.xla.setup import check_dtype

TRACE_OF = tuple(tr for tr, _unit in CHANNELS.values())
HEADING = list(CHANNELS).index("heading_deg")


def segment_samples(n_samples: int, steps_per_sample: int, segment_steps: int = 0) -> int:
    """Samples per checkpointed segment: `segment_steps` // steps_per_sample, or (0) about
    sqrt(total steps) steps, which balances the stored carries against one segment's residuals."""
    total = n_samples * steps_per_sample
    steps = segment_steps if segment_steps > 0 else int(np.ceil(np.sqrt(total)))
    return int(max(1, min(n_samples, round(steps / steps_per_sample))))


def sampled_channels(params: Params, opts: Options, steps_per_sample: int, n_samples: int,
                     segment: int):
    """The compared channels of one run at the grid times, (C, n_samples), and `diverged`.
    `opts.n_steps` must cover n_samples * steps_per_sample steps (`fit.run.fit_options`)."""
    check_dtype(opts)
    consts = rollout.prepare(params, opts)
    carry = rollout.initial_carry(params, consts, opts)

    def one_sample(cr, _):
        # ONE copy of the step in the program (compile time): every step of the sample's block
        # runs the same body, which keeps the channels of its first step's observation
        def body(i, st):
            c, ch = st
            c, obs = rollout.step(c, params, consts, opts)
            s = sample(obs, consts.plant)
            new = jnp.stack([jnp.asarray(getattr(s, name), opts.jnp_dtype) for name in TRACE_OF])
            return c, jnp.where(i == 0, new, ch)

        ch0 = jnp.stack([0.0 * cr.x.z] * len(TRACE_OF))  # batched like the state (vmap)
        return jax.lax.fori_loop(0, steps_per_sample, body, (cr, ch0))

    def seg(cr, _, length):
        return jax.lax.scan(one_sample, cr, None, length=length)

    n_seg, rem = divmod(n_samples, segment)
    seg_fn = jax.checkpoint(functools.partial(seg, length=segment), prevent_cse=False)
    carry, chs = jax.lax.scan(seg_fn, carry, None, length=n_seg)  # (n_seg, segment, C)
    chs = chs.reshape((n_seg * segment, len(TRACE_OF)))
    if rem:
        tail = jax.checkpoint(functools.partial(seg, length=rem), prevent_cse=False)
        carry, last = tail(carry, None)
        chs = jnp.concatenate([chs, last], axis=0)
    return chs.T, carry.diverged


def loss_sums(params: Params, opts: Options, steps_per_sample: int, target, mask):
    """Per-channel sums of mask (sim - log)^2 over the grid of ONE run, (C,), and `diverged`,
    by `sim.checkpointed.rollout_sums` (short checkpointed segments: the cheap reverse mode).
    The integrand is nonzero at the grid steps k = n steps_per_sample only, where it reads the
    log's sample n; it equals the sums over `sampled_channels`."""
    n = target.shape[-1]

    def integrand(carry, obs, _params, consts):
        s = sample(obs, consts.plant)
        sim = jnp.stack([jnp.asarray(getattr(s, name), opts.jnp_dtype) for name in TRACE_OF])
        i = carry.k // steps_per_sample
        on = (carry.k % steps_per_sample == 0) & (i < n)
        i = jnp.minimum(i, n - 1)
        tgt = jax.lax.dynamic_index_in_dim(target, i, axis=1, keepdims=False)
        msk = jax.lax.dynamic_index_in_dim(mask, i, axis=1, keepdims=False)
        r = residuals(sim[:, None], tgt[:, None])[:, 0]
        return jnp.where(on, msk * r * r, 0.0)

    zeros = jnp.zeros((len(TRACE_OF),), opts.jnp_dtype)
    sums, carry = ck.rollout_sums(params, opts, integrand, zeros)
    return sums, carry.diverged


def apply_values(params: Params, keys, values) -> Params:
    """Params with the fitted keys set (`values` (P,)); a component key "KEY[i]" sets component i
    of the vec3 KEY (e.g. "vehicle.r_bg[2]", the CG height), the other keys as the tuning's."""
    plain = [(k, values[i]) for i, k in enumerate(keys) if component_of(k)[1] is None]
    out = apply_gains(params, [k for k, _v in plain], [v for _k, v in plain]) if plain else params
    for i, k in enumerate(keys):
        base, comp = component_of(k)
        if comp is None:
            continue
        section, name = base.split(".", 1)
        old = getattr(out, section)
        vec = jnp.asarray(getattr(old, name))
        vec = vec.at[..., comp].set(jnp.asarray(values[i], vec.dtype))
        out = dataclasses.replace(out, **{section: dataclasses.replace(old, **{name: vec})})
    return out


def residuals(sim, target):
    """sim - log per channel, (..., C, N); the heading's wrapped to [-180, 180) deg."""
    r = jnp.asarray(sim) - jnp.asarray(target)
    wrapped = jnp.mod(r[..., HEADING, :] + 180.0, 360.0) - 180.0
    return r.at[..., HEADING, :].set(wrapped)


def _sim(values, params, opts, keys, sps, n, segment):
    return sampled_channels(apply_values(params, keys, values), opts, sps, n, segment)


def _loss(values, params, target, mask, w_norm, opts, keys, sps, n, segment):
    sim, div = _sim(values, params, opts, keys, sps, n, segment)
    r = residuals(sim, target)
    sse = jnp.sum(mask * r * r, axis=1)
    return jnp.sum(w_norm * sse), (sse, div, sim)


# The compiled programs are pure functions of their static setup (options, keys, grid), so JAX's
# own cache serves every fit with the same setup in a process (one compile).
STATIC = ("opts", "keys", "sps", "n", "segment")


@functools.partial(jax.jit, static_argnames=STATIC)
def _forward_batch(values, params, target, mask, w_norm, opts, keys, sps, n, segment):
    """Per row: (J, sse, diverged, sim) and dJ/dvalues (P,), dsim/dvalues (C, N, P), one tangent
    per parameter (forward mode: nothing stored over time)."""
    def one(v0, p, t, m):
        def f(v):
            j, (sse, div, sim) = _loss(v, p, t, m, w_norm, opts, keys, sps, n, segment)
            return (j, sim), (j, sse, div, sim)

        (dj, dsim), (j, sse, div, sim) = jax.jacfwd(f, has_aux=True)(v0)
        return j, sse, div, sim, dj, dsim

    return jax.vmap(one)(values, params, target, mask)


@functools.partial(jax.jit, static_argnames=STATIC)
def _evaluate_batch(values, params, target, mask, w_norm, opts, keys, sps, n, segment):
    def one(v, p, t, m):
        j, (sse, div, sim) = _loss(v, p, t, m, w_norm, opts, keys, sps, n, segment)
        return j, sse, div, sim

    return jax.vmap(one)(values, params, target, mask)


@functools.partial(jax.jit, static_argnames=STATIC + ("bounds",))
def _reverse_batch(y, params, target, mask, w_norm, opts, keys, sps, n, segment, bounds):
    """Per row: (J, sse, diverged, dJ/dy) by reverse mode through `loss_sums`; `bounds` the
    parameters' (lo, hi, transform) (the coordinates y are mapped inside)."""
    gains = [GainSpec(k, lo, lo, hi, tr, lo) for k, (lo, hi, tr) in zip(keys, bounds)]

    def one(y0, p, t, m):
        def f(yy):  # short checkpointed segments (sim.checkpointed)
            vals = jnp.stack([g.to_gain(yy[i], jnp) for i, g in enumerate(gains)])
            sse, div = loss_sums(apply_values(p, keys, vals), opts, sps, t, m)
            return jnp.sum(w_norm * sse), (sse, div)

        j, (sse, div), g = value_and_grad_aux(f, y0, "reverse")
        return j, sse, div, g

    return jax.vmap(one)(y, params, target, mask)


class FitProblem:
    """The loss functions of one fit setup (options, parameter keys and transforms, grid).

    Rows of a batch are (start, log) pairs: `params_b`, `target`, `mask` have a leading row axis,
    and so do the parameter values / coordinates (one set per row).
    * `evaluate(values (R, P), ...)` -> (J (R,), sse (R, C), diverged (R,), sim (R, C, N))
    * `value_and_grad(y (R, P), ...)` -> (J (R,), sse (R, C), diverged (R,), dJ/dy (R, P))
    * `jacobian(values (R, P), params_b)` -> d sim / d values (R, C, N, P) (forward mode)
    `w_norm` (C,) is w_c / N_c. In forward mode ONE program serves all three (the loss, the
    simulated channels and their derivatives, one tangent per parameter), and every batch is
    padded to `rows` rows (repeating its first), so that it compiles once; reverse mode adds the
    checkpointed value-and-grad (`loss_sums`) and a plain evaluation.
    """

    def __init__(self, opts: Options, gains, steps_per_sample: int, n_samples: int,
                 segment: int, mode: str = "reverse", rows: int = 0):
        if mode not in ("reverse", "forward"):
            raise ValueError(f"gradient mode {mode!r}: allowed 'reverse', 'forward'")
        check_dtype(opts)
        self.opts, self.gains, self.mode = opts, tuple(gains), mode
        self.keys = tuple(g.key for g in self.gains)
        self.sps, self.n, self.segment, self.rows = steps_per_sample, n_samples, segment, rows
        self._static = dict(opts=opts, keys=self.keys, sps=steps_per_sample, n=n_samples,
                            segment=segment)

    def _dx_dy(self, y):
        """d values / d y (R, P) of the bounded transforms (tune.spec.GainSpec.to_gain)."""
        y = np.asarray(y, float)
        s = 1.0 / (1.0 + np.exp(-y))
        out = np.empty_like(y)
        for i, g in enumerate(self.gains):
            if g.transform == "log":
                a, b = np.log(g.lo), np.log(g.hi)
                out[:, i] = np.exp(a + (b - a) * s[:, i]) * (b - a) * s[:, i] * (1 - s[:, i])
            else:
                out[:, i] = (g.hi - g.lo) * s[:, i] * (1 - s[:, i])
        return out

    def _run(self, fn, x, params_b, target, mask, w_norm, **extra):
        (params_b, x, target, mask), s = _pad((params_b, x, target, mask), self.rows)
        out = fn(x, params_b, target, mask, jnp.asarray(w_norm), **self._static, **extra)
        return tuple(np.asarray(o)[:s] for o in out)

    def evaluate(self, values, params_b, target, mask, w_norm):
        if self.mode == "reverse":
            return self._run(_evaluate_batch, values, params_b, target, mask, w_norm)
        return self._run(_forward_batch, values, params_b, target, mask, w_norm)[:4]

    def value_and_grad(self, y, params_b, target, mask, w_norm):
        if self.mode == "reverse":
            bounds = tuple((g.lo, g.hi, g.transform) for g in self.gains)
            return self._run(_reverse_batch, y, params_b, target, mask, w_norm, bounds=bounds)
        values = np.stack([[g.to_gain(v) for g, v in zip(self.gains, row)] for row in np.asarray(y)])
        j, sse, div, _sim, dj, _dsim = self._run(_forward_batch, values, params_b, target, mask,
                                                 w_norm)
        return j, sse, div, dj * self._dx_dy(y)

    def jacobian(self, values, params_b):
        zeros = np.zeros((len(values), len(TRACE_OF), self.n))
        return self._run(_forward_batch, values, params_b, zeros, zeros,
                         np.zeros(len(TRACE_OF)))[5]


def _pad(trees, rows: int = 0):
    """The row-axis inputs as jax arrays, padded to `rows` rows by repeating the first (0: as
    given; one compiled shape for every batch), and the number of real rows."""
    out = tuple(jax.tree_util.tree_map(jnp.asarray, t) for t in trees)
    s = jax.tree_util.tree_leaves(out[1])[0].shape[0]
    if rows > s:
        out = tuple(jax.tree_util.tree_map(
            lambda a: jnp.concatenate([a, jnp.repeat(a[:1], rows - s, axis=0)]), t) for t in out)
    return out, s
