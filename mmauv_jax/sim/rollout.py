"""One run: the sampled-data step, the nested time loop, simulate and simulate_batch.

`simulate(params, opts)` is a pure function of ONE parameter set; `simulate_batch(params_b,
opts)` is the same for a batch (equal to `jax.vmap(simulate)` to rounding, used by `batch.py`). The horizon
is a nested loop: the outer scan runs n_samples + 1 blocks, each an inner loop over the steps to
the next decimated sample (every `opts.output_every_s`) that keeps the observation of its first
step (t = 0 ... t_end; the last block only observes t_end); memory does not grow with the number
of steps, and the step is traced and compiled once. Metrics (sim/metrics.py) are accumulated in
the carry over every step; the samples are sim/trace.py's; the plant is integrated by
sim/integrators.py.

Speed (DESIGN.md "Numerics and speed", benchmarks/throughput.py): the step is cut into
`stages.make_stage` units so that XLA:CPU evaluates each shared value (trig, flow, theta_d,
momentum rates) once; per-run constants are computed once in `prepare`; and
`mmauv_jax.configure_jax` sets the XLA:CPU options of `xla/flags.py` (one kernel per while
loop, and how LLVM vectorises it).

A run diverges when its state is not finite or a speed/rate bound of `scenario.max_speed`,
`scenario.max_rate` is exceeded: from that step on the run stops changing, `diverged` is set
and `t_diverged` records the time. Nothing raises, so one bad run never stops a batch.
"""
from __future__ import annotations

import functools
import operator
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import Options
from mmauv_jax.config.params import Params
from mmauv_jax.control import controller as ctl
from mmauv_jax.control import replay_step
from mmauv_jax.model import currents, rail_drive
from mmauv_jax.model import dynamics as dyn
from mmauv_jax.model.state import PlantState
from mmauv_jax.sim import metrics
from mmauv_jax.sim.integrators import integrate
from mmauv_jax.sim.trace import TRACE_CHANNELS, Observation, Sample, sample
from mmauv_jax.xla.consts_loop import consts_by_run, dependent_outputs
from mmauv_jax.xla.setup import check_dtype
from mmauv_jax.xla.stages import Stage, direct, make_stage


class Consts(NamedTuple):
    plant: dyn.Plant
    gains: ctl.Gains


class Carry(NamedTuple):
    """The time loop's carry; every part but `k` is () per run, (B,) in a batch."""

    k: jax.Array  # () int32: step index, the same for every run of a batch
    x: PlantState
    cs: ctl.ControllerState
    acc: metrics.Acc | None  # None: no metrics (the loss rollouts of sim/checkpointed.py)
    diverged: jax.Array  # () per run, bool
    t_diverged: jax.Array  # () per run, s: time of the first bad step (NaN while alive)
    env: currents.CurrentState | None = None  # Gauss-Markov current (Options.current_gm only)


def prepare(params: Params, opts: Options, stage: Stage = direct) -> Consts:
    """Per-run constants (plant factorisation, gains): once per parameter set, outside the scan.
    `stage` is passed to `dyn.plant_constants` (`simulate_batch` uses it)."""
    c = dyn.plant_constants(params, opts.damping_vehicle_rows_only, stage, opts.munk_moment,
                            opts.current_profile, opts.remus_form, opts.glider)
    return Consts(c, ctl.gains(params, c, opts))


def initial_carry(params: Params, consts: Consts, opts: Options, with_metrics: bool = True) -> Carry:
    """The carry at t = 0; `with_metrics=False` leaves the metric accumulators out (`acc` None:
    `step` then skips them), for loops that sum their own integrands (sim/checkpointed.py)."""
    dtype = opts.jnp_dtype
    z0 = jnp.asarray(params.scenario.z0, dtype)
    x = dyn.zero_state(consts.plant, z0, dtype)
    cs = ctl.initial_controller_state(consts.gains, z0, opts)
    rp = params.replay
    if rp is not None:  # a replay starts at rest in the log's first pose (config/replay.py)
        zero_x = dyn.batched_zero(z0, dtype)
        r0 = rp.r_px0 - 0.01 * params.vehicle.battery_zero_cm if opts.glider else rp.r_px0
        x = x._replace(z=rp.z0 + zero_x, phi=rp.phi0 + zero_x, theta=rp.theta0 + zero_x,
                       psi=rp.psi0 + zero_x, r_px=r0 + zero_x)
        if cs.remus is not None:
            cs = cs._replace(remus=replay_step.initial_remus_state(rp))
    # Every part but the step index is batched like z0 under vmap (batched_zero): the scan
    # batching rule then batches the step once; a carry that starts unbatched and becomes
    # batched makes it iterate to a fixpoint, re-batching the whole step (nested: 4 times).
    # k stays unbatched: it is the predicate of the stages (stages.make_stage).
    zero = dyn.batched_zero(z0, dtype)
    acc = metrics.initial_acc(zero, opts) if with_metrics else None
    env = currents.initial_state(zero) if opts.current_gm else None
    return Carry(jnp.zeros((), jnp.int32), x, cs, acc, dyn.batched_zero(z0, bool), zero + jnp.nan, env)


