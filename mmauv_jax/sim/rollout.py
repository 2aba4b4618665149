"""One run: the sampled-data step, Euler/RK4 plant integration, lax.scan, online metrics.

`simulate(params, opts)` is a pure function of ONE parameter set; `simulate_batch(params_b,
opts)` is the same for a batch (equal to `jax.vmap(simulate)` to rounding, used by `batch.py`). The horizon
is a nested loop: the outer scan runs n_samples + 1 blocks, each an inner loop over the steps to
the next decimated sample (every `opts.output_every_s`) that keeps the observation of its first
step (t = 0 ... t_end; the last block only observes t_end); memory does not grow with the number
of steps, and the step is traced and compiled once. Metrics are accumulated in the carry over
every step, with e_z = z_d - z and z_d the reference-model output.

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
import jax.extend.core as jax_core
import jax.numpy as jnp

from mmauv_jax.config.options import Options, PlantIntegrator, unknown
from mmauv_jax.config.params import Params
from mmauv_jax.control import controller as ctl
from mmauv_jax.model import dynamics as dyn
from mmauv_jax.xla.setup import check_dtype
from mmauv_jax.xla.stages import Stage, direct, make_stage

RAD2DEG = 180.0 / jnp.pi

# Channels of the decimated trace, in order (units in the names or in README).
TRACE_CHANNELS = (
    "t", "x_n", "y_n", "z", "z_ref", "z_d", "e_z", "zdot",
    "theta_deg", "theta_d_deg", "theta_max_deg", "phi_deg", "psi_deg",
    "u", "v", "w", "p", "q", "r", "U_r",
    "r_px", "v_px", "r_d", "delta_dp_deg", "thrust_N", "dp_drag_N", "z_int",
)

METRICS = (
    "max_abs_e_z", "mean_abs_e_z", "rms_e_z", "ise_e_z", "final_e_z", "final_z",
    "settling_dive_s", "settling_rise_s", "max_abs_theta_deg", "final_theta_deg",
    "mean_abs_e_theta_deg", "max_abs_e_theta_deg", "final_zdot", "max_abs_r_px",
    "mean_dp_drag", "mean_thrust", "mma_work", "dp_saturated_s", "mma_saturated_s",
    "diverged", "t_diverged",
)


class Consts(NamedTuple):
    plant: dyn.Plant
    gains: ctl.Gains


class Acc(NamedTuple):
    """Online metric accumulators (scalars)."""

    n: object
    sum_abs_ez: object
    sum_sq_ez: object
    max_abs_ez: object
    max_abs_theta: object
    max_abs_rpx: object
    sum_dp_drag: object
    sum_thrust: object
    mma_work: object
    sum_abs_eth: object
    max_abs_eth: object
    n_sat_dp: object
    n_sat_mma: object
    last_out_dive: object
    last_out_rise: object


class Carry(NamedTuple):
    k: object  # step index (int)
    x: tuple  # plant state, 16 scalars
    cs: ctl.ControllerState
    acc: Acc
    diverged: object  # bool
    t_diverged: object


def prepare(params: Params, opts: Options, stage: Stage = direct) -> Consts:
    """Per-run constants (plant factorisation, gains): once per parameter set, outside the scan.
    `stage` is passed to `dyn.plant_constants` (`simulate_batch` uses it)."""
    c = dyn.plant_constants(params, opts.damping_vehicle_rows_only, stage)
    return Consts(c, ctl.gains(params, c, opts))


def initial_carry(params: Params, consts: Consts, opts: Options) -> Carry:
    dtype = opts.jnp_dtype
    z0 = jnp.asarray(params.scenario.z0, dtype)
    x = dyn.zero_state(consts.plant, z0, dtype)
    cs = ctl.initial_controller_state(consts.gains, z0)
    # Every part but the step index is batched like z0 under vmap (batched_zero): the scan
    # batching rule then batches the step once; a carry that starts unbatched and becomes
    # batched makes it iterate to a fixpoint, re-batching the whole step (nested: 4 times).
    # k stays unbatched: it is the predicate of the stages (stages.make_stage).
    zero = dyn.batched_zero(z0, dtype)
    acc = Acc(*(zero,) * 13, zero - 1.0, zero - 1.0)
    return Carry(jnp.zeros((), jnp.int32), x, cs, acc, dyn.batched_zero(z0, bool), zero + jnp.nan)


def _integrate(c: dyn.Plant, x, u: dyn.Controls, m: dyn.Measurement, opts: Options,
               stage: Stage = direct):
    """x(t + dt) with the controls held; end stops applied after the step.

    Each right-hand side and the state before the end stop are `stage`d: the nine momentum
    rates, the rail force and the end-stop impulse all feed several state components, which
    XLA would otherwise recompute once per component.
    """
    dt = opts.dt

    def rhs(xi, mi=None):
        return stage(lambda: dyn.plant_rhs(c, xi, u, opts.smooth, mi, stage=stage).xdot)

    k1 = rhs(x, m)
    if opts.integrator == PlantIntegrator.EULER:
        x_new = stage(lambda: dyn.tree_axpy(dt, k1, x))
    elif opts.integrator == PlantIntegrator.RK4:
        k2 = rhs(dyn.tree_axpy(0.5 * dt, k1, x))
        k3 = rhs(dyn.tree_axpy(0.5 * dt, k2, x))
        k4 = rhs(dyn.tree_axpy(dt, k3, x))
        incr = tuple((a + 2.0 * b + 2.0 * cc + d) / 6.0 for a, b, cc, d in zip(k1, k2, k3, k4))
        x_new = stage(lambda: dyn.tree_axpy(dt, incr, x))
    else:
        raise unknown("scenario.integrator", opts.integrator)
    return dyn.end_stop(c, x_new, stage)


class Observation(NamedTuple):
    """What the step saw at its pre-step time t: state, measurement, controller state, output."""

    t: object
    x: tuple
    m: dyn.Measurement
    cs: ctl.ControllerState
    out: ctl.ControlOutput
    u: dyn.Controls


def sample(obs: Observation) -> tuple:
    """The TRACE_CHANNELS values of one observation (scalars, in that order)."""
    t, x, m, cs, out, u = obs
    zdot = _zdot(m)
    nu1, nu2 = m.vel.nu1, m.vel.nu2
    return (
        t, x[10], x[11], x[12], out.z_ref, out.z_d, out.e_z, zdot,
        x[14] * RAD2DEG, out.theta_d * RAD2DEG, out.theta_max * RAD2DEG,
        x[13] * RAD2DEG, x[15] * RAD2DEG,
        nu1[0], nu1[1], nu1[2], nu2[0], nu2[1], nu2[2], jnp.sqrt(m.flow.U2),
        x[9], m.vel.v_bp[0], out.r_d, u.delta * RAD2DEG, u.thrust, out.q_dp * u.delta**2,
        cs.z_int,
    )


def _observe(carry: Carry, params: Params, consts: Consts, opts: Options,
             stage: Stage = direct):
    """Controller and measurement at the carry's time, without advancing."""
    c = consts.plant
    t = carry.k.astype(opts.jnp_dtype) * opts.dt
    m = dyn.measure(c, carry.x, opts.smooth, stage=stage)
    u, cs_next, out = ctl.control_step(t, carry.x, m, carry.cs, params, c, consts.gains, opts,
                                       stage=stage)
    return t, m, u, cs_next, out


