"""Online metrics: accumulated in the time loop's carry over every counted step, finalised at t_end.

A step counts while the run is alive and before t_end (`rollout.step`); e_z = z_d - z with z_d
the reference-model output. `METRICS` names the outputs of `finalise` (the columns of
summary.parquet), each () per run. `lost_depth`: max |e_z| over the counted steps beyond
`scenario.max_depth_error` (a run that is alive but far off its depth, beside `diverged`);
`t_lost_depth`: the first counted step's time with |e_z| beyond it (NaN when never, so finite
exactly where lost_depth; NaN too with an infinite bound, whose switch `depth_loss_time` is off
and leaves the accumulator out of the loop).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import MANOEUVRES, HeadingLaw, Options, Reference
from mmauv_jax.config.params import Params
from mmauv_jax.control.controller import ControlOutput, Gains
from mmauv_jax.model import remus100
from mmauv_jax.model.dynamics import Controls, Measurement, Plant
from mmauv_jax.model.state import PlantState
from mmauv_jax.sim.trace import RAD2DEG, Sample

METRICS = (
    "max_abs_e_z", "mean_abs_e_z", "rms_e_z", "ise_e_z", "final_e_z", "final_z",
    "settling_dive_s", "settling_rise_s", "max_abs_theta_deg", "final_theta_deg",
    "mean_abs_e_theta_deg", "max_abs_e_theta_deg", "final_zdot", "max_abs_r_px",
    "mean_dp_drag", "mean_thrust", "mma_work", "dp_saturated_s", "mma_saturated_s",
    "diverged", "t_diverged", "lost_depth",
    # heading loop (control/heading.py; NaN without the law that defines them)
    "final_psi_err_deg", "max_abs_cross_track", "mean_abs_cross_track", "max_abs_rudder_deg",
    # actuator use: the moving-mass motor along the rail, the plane rate, time at limits
    "max_abs_tau_p", "mean_abs_tau_p", "max_abs_v_px", "max_mma_power_W", "mean_mma_power_W",
    "mma_energy_J", "max_abs_delta_rate_deg_s", "mean_abs_delta_rate_deg_s",
    "mma_force_limit_s", "mma_speed_limit_s", "dp_rate_limit_s", "thrust_limit_s",
    "t_lost_depth",
    # standard manoeuvres (control/manoeuvres.py; NaN for any other scenario.reference)
    "advance_m", "transfer_m", "tactical_diameter_m", "overshoot1_deg", "overshoot2_deg",
    "track_error_rms_m", "track_error_max_m",
)


class Acc(NamedTuple):
    """Online metric accumulators, each () per run (float, in the run's dtype)."""

    n: jax.Array  # counted steps
    sum_abs_ez: jax.Array  # m
    sum_sq_ez: jax.Array  # m^2
    max_abs_ez: jax.Array  # m
    max_abs_theta: jax.Array  # rad
    max_abs_rpx: jax.Array  # m
    sum_dp_drag: jax.Array  # N
    sum_thrust: jax.Array  # N
    mma_work: jax.Array  # J: sum |tau_p . v_bp| dt
    sum_abs_eth: jax.Array  # rad: |theta_d - theta|
    max_abs_eth: jax.Array  # rad
    n_sat_dp: jax.Array  # steps with the planes at their limit
    n_sat_mma: jax.Array  # steps with the mass at an end stop
    last_out_dive: jax.Array  # s: last time outside the settling band in the dive (-1: never)
    last_out_rise: jax.Array  # s: the same in the rise
    max_abs_ey: jax.Array  # m: cross-track error of los / ilos (unchanged without them)
    sum_abs_ey: jax.Array  # m
    max_abs_rudder: jax.Array  # rad (unchanged without rudder)
    max_abs_taup: jax.Array  # N: |tau_p,x|, the motor force along the rail
    sum_abs_taup: jax.Array  # N
    max_abs_vpx: jax.Array  # m/s: |v_bp,x|
    max_power: jax.Array  # W: |tau_p,x v_bp,x| / vehicle.mma_efficiency (electrical)
    energy: jax.Array  # J: sum of that power times dt
    max_abs_ddelta: jax.Array  # rad/s: |delta_k - delta_k-1| / dt
    sum_abs_ddelta: jax.Array  # rad/s
    n_lim_force: jax.Array  # steps with |tau_p,x| at vehicle.mma_force_max
    n_lim_speed: jax.Array  # steps with |v_bp,x| at vehicle.mma_speed_max
    n_lim_rate: jax.Array  # steps with the plane rate at vehicle.dp_rate_max_deg
    n_lim_thrust: jax.Array  # steps with the thrust at vehicle.thrust_min or thrust_max
    t_lost: jax.Array | None = None  # s: first time |e_z| > max_depth_error (-1: not yet; None: off)
    man: ManoeuvreAcc | None = None  # the standard manoeuvres' figures (None: other references)


class ManoeuvreAcc(NamedTuple):
    """Figures of a standard manoeuvre, each () per run (control/manoeuvres.py)."""

    advance: jax.Array  # m: advance at 90 deg heading change (NaN until reached)
    transfer: jax.Array  # m: transfer at 90 deg
    tactical: jax.Array  # m: transfer at 180 deg, the tactical diameter
    overshoot1: jax.Array  # rad: max heading change beyond the switching angle after reversal 1
    overshoot2: jax.Array  # rad: the same, to the other side, after reversal 2 (-inf: not yet)
    sum_sq_track: jax.Array  # m^2: survey track error squared, summed over the counted steps
    max_track: jax.Array  # m


def initial_acc(zero, opts: Options | None = None) -> Acc:
    """The accumulators before the first step; `zero` is batched like the run (batched_zero);
    `opts` adds the manoeuvre figures where scenario.reference is a standard manoeuvre."""
    t_lost = zero - 1.0 if opts is not None and opts.depth_loss_time else None
    acc = Acc(*(zero,) * 13, zero - 1.0, zero - 1.0, zero, zero, zero, *(zero,) * 11, t_lost)
    if opts is not None and opts.reference in MANOEUVRES:
        acc = acc._replace(man=ManoeuvreAcc(*(zero + jnp.nan,) * 3, *(zero - jnp.inf,) * 2, zero, zero))
    return acc


def _manoeuvre_figures(a: ManoeuvreAcc, live, w, mo, k: Gains) -> ManoeuvreAcc:
    """The figures after the step: first crossings of 90 / 180 deg (turning circle), peaks after
    the first two reversals (zig-zag), the survey's track error."""
    if mo.track_error is not None:
        return a._replace(sum_sq_track=a.sum_sq_track + w * mo.track_error**2,
                          max_track=jnp.where(live, jnp.maximum(a.max_track, mo.track_error), a.max_track))
    at90 = live & mo.started & (mo.dpsi >= 0.5 * jnp.pi) & jnp.isnan(a.advance)
    at180 = live & mo.started & (mo.dpsi >= jnp.pi) & jnp.isnan(a.tactical)
    a = a._replace(advance=jnp.where(at90, mo.advance, a.advance),
                   transfer=jnp.where(at90, mo.transfer, a.transfer),
                   tactical=jnp.where(at180, mo.transfer, a.tactical))
    if mo.n_switch is not None:
        beyond = mo.dpsi - k.man.zz_heading
        a = a._replace(
            overshoot1=jnp.where(live & (mo.n_switch == 1.0), jnp.maximum(a.overshoot1, beyond), a.overshoot1),
            overshoot2=jnp.where(live & (mo.n_switch == 2.0),
                                 jnp.maximum(a.overshoot2, -mo.dpsi - k.man.zz_heading), a.overshoot2))
    return a


def _first_loss(a: Acc, live, t, e, sp):
    """t_lost after the step at t: t where it is the first counted step with |e_z| beyond the bound."""
    if a.t_lost is None:  # static: switched off, nothing in the loop
        return None
    return jnp.where(live & (a.t_lost < 0) & (jnp.abs(e) > sp.max_depth_error), t, a.t_lost)


def _at_limit(value, limit):
    """value >= limit to a relative 1e-6 (never for an infinite limit)."""
    return value >= limit * (1.0 - 1e-6)


def _thrust(u: Controls, m: Measurement, c: Plant):
    """Thrust along x_b, N: the thruster force F_u, or for the REMUS (whose F_u is 0: the
    propeller is in the plant) the propeller's (1 - t) T from the applied rpm (Fossen 2021 §9.1)."""
    if u.rpm is None:  # static: the thesis's thruster
        return u.thrust
    v = m.vel.nu1
    speed = jnp.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])  # as the plant's and the trace's
    return c.remus.thrust_factor * remus100.propeller(c.remus, u.rpm, speed)[0]