def _observe(carry: Carry, params: Params, consts: Consts, opts: Options,
             stage: Stage = direct):
    """Controller and measurement at the carry's time, without advancing."""
    c = consts.plant
    t = carry.k.astype(opts.jnp_dtype) * opts.dt
    m = dyn.measure(c, carry.x, opts.smooth, stage=stage)
    u, cs_next, out = ctl.control_step(t, carry.x, m, carry.cs, params, c, consts.gains, opts,
                                       stage=stage)
    return t, m, u, cs_next, out


def with_current(carry: Carry, params: Params, consts: Consts, opts: Options):
    """(consts with the current of the carry's step, the Gauss-Markov state after it): the
    current every force of the step sees (model/currents.py); (consts, None) without
    `Options.current_gm`."""
    if not opts.current_gm:
        return consts, None
    c = consts.plant
    cur, env_next = currents.gauss_markov_step(params.environment, params.sensors.seed, carry.env,
                                               carry.k, opts.dt, c.current_ned, opts.jnp_dtype)
    return consts._replace(plant=c._replace(current_ned=cur)), env_next


def step(carry: Carry, params: Params, consts: Consts, opts: Options, record=None):
    """Advance one dt; returns (carry, Observation at the pre-step time; `sample` of it gives
    the trace channels). With `record(obs, diverged) -> (kept, flag)` it returns (carry, kept)
    and freezes the diverged runs by `flag` (equal to `diverged`): `_time_loop` uses it.

    The step is cut into `stage`s (`stages.make_stage`), with the step index as the
    (unbatched, always true) predicate: measurement, controller parts, right-hand side, state
    update. Each is computed once and read by its consumers; without the cuts XLA:CPU
    recomputed shared values (the trig above all) in every fused consumer, several times over.
    """
    consts, env_next = with_current(carry, params, consts, opts)
    c, k = consts.plant, consts.gains
    sp = params.scenario
    dt = opts.dt
    stage = make_stage(carry.k >= 0)
    t, m, u, cs_next, out = _observe(carry, params, consts, opts, stage)
    x = carry.x
    x_new = integrate(c, x, u, m, opts, stage)
    if opts.mma_speed_limit:  # the drive's rail speed limit (model/rail_drive.py)
        x_new = rail_drive.speed_clamp(c, x_new, params.vehicle.mma_speed_max, stage, opts.smooth)

    nu1, nu2 = m.vel.nu1, m.vel.nu2
    # elementwise and-chain (no stack/reduce: one fused expression per run)
    finite = functools.reduce(operator.and_, [jnp.isfinite(v) for v in x])
    speed_ok = (jnp.abs(nu1[0]) < sp.max_speed) & (jnp.abs(nu1[1]) < sp.max_speed) & (
        jnp.abs(nu1[2]) < sp.max_speed)
    rate_ok = (jnp.abs(nu2[0]) < sp.max_rate) & (jnp.abs(nu2[1]) < sp.max_rate) & (
        jnp.abs(nu2[2]) < sp.max_rate)
    # |theta| near 90 deg is the Euler-angle singularity: a tumbling vehicle is a failed run
    pitch_ok = jnp.abs(x.theta) < k.max_pitch
    # The step at t_end (k = n_steps) only observes, for the last sample (`simulate`): it
    # neither counts in the metrics nor flags divergence. Its state update is never read.
    counted = carry.k < opts.n_steps
    bad = ~(finite & speed_ok & rate_ok & pitch_ok) & counted
    diverged = carry.diverged | bad
    # from the flags, not `bad`: XLA fused the whole test into t_diverged's kernel, a reader
    # of the pre-step state that is no ancestor of the new state (so each state was copied)
    newly = diverged & ~carry.diverged
    live = ~diverged & counted

    # online metrics at t_k (counted while the run is alive); none in a loss rollout
    acc = None if carry.acc is None else metrics.accumulate(
        carry.acc, live, t, x, m, u, out, c, k, sp, dt, params.vehicle, carry.cs.delta_prev, opts)
    obs = Observation(t, x, m, carry.cs, out, u)
    kept, frozen = (obs, diverged) if record is None else record(obs, diverged)
    keep = lambda new, old: jnp.where(frozen, old, new)  # noqa: E731
    x_next = jax.tree_util.tree_map(keep, x_new, x)
    cs_next = jax.tree_util.tree_map(keep, cs_next, carry.cs)
    new_carry = Carry(carry.k + 1, x_next, cs_next, acc, diverged,
                      jnp.where(newly, t, carry.t_diverged),
                      None if env_next is None else jax.tree_util.tree_map(keep, env_next, carry.env))
    return new_carry, kept