def _zdot(m: dyn.Measurement):
    a, nu1 = m.att, m.vel.nu1
    return -a.sth * nu1[0] + a.cth * a.sphi * nu1[1] + a.cth * a.cphi * nu1[2]


def step(carry: Carry, params: Params, consts: Consts, opts: Options):
    """Advance one dt; returns (carry, Observation at the pre-step time; `sample` of it gives
    the trace channels).

    The step is cut into `stage`s (`stages.make_stage`), with the step index as the
    (unbatched, always true) predicate: measurement, controller parts, right-hand side, state
    update. Each is computed once and read by its consumers; without the cuts XLA:CPU
    recomputed shared values (the trig above all) in every fused consumer, several times over.
    """
    c, k = consts.plant, consts.gains
    sp = params.scenario
    dt = opts.dt
    stage = make_stage(carry.k >= 0)
    t, m, u, cs_next, out = _observe(carry, params, consts, opts, stage)
    x = carry.x
    x_new = _integrate(c, x, u, m, opts, stage)

    nu1, nu2 = m.vel.nu1, m.vel.nu2
    # elementwise and-chain (no stack/reduce: one fused expression per run)
    finite = functools.reduce(operator.and_, [jnp.isfinite(v) for v in x])
    speed_ok = (jnp.abs(nu1[0]) < sp.max_speed) & (jnp.abs(nu1[1]) < sp.max_speed) & (
        jnp.abs(nu1[2]) < sp.max_speed)
    rate_ok = (jnp.abs(nu2[0]) < sp.max_rate) & (jnp.abs(nu2[1]) < sp.max_rate) & (
        jnp.abs(nu2[2]) < sp.max_rate)
    # |theta| near 90 deg is the Euler-angle singularity: a tumbling vehicle is a failed run
    pitch_ok = jnp.abs(x[14]) < k.max_pitch
    # The step at t_end (k = n_steps) only observes, for the last sample (`simulate`): it
    # neither counts in the metrics nor flags divergence. Its state update is never read.
    counted = carry.k < opts.n_steps
    bad = ~(finite & speed_ok & rate_ok & pitch_ok) & counted
    newly = bad & ~carry.diverged
    diverged = carry.diverged | bad
    live = ~diverged & counted

    # online metrics at t_k (counted while the run is alive)
    a = carry.acc
    e = out.e_z
    theta = x[14]
    e_th = out.theta_d - theta
    dp_drag = out.q_dp * u.delta**2
    in_dive = (t >= sp.t_dive) & (t < sp.t_rise)
    in_rise = t >= sp.t_rise
    outside = jnp.abs(x[12] - out.z_ref) > sp.settle_band
    w = live.astype(e.dtype)
    acc = Acc(
        n=a.n + w,
        sum_abs_ez=a.sum_abs_ez + w * jnp.abs(e),
        sum_sq_ez=a.sum_sq_ez + w * e * e,
        max_abs_ez=jnp.where(live, jnp.maximum(a.max_abs_ez, jnp.abs(e)), a.max_abs_ez),
        max_abs_theta=jnp.where(live, jnp.maximum(a.max_abs_theta, jnp.abs(theta)), a.max_abs_theta),
        max_abs_rpx=jnp.where(live, jnp.maximum(a.max_abs_rpx, jnp.abs(x[9])), a.max_abs_rpx),
        sum_dp_drag=a.sum_dp_drag + w * dp_drag,
        sum_thrust=a.sum_thrust + w * u.thrust,
        mma_work=a.mma_work + w * dt * jnp.abs(
            u.tau_p[0] * m.vel.v_bp[0] + u.tau_p[1] * m.vel.v_bp[1] + u.tau_p[2] * m.vel.v_bp[2]),
        sum_abs_eth=a.sum_abs_eth + w * jnp.abs(e_th),
        max_abs_eth=jnp.where(live, jnp.maximum(a.max_abs_eth, jnp.abs(e_th)), a.max_abs_eth),
        n_sat_dp=a.n_sat_dp + w * (jnp.abs(u.delta) >= k.delta_max * (1.0 - 1e-6)),
        n_sat_mma=a.n_sat_mma + w * (jnp.abs(x[9]) >= c.r_max * (1.0 - 1e-6)),
        last_out_dive=jnp.where(live & in_dive & outside, t, a.last_out_dive),
        last_out_rise=jnp.where(live & in_rise & outside, t, a.last_out_rise),
    )
    keep = lambda new, old: jnp.where(diverged, old, new)  # noqa: E731
    x_next = tuple(keep(n, o) for n, o in zip(x_new, x))
    cs_next = ctl.ControllerState(*(keep(n, o) for n, o in zip(cs_next, carry.cs)))
    new_carry = Carry(carry.k + 1, x_next, cs_next, acc, diverged,
                      jnp.where(newly, t, carry.t_diverged))
    return new_carry, Observation(t, x, m, carry.cs, out, u)