def accumulate(a: Acc, live, t, x: PlantState, m: Measurement, u: Controls, out: ControlOutput,
               c: Plant, k: Gains, sp, dt, vp, delta_prev, opts: Options) -> Acc:
    """The accumulators after the step at t_k (counted where `live`, else unchanged); `vp` (the
    vehicle params: limits, efficiency) and `delta_prev` (plane angle of the step before, rad)
    feed the actuator-use accumulators; a time-at-limit counter runs only where `opts` switches
    its model on (off, the limit is infinite and the counter stays 0: no work per step).
    The parts trace in this order (the step's quantities, heading, actuator use, then Acc's
    fields in order): moving a call reorders the operations of the compiled program."""
    q = _step_quantities(live, t, x, out, u, sp)
    heading = _heading_fields(a, live, q.w, out, u)
    use = _actuator_use(u, m, vp, dt, delta_prev)
    return Acc(
        **_depth_pitch_effort_fields(a, live, t, q, x, m, u, c, k, dt),
        **heading,
        **_mma_and_rate_fields(a, live, q.w, use, dt),
        **_limit_counts(a, q.w, use, u, vp, opts),
        t_lost=_first_loss(a, live, t, q.e, sp),
        man=None if a.man is None else _manoeuvre_figures(a.man, live, q.w, out.man, k),
    )