def _time_loop(params: Params, consts: Consts, carry: Carry, opts: Options, stacked=False):
    """The horizon from `carry`: (carry at t_end, the samples). The leaves of params, consts and
    carry (but the step index) are scalars for one run (`simulate`) or (B,) arrays for a batch
    (`simulate_batch`): every op of the step is elementwise, so the same code serves both.

    The samples are a `Sample` of the channels, each (n_samples + 1, *batch), or with `stacked`
    ONE array (n_samples + 1, len(TRACE_CHANNELS), *batch). A batch stacks them: the scan then
    writes each sample as one contiguous block instead of 27 (B,) rows, which LLVM unrolled into
    one long basic block of the time-loop kernel (a larger kernel, slower to compile).
    """
    inner, n_samples = opts.steps_per_sample, opts.n_samples
    like = carry.x.z
    # every channel is a float of the run's dtype (t included), shaped like the state
    n_ch = len(TRACE_CHANNELS)
    if stacked:
        no_sample = jnp.zeros((n_ch,) + jnp.shape(like), opts.jnp_dtype)
    else:
        no_sample = Sample(*(dyn.batched_zero(like, opts.jnp_dtype),) * n_ch)

    def channels(obs):
        values = [jnp.broadcast_to(v, jnp.shape(like)).astype(opts.jnp_dtype) for v in sample(obs, consts.plant)]
        return jnp.stack(values) if stacked else Sample(*values)

    def block(cr, j):
        # Block j runs the steps from t_j = j output_every_s to t_j+1 and keeps the sample the
        # first of them computes (its pre-step observation, at t_j). The last block
        # (j = n_samples) only observes t_end: it runs one step (k = n_steps), which computes
        # the sample and, by `step`'s own rule, neither counts in the metrics nor flags
        # divergence. So the step (measurement and controller included) is traced and compiled
        # ONCE: a separate observation of the carry was a second copy of the measurement and
        # controller in the compiled loop. Reverting the carry of the last block with a select
        # instead made LLVM unroll the (B,)-wide copies into one long block (slower compile).
        # The inner loop is a while loop of 1 or `inner` trips (j is a scan index, unbatched):
        # a scan over `inner` steps with a cond that skipped the last block's steps made XLA
        # copy the whole carry after that cond, every step.
        n_steps = jnp.where(j == n_samples, 1, inner)

        def one_step(i, state):
            def record(obs, diverged):
                # The channels are computed in the branch: once per sample, not per step. The
                # branch also passes the divergence flag on, and the new state is frozen by that
                # output: so XLA orders the branch (a reader of the pre-step state) before the
                # state's buffers are overwritten. Without it, XLA copied every state and
                # controller array once per step to keep the old values. The branches pass the
                # flag by different expressions (equal: t >= 0), or XLA forwards it around the cond.
                return jax.lax.cond(i == 0, lambda: (channels(obs), diverged | (obs.t < 0)),
                                    lambda: (state[1], diverged & (obs.t >= 0)))

            return step(state[0], params, consts, opts, record)

        return jax.lax.fori_loop(0, n_steps, one_step, (cr, no_sample))

    return jax.lax.scan(block, carry, jnp.arange(n_samples + 1))


def simulate(params: Params, opts: Options):
    """Run one parameter set over the horizon.

    Returns (trace, metrics): `trace` maps each name of TRACE_CHANNELS to an array of shape
    (n_samples + 1,) at t = 0, output_every_s, ..., t_end; `metrics` maps each name of METRICS
    to a scalar. Jittable with `opts` static. For a batch use `simulate_batch` (equal to
    `jax.vmap` of this, traced in about half the time).
    """
    check_dtype(opts)
    consts = prepare(params, opts)
    carry = initial_carry(params, consts, opts)
    carry, samples = _time_loop(params, consts, carry, opts)
    trace = samples._asdict()
    last = Sample(*(s[-1] for s in samples))
    out = metrics.finalise(carry.acc, carry.diverged, carry.t_diverged, last, params, opts)
    return trace, out