def _finalise(carry: Carry, last_sample, params: Params, consts: Consts, opts: Options):
    a = carry.acc
    sp = params.scenario
    dt = opts.dt
    t_end = opts.n_steps * dt
    n = jnp.maximum(a.n, 1.0)
    ch = dict(zip(TRACE_CHANNELS, last_sample))
    dive_end = jnp.minimum(sp.t_rise, t_end)

    def settling(last_out, start, end):
        never_left = last_out < start
        unsettled = last_out >= end - 1.5 * dt
        ts = jnp.where(never_left, 0.0, last_out + dt - start)
        return jnp.where(unsettled | (start >= end) | carry.diverged, jnp.nan, ts)

    return {
        "max_abs_e_z": a.max_abs_ez,
        "mean_abs_e_z": a.sum_abs_ez / n,
        "rms_e_z": jnp.sqrt(a.sum_sq_ez / n),
        "ise_e_z": a.sum_sq_ez * dt,
        "final_e_z": ch["e_z"],
        "final_z": ch["z"],
        "settling_dive_s": settling(a.last_out_dive, sp.t_dive, dive_end),
        "settling_rise_s": settling(a.last_out_rise, sp.t_rise, t_end),
        "max_abs_theta_deg": a.max_abs_theta * RAD2DEG,
        "final_theta_deg": ch["theta_deg"],
        "mean_abs_e_theta_deg": a.sum_abs_eth / n * RAD2DEG,
        "max_abs_e_theta_deg": a.max_abs_eth * RAD2DEG,
        "final_zdot": ch["zdot"],
        "max_abs_r_px": a.max_abs_rpx,
        "mean_dp_drag": a.sum_dp_drag / n,
        "mean_thrust": a.sum_thrust / n,
        "mma_work": a.mma_work,
        "dp_saturated_s": a.n_sat_dp * dt,
        "mma_saturated_s": a.n_sat_mma * dt,
        "diverged": carry.diverged,
        "t_diverged": carry.t_diverged,
    }