class _Step(NamedTuple):
    """The step's quantities the accumulators share, each () per run."""

    e: jax.Array  # m: e_z = z_d - z
    theta: jax.Array  # rad
    e_th: jax.Array  # rad: theta_d - theta
    dp_drag: jax.Array  # N: the planes' drag, q_dp delta^2 (mean_dp_drag)
    in_dive: jax.Array  # bool: t_dive <= t < t_rise
    in_rise: jax.Array  # bool: t >= t_rise
    outside: jax.Array  # bool: |z - z_ref| beyond scenario.settle_band
    w: jax.Array  # 1.0 where the step counts (`live`), else 0.0


def _step_quantities(live, t, x: PlantState, out: ControlOutput, u: Controls, sp) -> _Step:
    """The depth and pitch errors, plane drag, the dive / rise phase and settling band at t (s)."""
    e = out.e_z
    theta = x.theta
    e_th = out.theta_d - theta
    dp_drag = out.q_dp * u.delta**2
    in_dive = (t >= sp.t_dive) & (t < sp.t_rise)
    in_rise = t >= sp.t_rise
    outside = jnp.abs(x.z - out.z_ref) > sp.settle_band
    return _Step(e, theta, e_th, dp_drag, in_dive, in_rise, outside, live.astype(e.dtype))


def _running_max(live, old, new):
    """max(old, new) where the step counts, else old."""
    return jnp.where(live, jnp.maximum(old, new), old)


def _heading_fields(a: Acc, live, w, out: ControlOutput, u: Controls) -> dict:
    """Cross-track error |e_y| (m; los / ilos) max and sum, and max |rudder| (rad); static:
    without a heading law / rudder they pass through the loop unchanged."""
    max_abs_ey, sum_abs_ey, max_abs_rudder = a.max_abs_ey, a.sum_abs_ey, a.max_abs_rudder
    if out.heading is not None:
        abs_ey = jnp.abs(out.heading.e_y)
        max_abs_ey = _running_max(live, a.max_abs_ey, abs_ey)
        sum_abs_ey = a.sum_abs_ey + w * abs_ey
    if u.delta_rudder is not None:
        max_abs_rudder = _running_max(live, a.max_abs_rudder, jnp.abs(u.delta_rudder))
    return dict(max_abs_ey=max_abs_ey, sum_abs_ey=sum_abs_ey, max_abs_rudder=max_abs_rudder)


class _Use(NamedTuple):
    """The actuators' use in the step, each () per run."""

    tau_x: jax.Array  # N: |tau_p,x|, the motor force along the rail
    v_x: jax.Array  # m/s: |v_bp,x|
    power: jax.Array  # W: |tau_p,x v_bp,x| / vehicle.mma_efficiency (electrical)
    ddelta: jax.Array  # rad/s: |delta_k - delta_k-1| / dt


def _actuator_use(u: Controls, m: Measurement, vp, dt, delta_prev) -> _Use:
    """The moving-mass motor's force, speed and electrical power, and the plane rate (dt s,
    delta_prev rad)."""
    tau_x, v_x = jnp.abs(u.tau_p[0]), jnp.abs(m.vel.v_bp[0])
    power = tau_x * v_x / vp.mma_efficiency
    ddelta = jnp.abs(u.delta - delta_prev) * (1.0 / dt)
    return _Use(tau_x, v_x, power, ddelta)