def _with_flag(consts: Consts, flag) -> Consts:
    """Plant's Python flags put back: flag = (damping_vehicle_rows_only, munk_moment,
    current_profile, remus_form) or None."""
    d, m, cp, r = (None, None, None, None) if flag is None else flag
    return consts._replace(plant=consts.plant._replace(damping_vehicle_rows_only=d, munk_moment=m,
                                                       current_profile=cp, remus_form=r))


# The step index is one scalar for the whole batch (it is the stages' unbatched predicate).
_CARRY_AXES = Carry(None, 0, 0, 0, 0, 0, 0)


def _prepare_staged(index_and_params, opts: Options) -> Consts:
    """prepare of one run with its shared intermediates staged (`make_stage(index >= 0)`: the
    index is the run's position in `simulate_batch`'s loop over runs, so never negative); the
    Python flag of Plant is None (see simulate_batch). In that loop's scalar code XLA otherwise
    copied the block inverse's chain into each of the 63 entries of K^-1 and the compliance."""
    index, params = index_and_params
    return _with_flag(prepare(params, opts, make_stage(index >= 0)), None)


def simulate_batch(params_b: Params, opts: Options, varying: tuple | None = None):
    """`jax.vmap(simulate)` over the leading axis of params_b (the trace stacked, see below),
    computed without batching the time loop: the per-run constants (`prepare`) are computed in
    a loop over the runs (`xla.consts_loop.consts_by_run`), `initial_carry` and the metrics are
    vmapped, and the step runs on (B,) arrays as they are (`_time_loop`).

    `varying` (static; one bool per leaf of Params, in `jax.tree_util` leaf order, or None for
    all): the leaves marked False are the same for every run and are passed WITHOUT the batch
    axis; the per-run constants that depend only on them stay scalars in the time loop (one
    value for the batch instead of a (B,) array read every step: faster, see
    benchmarks/throughput.py's "sweep2" row). At least one leaf must vary (it gives the batch
    size); `batch.py` keeps `scenario.z0` batched for that. Results equal the all-batched ones
    to rounding (XLA folds the shared constants differently: 2e-14 in depth over 60 s).

    Why the time loop is not vmapped: vmap of the scan traces the step, then re-traces the
    traced step once per cond around it to batch it (jax's cond batching rule batches each
    branch twice); tracing the step directly on (B,) arrays does it once.

    Returns (samples, metrics): samples is ONE array (B, len(TRACE_CHANNELS), n_samples + 1)
    (`trace.trace_dict` names its channels: the trace of vmap(simulate)), metric leaves are (B,).
    """
    check_dtype(opts)
    leaves, treedef = jax.tree_util.tree_flatten(params_b)
    varying = (True,) * len(leaves) if varying is None else tuple(varying)
    if len(varying) != len(leaves) or not any(varying):
        raise ValueError(f"varying: {len(varying)} flags for {len(leaves)} leaves, at least one "
                         "True")
    p_axes = jax.tree_util.tree_unflatten(treedef, [0 if v else None for v in varying])
    # prepare's one Python flag (Plant.damping_vehicle_rows_only) is no array: it crosses the
    # loop over runs and the vmaps as None (no leaves) and is put back where the step branches
    # on it at trace time
    flag = (opts.damping_vehicle_rows_only, opts.munk_moment, opts.current_profile, opts.remus_form)
    example = jax.tree_util.tree_unflatten(treedef, [
        jax.ShapeDtypeStruct(x.shape[1:] if v else x.shape, x.dtype) for x, v in zip(leaves, varying)])
    index = jax.ShapeDtypeStruct((), jnp.int32)
    prep = functools.partial(_prepare_staged, opts=opts)
    closed, c_tree, c_dep = dependent_outputs(prep, (index, example), (False,) + varying)
    c_axes = jax.tree_util.tree_unflatten(c_tree, [0 if d else None for d in c_dep])
    consts_b = jax.tree_util.tree_unflatten(c_tree, consts_by_run(closed, c_dep, leaves, varying))
    consts = _with_flag(consts_b, flag)
    carry = jax.vmap(lambda p, c: initial_carry(p, _with_flag(c, flag), opts),
                     in_axes=(p_axes, c_axes), out_axes=_CARRY_AXES)(params_b, consts_b)
    carry, samples = _time_loop(params_b, consts, carry, opts, stacked=True)
    last = Sample(*samples[-1])  # the channels at t_end, each (B,)
    out = jax.vmap(lambda cr, ls, p: metrics.finalise(cr.acc, cr.diverged, cr.t_diverged, ls, p, opts),
                   in_axes=(_CARRY_AXES, 0, p_axes))(carry, last, params_b)
    # one (B, channels, samples) array: 27 outputs would be 27 more kernels to compile
    return jnp.transpose(samples, (2, 1, 0)), out