def _time_loop(params: Params, consts: Consts, carry: Carry, opts: Options, stacked=False):
    """The horizon from `carry`: (carry at t_end, the TRACE_CHANNELS samples). The leaves of
    params, consts and carry (but the step index) are scalars for one run (`simulate`) or (B,)
    arrays for a batch (`simulate_batch`): every op of the step is elementwise, so the same code
    serves both.

    The samples are a tuple of the channels, each (n_samples + 1, *batch), or with `stacked`
    ONE array (n_samples + 1, len(TRACE_CHANNELS), *batch). A batch stacks them: the scan then
    writes each sample as one contiguous block instead of 27 (B,) rows, which LLVM had unrolled
    into one 5 400-instruction basic block (27 x 64 vector copies) of the time-loop kernel;
    with the stack that kernel has ~20 000 instructions instead of ~28 000 and compiles ~20 %
    faster (benchmarks/throughput.py).
    """
    inner, n_samples = opts.steps_per_sample, opts.n_samples
    like = carry.x[12]
    # every channel is a float of the run's dtype (t included), shaped like the state
    n_ch = len(TRACE_CHANNELS)
    if stacked:
        no_sample = jnp.zeros((n_ch,) + jnp.shape(like), opts.jnp_dtype)
    else:
        no_sample = (dyn.batched_zero(like, opts.jnp_dtype),) * n_ch

    def channels(obs):
        values = [jnp.broadcast_to(v, jnp.shape(like)).astype(opts.jnp_dtype) for v in sample(obs)]
        return jnp.stack(values) if stacked else tuple(values)

    def block(cr, j):
        # Block j runs the steps from t_j = j output_every_s to t_j+1 and keeps the sample the
        # first of them computes (its pre-step observation, at t_j). The last block
        # (j = n_samples) only observes t_end: it runs one step (k = n_steps), which computes
        # the sample and, by `step`'s own rule, neither counts in the metrics nor flags
        # divergence. So the step (measurement and controller included) is traced and compiled
        # ONCE: a separate observation of the carry was a second copy of the measurement and
        # controller in the compiled loop. Reverting the carry of the last block with a select
        # instead made LLVM unroll the (B,)-wide copies into one 15 000-instruction block
        # (compile 2x). The inner loop is a while loop of 1 or `inner` trips (j is a scan index,
        # unbatched): a scan over `inner` steps with a cond that skipped the last block's
        # steps made XLA copy the whole carry after that cond, every step (65 copies of (B,)).
        n_steps = jnp.where(j == n_samples, 1, inner)

        def one_step(i, state):
            c, obs = step(state[0], params, consts, opts)
            # the channels are computed in the branch: once per sample, not per step
            return c, jax.lax.cond(i == 0, lambda: channels(obs), lambda: state[1])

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
    trace = dict(zip(TRACE_CHANNELS, samples))
    last = tuple(s[-1] for s in samples)
    metrics = _finalise(carry, last, params, consts, opts)
    return trace, metrics