def _depth_pitch_effort_fields(a: Acc, live, t, q: _Step, x: PlantState, m: Measurement,
                               u: Controls, c: Plant, k: Gains, dt) -> dict:
    """Counted steps; |e_z| sum, e_z^2 sum and max; max |theta| and |r_px|; the plane drag,
    thrust and moving-mass work |tau_p . v_bp| dt (J) sums; |theta_d - theta| sum and max; the
    steps at the plane and rail limits; the last time t (s) outside the settling band in the
    dive and in the rise."""
    e, w = q.e, q.w
    return dict(
        n=a.n + w,
        sum_abs_ez=a.sum_abs_ez + w * jnp.abs(e),
        sum_sq_ez=a.sum_sq_ez + w * e * e,
        max_abs_ez=_running_max(live, a.max_abs_ez, jnp.abs(e)),
        max_abs_theta=_running_max(live, a.max_abs_theta, jnp.abs(q.theta)),
        max_abs_rpx=_running_max(live, a.max_abs_rpx, jnp.abs(x.r_px)),
        sum_dp_drag=a.sum_dp_drag + w * q.dp_drag,
        sum_thrust=a.sum_thrust + w * _thrust(u, m, c),
        mma_work=a.mma_work + w * dt * jnp.abs(
            u.tau_p[0] * m.vel.v_bp[0] + u.tau_p[1] * m.vel.v_bp[1] + u.tau_p[2] * m.vel.v_bp[2]),
        sum_abs_eth=a.sum_abs_eth + w * jnp.abs(q.e_th),
        max_abs_eth=_running_max(live, a.max_abs_eth, jnp.abs(q.e_th)),
        n_sat_dp=a.n_sat_dp + w * (jnp.abs(u.delta) >= k.delta_max * (1.0 - 1e-6)),
        n_sat_mma=a.n_sat_mma + w * (jnp.abs(x.r_px) >= c.r_max * (1.0 - 1e-6)),
        last_out_dive=jnp.where(live & q.in_dive & q.outside, t, a.last_out_dive),
        last_out_rise=jnp.where(live & q.in_rise & q.outside, t, a.last_out_rise),
    )


def _mma_and_rate_fields(a: Acc, live, w, use: _Use, dt) -> dict:
    """Max and sum of the motor force (N), max rail speed (m/s), max power (W) and energy (J),
    max and sum of the plane rate (rad/s)."""
    return dict(
        max_abs_taup=_running_max(live, a.max_abs_taup, use.tau_x),
        sum_abs_taup=a.sum_abs_taup + w * use.tau_x,
        max_abs_vpx=_running_max(live, a.max_abs_vpx, use.v_x),
        max_power=_running_max(live, a.max_power, use.power),
        energy=a.energy + w * dt * use.power,
        max_abs_ddelta=_running_max(live, a.max_abs_ddelta, use.ddelta),
        sum_abs_ddelta=a.sum_abs_ddelta + w * use.ddelta,
    )


def _limit_counts(a: Acc, w, use: _Use, u: Controls, vp, opts: Options) -> dict:
    """Steps at the motor force, rail speed, plane rate and thrust limits, each counted only
    where `opts` switches its model on (static)."""

    def count(on, n, at):
        return n + w * at() if on else n

    return dict(
        n_lim_force=count(opts.mma_force_limit, a.n_lim_force, lambda: _at_limit(use.tau_x, vp.mma_force_max)),
        n_lim_speed=count(opts.mma_speed_limit, a.n_lim_speed, lambda: _at_limit(use.v_x, vp.mma_speed_max)),
        n_lim_rate=count(opts.dp_servo, a.n_lim_rate,
                         lambda: _at_limit(use.ddelta, jnp.deg2rad(vp.dp_rate_max_deg))),
        n_lim_thrust=count(opts.thrust_limit, a.n_lim_thrust, lambda: _at_limit(u.thrust, vp.thrust_max)
                           | _at_limit(-u.thrust, -vp.thrust_min)),
    )