def _with_flag(consts: Consts, flag) -> Consts:
    return consts._replace(plant=consts.plant._replace(damping_vehicle_rows_only=flag))


# The step index is one scalar for the whole batch (it is the stages' unbatched predicate).
_CARRY_AXES = Carry(None, 0, 0, 0, 0, 0)


def _prepare_staged(index_and_params, opts: Options) -> Consts:
    """prepare of one run with its shared intermediates staged (`make_stage(index >= 0)`: the
    index is the run's position in `simulate_batch`'s loop over runs, so never negative); the
    Python flag of Plant is None (see simulate_batch). In that loop's scalar code XLA otherwise
    copied the block inverse's chain into each of the 63 entries of K^-1 and the compliance
    (the module's HLO ops after fusion 3,116 -> 9,341 and its HLO passes 0.82 -> 1.18 s in one
    2-device compile; staged: 3,070 ops)."""
    index, params = index_and_params
    return _with_flag(prepare(params, opts, make_stage(index >= 0)), None)


def _dependent_outputs(fn, example, varying):
    """(fn's closed jaxpr at `example`, fn's output tree, per output leaf whether it depends on
    a leaf of `example` marked in `varying` (flat, in leaf order)): a dataflow pass over the
    jaxpr (conservative: an equation's outputs depend on all its inputs)."""
    closed, out_shape = jax.make_jaxpr(fn, return_shape=True)(example)
    dep = {v: bool(b) for v, b in zip(closed.jaxpr.invars, varying)}
    for eqn in closed.jaxpr.eqns:
        d = any(dep.get(v, False) for v in eqn.invars if not isinstance(v, jax_core.Literal))
        for v in eqn.outvars:
            dep[v] = d
    return closed, jax.tree_util.tree_structure(out_shape), [
        not isinstance(v, jax_core.Literal) and dep.get(v, False) for v in closed.jaxpr.outvars]


def _consts_by_run(closed, c_dep, leaves, varying) -> list:
    """The leaves of the batch's Consts: `closed` (the jaxpr of `_prepare_staged`, flat inputs
    (index, *params leaves)) evaluated in a loop over the runs. The constants that depend on a
    varying leaf (c_dep) are stacked per run, (B,); the others come out of the loop once, as
    scalars (its carry: equal in every run, the value of the last).

    Why a loop over runs of scalar code, not a vmap: vmapped, each of the ~140 constants was its
    own (B,)-wide kernel outside the time loop, a separate LLVM module (~100 modules of ~20 ms,
    serial emission before them, and the time loop's module queued behind some of them); the
    loop is ONE kernel. The shared leaves enter the loop through a select on the run index, so
    that XLA does not hoist the shared constants out of it (loop-invariant code motion), back
    into one kernel each. Results equal the vmap's to rounding: XLA rounds a few constants of
    the scalar code differently (1 ulp, e.g. I_yy, theta_max_mma; tests/test_batch_lanes.py).
    Compile of the batched simulate (12 interleaved A/B pairs over four
    block shapes and dtypes): XLA's CPU time 12-36 % less in 11 of the 12 pairs (3 % more in
    one), trace + lowering + XLA wall time shorter in 10 of them; LLVM modules 115 -> 33 (1
    device, all leaves varying), 112 -> 29 (2 devices, a sweep's layout).
    """
    prep_flat = jax_core.jaxpr_as_fun(closed)
    outvars = closed.jaxpr.outvars
    # literal outputs are known at trace time (c_dep is False for them); the others are shared
    shared_out = [not d and not isinstance(v, jax_core.Literal) for v, d in zip(outvars, c_dep)]
    rows_b = [x for x, v in zip(leaves, varying) if v]

    def one_run(shared, xs):
        i, rows = xs
        it = iter(rows)
        # always x; tests/test_batch_blocks.py guards that XLA does not see through it
        args = [next(it) if v else jnp.where(i >= 0, x, jnp.zeros_like(x))
                for x, v in zip(leaves, varying)]
        outs = prep_flat(i, *args)
        return ([o for o, sh in zip(outs, shared_out) if sh],
                [o for o, d in zip(outs, c_dep) if d])

    init = [jnp.zeros(a.shape, a.dtype) for a, sh in zip(closed.out_avals, shared_out) if sh]
    shared, per_run = jax.lax.scan(
        one_run, init, (jnp.arange(rows_b[0].shape[0], dtype=jnp.int32), rows_b))
    shared, per_run = iter(shared), iter(per_run)
    return [next(per_run) if d else next(shared) if sh else v.val
            for v, d, sh in zip(outvars, c_dep, shared_out)]


def simulate_batch(params_b: Params, opts: Options, varying: tuple | None = None):
    """`jax.vmap(simulate)` over the leading axis of params_b (the trace stacked, see below),
    computed without batching the time loop: the per-run constants (`prepare`) are computed in
    a loop over the runs (`_consts_by_run`), `initial_carry` and the metrics are vmapped, and
    the step runs on (B,) arrays as they are (`_time_loop`).

    `varying` (static; one bool per leaf of Params, in `jax.tree_util` leaf order, or None for
    all): the leaves marked False are the same for every run and are passed WITHOUT the batch
    axis; the per-run constants that depend only on them stay scalars in the time loop (one
    value for the batch instead of a (B,) array read every step: +35 % sim-steps/s on one
    device with three varying leaves, 1.33x in float64 on two devices in
    benchmarks/throughput.py's "sweep2" row when it was added; with the LLVM options of
    xla_defaults, in an interleaved A/B of the same 4096 runs: 1.09-1.41x in float64,
    1.08-1.21x in float32). At least one leaf must vary (it gives the batch size);
    `batch.py` keeps `scenario.z0` batched for that. Results equal the all-batched ones to
    rounding (XLA folds the shared constants differently: 2e-14 in depth over 60 s).

    Why the time loop is not vmapped: vmap of the scan traces the step, then re-traces the
    traced step once per cond around it to batch it (jax's cond batching rule batches each
    branch twice); tracing the step directly on (B,) arrays does it once: 2 devices, 512 runs,
    trace 1.48 -> 0.82 s (0.63 s with the single-trace stages of `stages.make_stage`;
    benchmarks/throughput.py counts the trace in the compile time).

    Returns (samples, metrics): samples is ONE array (B, len(TRACE_CHANNELS), n_samples + 1)
    (`trace_dict` names its channels: the trace of vmap(simulate)), metric leaves are (B,).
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
    flag = opts.damping_vehicle_rows_only
    example = jax.tree_util.tree_unflatten(treedef, [
        jax.ShapeDtypeStruct(x.shape[1:] if v else x.shape, x.dtype) for x, v in zip(leaves, varying)])
    index = jax.ShapeDtypeStruct((), jnp.int32)
    prep = functools.partial(_prepare_staged, opts=opts)
    closed, c_tree, c_dep = _dependent_outputs(prep, (index, example), (False,) + varying)
    c_axes = jax.tree_util.tree_unflatten(c_tree, [0 if d else None for d in c_dep])
    consts_b = jax.tree_util.tree_unflatten(c_tree, _consts_by_run(closed, c_dep, leaves, varying))
    consts = _with_flag(consts_b, flag)
    carry = jax.vmap(lambda p, c: initial_carry(p, _with_flag(c, flag), opts),
                     in_axes=(p_axes, c_axes), out_axes=_CARRY_AXES)(params_b, consts_b)
    carry, samples = _time_loop(params_b, consts, carry, opts, stacked=True)
    last = tuple(samples[-1])  # the channels at t_end, each (B,)
    metrics = jax.vmap(lambda cr, ls, p, c: _finalise(cr, ls, p, _with_flag(c, flag), opts),
                       in_axes=(_CARRY_AXES, 0, p_axes, c_axes))(carry, last, params_b, consts_b)
    # one (B, channels, samples) array: 27 outputs would be 27 more kernels to compile
    return jnp.transpose(samples, (2, 1, 0)), metrics


def trace_dict(samples) -> dict:
    """`simulate_batch`'s samples (B, len(TRACE_CHANNELS), n_samples + 1) as the trace of
    `simulate`: channel name -> (B, n_samples + 1) (views when samples is a NumPy array)."""
    return {name: samples[:, c] for c, name in enumerate(TRACE_CHANNELS)}