def finalise(a: Acc, diverged, t_diverged, last: Sample, params: Params, opts: Options) -> dict:
    """The METRICS of one run from its accumulators, divergence flag and time, and its last
    sample (t_end)."""
    sp = params.scenario
    dt = opts.dt
    t_end = opts.n_steps * dt
    n = jnp.maximum(a.n, 1.0)
    dive_end = jnp.minimum(sp.t_rise, t_end)

    def settling(last_out, start, end):
        never_left = last_out < start
        unsettled = last_out >= end - 1.5 * dt
        ts = jnp.where(never_left, 0.0, last_out + dt - start)
        return jnp.where(unsettled | (start >= end) | diverged, jnp.nan, ts)

    return {
        "max_abs_e_z": a.max_abs_ez,
        "mean_abs_e_z": a.sum_abs_ez / n,
        "rms_e_z": jnp.sqrt(a.sum_sq_ez / n),
        "ise_e_z": a.sum_sq_ez * dt,
        "final_e_z": last.e_z,
        "final_z": last.z,
        "settling_dive_s": settling(a.last_out_dive, sp.t_dive, dive_end),
        "settling_rise_s": settling(a.last_out_rise, sp.t_rise, t_end),
        "max_abs_theta_deg": a.max_abs_theta * RAD2DEG,
        "final_theta_deg": last.theta_deg,
        "mean_abs_e_theta_deg": a.sum_abs_eth / n * RAD2DEG,
        "max_abs_e_theta_deg": a.max_abs_eth * RAD2DEG,
        "final_zdot": last.zdot,
        "max_abs_r_px": a.max_abs_rpx,
        "mean_dp_drag": a.sum_dp_drag / n,
        "mean_thrust": a.sum_thrust / n,
        "mma_work": a.mma_work,
        "dp_saturated_s": a.n_sat_dp * dt,
        "mma_saturated_s": a.n_sat_mma * dt,
        "diverged": diverged,
        "t_diverged": t_diverged,
        # from the max over the counted steps, exact; no per-step work (the step is unchanged)
        "lost_depth": a.max_abs_ez > sp.max_depth_error,
        "max_abs_tau_p": a.max_abs_taup,
        "mean_abs_tau_p": a.sum_abs_taup / n,
        "max_abs_v_px": a.max_abs_vpx,
        "max_mma_power_W": a.max_power,
        "mean_mma_power_W": a.energy / (n * dt),
        "mma_energy_J": a.energy,
        "max_abs_delta_rate_deg_s": a.max_abs_ddelta * RAD2DEG,
        "mean_abs_delta_rate_deg_s": a.sum_abs_ddelta / n * RAD2DEG,
        "mma_force_limit_s": a.n_lim_force * dt,
        "mma_speed_limit_s": a.n_lim_speed * dt,
        "dp_rate_limit_s": a.n_lim_rate * dt,
        "thrust_limit_s": a.n_lim_thrust * dt,
        **heading_metrics(a, last, n, opts),
        "t_lost_depth": (jnp.nan + 0.0 * a.n if a.t_lost is None
                         else jnp.where(a.t_lost >= 0, a.t_lost, jnp.nan)),
        **manoeuvre_metrics(a, n, opts),
    }


def manoeuvre_metrics(a: Acc, n, opts: Options) -> dict:
    """advance, transfer, tactical diameter (turning circle), overshoot angles (zig-zag), track
    error (survey); NaN where the reference does not define them (static) or never got there."""
    nan = jnp.nan + 0.0 * a.n
    r = opts.reference
    mo = a.man
    turn = r == Reference.TURNING_CIRCLE
    peak = lambda v: jnp.where(jnp.isfinite(v), v * RAD2DEG, jnp.nan)  # noqa: E731
    return {
        "advance_m": mo.advance if turn else nan,
        "transfer_m": mo.transfer if turn else nan,
        "tactical_diameter_m": mo.tactical if turn else nan,
        "overshoot1_deg": peak(mo.overshoot1) if r == Reference.ZIGZAG else nan,
        "overshoot2_deg": peak(mo.overshoot2) if r == Reference.ZIGZAG else nan,
        "track_error_rms_m": jnp.sqrt(mo.sum_sq_track / n) if r == Reference.SURVEY else nan,
        "track_error_max_m": mo.max_track if r == Reference.SURVEY else nan,
    }


def heading_metrics(a: Acc, last: Sample, n, opts: Options) -> dict:
    """final_psi_err_deg (wrapped psi_d - psi at t_end), the cross-track and rudder figures; NaN
    where the run has no heading law, path law or rudder (static)."""
    nan = jnp.nan + 0.0 * a.n
    has_law = opts.heading_law != HeadingLaw.NONE
    on_path = opts.heading_law in (HeadingLaw.LOS, HeadingLaw.ILOS)
    err = jnp.remainder(last.psi_d_deg - last.psi_deg + 180.0, 360.0) - 180.0
    return {
        "final_psi_err_deg": err if has_law else nan,
        "max_abs_cross_track": a.max_abs_ey if on_path else nan,
        "mean_abs_cross_track": a.sum_abs_ey / n if on_path else nan,
        "max_abs_rudder_deg": a.max_abs_rudder * RAD2DEG if opts.rudder else nan,
    }
