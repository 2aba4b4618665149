"""The full controller of ch. 3-4: surge PI, depth law, MMA and dive-plane laws, theta_max.

Sampled at dt with zero-order hold: `control_step` reads the state at t_k, returns the actuator
inputs held over [t_k, t_k + dt) and the controller states at t_k+1 (forward Euler, as the
thesis's MATLAB loop and Fossen's refModel3).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.config.options import (
    MANOEUVRES,
    Actuation,
    DepthLaw,
    DivePlaneLaw,
    HeadingLaw,
    MmaGainMass,
    PitchLaw,
    Reference,
    ThetaMaxForm,
    unknown,
)
from mmauv_jax.control import (
    actuators,
    allocation,
    depth,
    diveplane,
    glide,
    governor,
    heading,
    manoeuvres,
    mma,
    pvs_autopilot,
    remus_inputs,
    replay_step,
    sensors,
    surge,
)
from mmauv_jax.control.pitch_limit import theta_max_constants, theta_max_step
from mmauv_jax.control.reference import reference_step
from mmauv_jax.control.saturation import saturate
from mmauv_jax.model.dynamics import Controls, Measurement, Plant
from mmauv_jax.model.hydrodynamics import dive_plane_pressure
from mmauv_jax.model.kinematics import gravity_direction_body
from mmauv_jax.model.state import PlantState
from mmauv_jax.xla import vmath as vm
from mmauv_jax.xla.stages import Stage, direct


class Gains(NamedTuple):
    """Controller constants of one run, computed once outside the time loop (`gains`); each
    () per run ((B,) in a batch, or () when the batch shares it)."""

    kp_u: jax.Array  # N s/m: surge PI, eq 3.4
    ki_u: jax.Array  # N/m
    kp_mm: jax.Array  # N/m: mass PD, eq 3.19
    kd_mm: jax.Array  # N s/m
    kp_th: jax.Array  # N m/rad: dive-plane pitch PD
    kd_th: jax.Array  # N m s/rad
    theta_max_mma: jax.Array  # rad: largest pitch of the mass alone, eq 3.14
    z_int0: jax.Array  # preload value of z_int, eq 4.32
    delta_max: jax.Array  # rad
    # per-run parts of the per-step laws (computed once in `gains`, outside the time loop)
    theta_max_coef: jax.Array  # 1/N: -r_bdp,x / A_theta,max of eq 3.31-3.34
    theta_max_phase: jax.Array  # rad: phi of eq 3.33
    kp_al: jax.Array  # N m/rad: pitch PD of the weighted allocation (control/allocation.py)
    kd_al: jax.Array  # N m s/rad
    u_gov: jax.Array  # m/s: governed surge reference after the failure (eq 5.16)
    # the degree-valued settings the step uses, in rad (converted once per run, not per step)
    delta_stuck: jax.Array  # rad: failure.stuck_dp_deg
    theta_cap: jax.Array  # rad: control.theta_cap_deg
    max_pitch: jax.Array  # rad: scenario.max_pitch_deg (divergence bound of the rollout)
    pitch_amp: jax.Array  # rad: scenario.pitch_amp_deg
    pitch_omega: jax.Array  # rad/s: 2 pi / scenario.pitch_period_s
    pitch_cmd: jax.Array  # rad: scenario.pitch_cmd_deg
    delta_manual: jax.Array  # rad: manual.delta_dp_deg
    heading: heading.HeadingGains | None = None  # with vehicle.rudder only (static)
    act: actuators.ActuatorLimits | None = None  # the actuator models' constants (None: all off)
    man: manoeuvres.ManoeuvreGains | None = None  # turning_circle / zigzag only (static)
    pvs: pvs_autopilot.PvsGains | None = None  # with control.depth_law = pvs only (static)
    glide: glide.GlideGains | None = None  # the Seaglider's dive cycle only (static)


class ControllerState(NamedTuple):
    """The controller's states, each () per run."""

    u_int: jax.Array  # m: surge integrator (integral of u_ref - u), eq 3.5
    z_int: jax.Array  # depth integrator of control/depth.py (m s for z_int' = e_z)
    x_d: jax.Array  # m: reference model depth
    v_d: jax.Array  # m/s: reference model velocity
    a_d: jax.Array  # m/s^2: reference model acceleration
    delta_prev: jax.Array  # rad: plane angle applied over the last step (for F_lift, F_drag)
    heading: heading.HeadingState | None = None  # with a control.heading_law only (static)
    act: actuators.ActuatorState | None = None  # servo and thruster states (None: models off)
    sens: sensors.SensorState | None = None  # sensor drifts (None: ideal sensors)
    man: manoeuvres.ManoeuvreState | None = None  # turning_circle / zigzag only (static)
    remus: remus_inputs.RemusActState | None = None  # REMUS actuators (None: the thesis vehicle)
    pvs: pvs_autopilot.PvsState | None = None  # with control.depth_law = pvs only (static)
    glide: glide.GlideState | None = None  # the Seaglider's dive cycle only (static)


class ControlOutput(NamedTuple):
    """What the controller computed at t_k (for traces and metrics), each () per run."""

    z_ref: jax.Array  # m: raw depth reference
    z_d: jax.Array  # m: reference model depth
    e_z: jax.Array  # m: z_d - z
    theta_d: jax.Array  # rad: pitch demand
    theta_max: jax.Array  # rad: pitch limit, eq 3.34
    r_d: jax.Array  # m: mass position reference
    q_dp: jax.Array  # N/rad: dive-plane dynamic pressure times area and coefficient
    heading: heading.HeadingOutput | None = None  # with a control.heading_law only (static)
    z_meas: jax.Array | None = None  # m: measured depth (None: ideal sensors, z_meas = z)
    man: manoeuvres.ManoeuvreOutput | None = None  # what the manoeuvre's metrics need (static)


def gains(params, c: Plant, opts) -> Gains:
    cp, vp, sp = params.control, params.vehicle, params.scenario
    delta_stuck = jnp.deg2rad(params.failure.stuck_dp_deg)
    kp_u, ki_u = surge.surge_gains(vp.m_v, cp.omega_u)
    if opts.mma_gain_mass == MmaGainMass.M_P:
        mma_mass = vp.m_p
    elif opts.mma_gain_mass == MmaGainMass.M_V:
        mma_mass = vp.m_v
    else:
        raise unknown("control.mma_gain_mass", opts.mma_gain_mass)
    kp_mm, kd_mm = mma.pole_placement(mma_mass, cp.omega_mma, cp.zeta_mma)
    # dive-plane PD: pole placement on the pitch inertia including added inertia
    kp_th, kd_th = mma.pole_placement(c.inertia[1] + vp.M_qdot, cp.omega_theta, cp.zeta_theta)
    th_mma = mma.theta_max_mma(vp.m_v, vp.m_p, vp.r_max, vp.r_bg[2])
    z0 = depth.preload_value(c.weight_net, vp.thrust_nominal, cp.K_pz, cp.kappa)
    z0 = z0 if opts.preload else 0.0 * z0
    delta_max = jnp.deg2rad(vp.delta_max_deg)
    if opts.theta_max_form == ThetaMaxForm.LITERAL:
        r_ext = vp.r_max
    elif opts.theta_max_form == ThetaMaxForm.CONSISTENT:
        r_ext = -vp.r_max
    else:
        raise unknown("control.theta_max_form", opts.theta_max_form)
    if opts.actuation == Actuation.DP:
        r_ext = 0.0 * r_ext
    coef, phase = theta_max_constants(vp.m_v, vp.m_p, vp.r_bg[2], r_ext, c.r_bdp[0], c.g)
    kp_al, kd_al = mma.pole_placement(c.inertia[1] + vp.M_qdot, cp.omega_alloc, cp.zeta_alloc)
    return Gains(kp_u, ki_u, kp_mm, kd_mm, kp_th, kd_th, th_mma, z0, delta_max,
                 theta_max_coef=coef, theta_max_phase=phase, kp_al=kp_al, kd_al=kd_al,
                 u_gov=governor.governed_speed(
                     cp.u_ref, delta_stuck, cp.governor_margin,
                     vp.m_p, c.g, vp.r_max, c.rho, c.A_dp, c.C_dp, c.r_bdp[0], cp.governor_reserve),
                 delta_stuck=delta_stuck, theta_cap=jnp.deg2rad(cp.theta_cap_deg),
                 max_pitch=jnp.deg2rad(sp.max_pitch_deg), pitch_amp=jnp.deg2rad(sp.pitch_amp_deg),
                 pitch_omega=2.0 * jnp.pi / sp.pitch_period_s, pitch_cmd=jnp.deg2rad(sp.pitch_cmd_deg),
                 delta_manual=jnp.deg2rad(params.manual.delta_dp_deg),
                 heading=heading.heading_gains(params, c.inertia[2]) if opts.rudder else None,
                 act=actuators.limits(vp, opts.dt) if actuators.any_on(opts) else None,
                 man=manoeuvres.manoeuvre_gains(params) if manoeuvres.has_state(opts.reference) else None,
                 pvs=pvs_autopilot.pvs_gains(cp) if opts.depth_law == DepthLaw.PVS else None,
                 glide=glide.glide_gains(params, opts.dt) if opts.glider else None)


def initial_controller_state(k: Gains, z0, opts=None):
    """The controller states at t = 0; `opts` adds the heading, actuator and sensor states it
    switches on."""
    zero = 0.0 * z0
    hs = None
    if opts is not None and opts.heading_law != HeadingLaw.NONE:
        hs = heading.initial_heading_state(zero)
    cs = ControllerState(zero, k.z_int0 + zero, z0, zero, zero, zero, hs)
    if opts is not None and actuators.has_state(opts):
        cs = cs._replace(act=actuators.initial_state(opts, zero))
    if opts is not None and opts.sensor_noise:
        cs = cs._replace(sens=sensors.initial_state(zero, opts.imu_drift))
    if opts is not None and manoeuvres.has_state(opts.reference):
        cs = cs._replace(man=manoeuvres.initial_state(zero))
    if opts is not None and opts.remus_form is not None:
        cs = cs._replace(remus=remus_inputs.initial_state(zero))
    if opts is not None and opts.depth_law == DepthLaw.PVS:
        cs = cs._replace(pvs=pvs_autopilot.initial_state(z0, zero))
    if opts is not None and opts.glider:
        cs = cs._replace(glide=glide.initial_state(zero))
    return cs


def depth_reference(t, sp):
    """Raw depth reference of the baseline manoeuvre (DESIGN.md "Conventions"), m."""
    return jnp.where((t >= sp.t_dive) & (t < sp.t_rise), sp.z_step, 0.0 * sp.z_step)


def actuator_theta_max(actuation, c: Plant, k: Gains, m: Measurement, q_dp, form):
    """theta_max of eq 3.34 for the actuators in use, at the current relative flow.

    The mass extreme r_ext (DESIGN choice 4; `form`) is folded into the constants of
    `gains` (`theta_max_constants`); the step evaluates asin(clip(c f_dp)) + phi with
    f_dp = q_dp delta_max cos(alpha). With the mass alone f_dp = 0 and asin(0) = 0.
    """
    del form  # folded into k.theta_max_coef / k.theta_max_phase by `gains`
    if actuation == Actuation.MMA:
        return k.theta_max_phase
    if actuation in (Actuation.DP, Actuation.COMBINED, Actuation.MANUAL):
        f_dp = q_dp * k.delta_max * m.flow.ca
        return theta_max_step(f_dp, k.theta_max_coef, k.theta_max_phase)
    raise unknown("control.actuation", actuation)


def control_step(t, x: PlantState, m: Measurement, cs: ControllerState, params, c: Plant, k: Gains,
                 opts, stage: Stage = direct):
    """Controls held over [t, t + dt), next controller state, and what was computed.

    `stage` (`stages.make_stage`) evaluates theta_max, theta_d and the actuator references
    as three units, so that their transcendentals (asin, atan, tan, sin/cos of theta_d) are
    computed once per step, not once per consumer. The calls below run in the order of the
    step's operations: the traced program follows Python's order of evaluation (keep it).
    """
    v_bp, nu1, nu2 = m.vel
    zdot = -m.att.sth * nu1[0] + m.att.cth * m.att.sphi * nu1[1] + m.att.cth * m.att.cphi * nu1[2]
    if opts.glider and opts.reference != Reference.REPLAY:  # the Seaglider's dive cycle (control/glide.py)
        return glide_control_step(t, x, m, cs, c, k)
    q_dp = dive_plane_pressure(c, m.flow.U2)
    z, theta, nu1, nu2, sens_next = measured_for_laws(t, x, nu1, nu2, cs, params, opts)
    if opts.reference == Reference.REPLAY:  # open loop: the logged histories (control/replay_step.py)
        return replay_step.replay_control_step(t, x, m, cs, params, c, k, opts, sens_next)
    if opts.depth_law == DepthLaw.PVS:  # PVS's REMUS 100 autopilot replaces the laws below
        return pvs_control_step(t, x, m, z, theta, nu1, nu2, cs, params, c, k, opts, sens_next)

    stuck = t >= params.failure.stuck_from_s  # the planes stuck from failure.stuck_from_s
    thrust, e_u, thrust_next = surge_command(t, nu1[0], stuck, cs, params, k, opts)
    z_ref, e_y_path, e_z, th_max, inp = depth_loop_inputs(t, x, m, z, zdot, q_dp, thrust, cs, params,
                                                          c, k, opts, stage)
    theta_d = stage(lambda: pitch_reference(t, inp, params.control, k, opts))
    r_x, v_x = x.r_px, v_bp[0]
    r_d, delta = stage(lambda: actuator_references(t, theta_d, theta, nu2[1], r_x, q_dp, m, stuck,
                                                   params, c, k, opts))
    tau_p, delta, servo_next = actuator_chain(r_d, delta, r_x, v_x, m, stuck, cs, c, k, opts, stage)
    z_int_next, x_d, v_d, a_d = depth_states_next(z_ref, inp, cs, params.control, k, opts)
    delta_r, rudder_next, hs_next, h_out, ms_next, m_out = rudder_command(t, x, m, nu2, cs, c, k, opts)
    cs_next = ControllerState(cs.u_int + opts.dt * e_u, z_int_next, x_d, v_d, a_d, delta, hs_next,
                              act=actuators.next_state(servo_next, thrust_next, opts, rudder_next),
                              sens=sens_next, man=ms_next)
    out = control_output(x, z, z_ref, e_y_path, e_z, theta_d, th_max, r_d, q_dp, h_out, m_out, cs, opts)
    u = Controls(tau_p, thrust, delta, delta_r)
    if opts.remus_form is not None:  # REMUS rudder, stern planes and propeller (static)
        u, remus_next = remus_inputs.remus_controls(t, u, cs.remus, params, k.delta_max,
                                                    k.heading.rudder_max, opts)
        cs_next = cs_next._replace(remus=remus_next)
    return u, cs_next, out


def measured_for_laws(t, x: PlantState, nu1, nu2, cs: ControllerState, params, opts):
    """(z m, theta rad, nu1 m/s, nu2 rad/s, next sensor state) as the laws read them: the true
    state, or with opts.sensor_noise its measured z, theta, q, u (control/sensors.py; the
    sensor state None without it)."""
    z, theta = x.z, x.theta
    sens_next = None
    if opts.sensor_noise:
        step_index = jnp.round(t / opts.dt).astype(jnp.int32)
        meas, sens_next = sensors.measure(params.sensors, cs.sens, step_index, opts.dt, z, theta, nu2[1],
                                          nu1[0], opts.jnp_dtype)
        z, theta = meas.z, meas.theta
        nu1, nu2 = (meas.u,) + tuple(nu1[1:]), (nu2[0], meas.q, nu2[2])
    return z, theta, nu1, nu2, sens_next


def surge_command(t, u, stuck, cs: ControllerState, params, k: Gains, opts):
    """Thrust N held over the step, the surge error e_u m/s (the integrator's rate, with the
    anti-windup of a thrust limit) and the thruster's next state: the surge PI of eq 3.4-3.5 on
    the speed u m/s, its reference lowered by the failsafe governor once the planes are stuck
    (eq 5.16); manual.thrust with control.actuation = manual."""
    cp, mp = params.control, params.manual
    u_ref = cp.u_ref
    if opts.actuation != Actuation.MANUAL:  # k.u_gov: per-run constant, computed once in `gains`
        u_ref = jnp.where(stuck & (cp.governor > 0.5), k.u_gov, u_ref)
    if opts.actuation == Actuation.MANUAL:
        thrust, e_u = mp.thrust + 0.0 * t, 0.0 * t
    elif opts.actuation in (Actuation.DP, Actuation.MMA, Actuation.COMBINED):
        thrust, e_u = surge.surge_thrust(k.kp_u, k.ki_u, u_ref, u, cs.u_int)
        if opts.thrust_limit:
            e_u = surge.antiwindup_rate(e_u, thrust, k.act.thrust_min, k.act.thrust_max, opts.smooth)
    else:
        raise unknown("control.actuation", opts.actuation)
    thrust, thrust_next = actuators.thruster(thrust, cs.act, k.act, opts)
    return thrust, e_u, thrust_next


def depth_loop_inputs(t, x: PlantState, m: Measurement, z, zdot, q_dp, thrust, cs: ControllerState,
                      params, c: Plant, k: Gains, opts, stage: Stage):
    """The depth loop's reference and inputs at t: (raw reference z_ref m, the survey's cross-track
    error m (None off a survey), e_z = z_d - z m, theta_max rad of eq 3.34 capped at
    control.theta_cap_deg, the `depth.DepthInputs` of the laws, with the plane's drag and lift of
    the last step's angle, eq 2.101)."""
    z_ref = depth_reference(t, params.scenario)
    e_y_path = None
    if opts.reference == Reference.SURVEY:  # depth along the active leg (control/manoeuvres.py)
        z_ref, e_y_path = manoeuvres.leg_depth(x.x_n, x.y_n, cs.heading.seg, opts.waypoints)
    e_z = cs.x_d - z
    # eq 3.34 reaches 90 deg once the planes alone can hold any pitch (U_r ~ 1.6 m/s with the
    # planes only): cap it (s3.4: MMA authority and the Euler angles degrade towards 90 deg)
    th_max = stage(lambda: jnp.minimum(
        actuator_theta_max(opts.actuation, c, k, m, q_dp, opts.theta_max_form),
        k.theta_cap))
    dp_prev_drag = q_dp * cs.delta_prev**2
    dp_prev_lift = q_dp * cs.delta_prev
    inp = depth.DepthInputs(
        e_z=e_z, zdot=zdot, zdot_ref=cs.v_d, z_int=cs.z_int, theta_max=th_max, thrust=thrust,
        drag=m.hull_drag + dp_prev_drag, lift=m.hull_lift - dp_prev_lift, tau_g=c.weight_net)
    return z_ref, e_y_path, e_z, th_max, inp


def pitch_reference(t, inp: depth.DepthInputs, cp, k: Gains, opts):
    """theta_d, rad: the depth law's pitch demand (eq 4.3-4.64, control/depth.py), or the
    scenario's pitch reference (sine, constant; 0 for the open-loop step inputs)."""
    if opts.reference == Reference.PITCH_SINE:
        return k.pitch_amp * vm.sin(k.pitch_omega * t)
    if opts.reference == Reference.PITCH_CONST:
        return k.pitch_cmd + 0.0 * t
    if opts.reference == Reference.STEP_INPUT:  # open loop (control/remus_inputs.py)
        return 0.0 * t
    if opts.reference == Reference.DEPTH_STEPS or opts.reference in MANOEUVRES:
        return depth.pitch_demand(opts.depth_law, inp, cp.K_pz, cp.K_dz, cp.kappa * cp.K_pz,
                                  opts.depth_force_sign)
    raise unknown("scenario.reference", opts.reference)


def actuator_references(t, theta_d, theta, q, r_x, q_dp, m: Measurement, stuck, params, c: Plant,
                        k: Gains, opts):
    """(r_d m, delta rad) before the failure: the weighted allocation (control/allocation.py) or
    the per-actuator laws (eq 3.17 and eq 3.27 / pitch PD); q rad/s the pitch rate, r_x m the
    mass position."""
    if opts.pitch_law == PitchLaw.ALLOCATION and opts.actuation != Actuation.MANUAL:
        return allocated_references(t, theta_d, theta, q, q_dp, m, stuck, params.control, c, k, opts)
    if opts.pitch_law not in (PitchLaw.OPEN_LOOP, PitchLaw.ALLOCATION):
        raise unknown("control.pitch_law", opts.pitch_law)
    r_d = mass_position_reference(t, theta_d, params.manual, c, k, opts)
    delta = plane_angle_reference(t, theta_d, theta, q, r_x, q_dp, c, k, opts)
    return r_d, delta


def allocated_references(t, theta_d, theta, q, q_dp, m: Measurement, stuck, cp, c: Plant, k: Gains,
                         opts):
    """(r_d m, delta rad) of the weighted allocation: one pitch PD's moment split between the mass
    and the planes by U_r (control/allocation.py, restoring moment of eq 3.22-3.24); stuck
    planes: the mass takes all of it."""
    smooth = opts.smooth
    tau_d = allocation.pitch_moment_demand(theta_d, theta, q, c.m_v, c.r_bg[2], c.g,
                                           k.kp_al, k.kd_al)
    authority = diveplane.plane_authority(q_dp, c.r_bdp[0])
    use_mma = opts.actuation in (Actuation.MMA, Actuation.COMBINED)
    use_dp = opts.actuation in (Actuation.DP, Actuation.COMBINED)
    # stuck planes: the mass takes all of it (the planes' moment is a disturbance)
    weight = allocation.mma_weight(m.flow.U2, cp.alloc_u_blend) if use_dp else 1.0 + 0.0 * t
    weight = jnp.where(stuck, 1.0, weight) if use_mma else 0.0 * t
    cap_mma = c.m_p * c.g * c.r_max * m.att.cth if use_mma else 0.0 * t
    cap_dp = jnp.abs(authority) * k.delta_max if use_dp else 0.0 * t
    tau_mma, tau_dp = allocation.allocate(tau_d, weight, cap_mma, cap_dp)
    r_d = allocation.mass_position_for_moment(tau_mma, m.att.cth, c.m_p, c.g, c.r_max)
    delta = saturate(tau_dp / authority, k.delta_max, smooth) if use_dp else 0.0 * t
    return r_d, delta


def mass_position_reference(t, theta_d, mp, c: Plant, k: Gains, opts):
    """r_d, m: the moving mass's reference of eq 3.17 (saturated at theta_max,mma), manual.r_px
    (clipped to +-r_max), or 0 (dive-planes only: the mass held at the centre)."""
    if opts.actuation in (Actuation.MMA, Actuation.COMBINED):
        sat = lambda a, lim: saturate(a, lim, opts.smooth)
        return mma.mass_reference(theta_d, k.theta_max_mma, c.m_v, c.m_p, c.r_bg[2], sat)
    if opts.actuation == Actuation.MANUAL:
        return jnp.clip(mp.r_px, -c.r_max, c.r_max) + 0.0 * t
    if opts.actuation == Actuation.DP:  # dive-planes only: the mass is held at the centre
        return 0.0 * t
    raise unknown("control.actuation", opts.actuation)


def plane_angle_reference(t, theta_d, theta, q, r_x, q_dp, c: Plant, k: Gains, opts):
    """delta, rad: the dive-plane law (eq 3.27, the pitch PD or both; the moment over the plane
    authority, saturated at delta_max), manual.delta_dp_deg, or 0 (the mass alone)."""
    if opts.actuation in (Actuation.DP, Actuation.COMBINED):
        if opts.dive_plane_law not in (DivePlaneLaw.EXPLICIT, DivePlaneLaw.PD, DivePlaneLaw.PD_FF):
            raise unknown("control.dive_plane_law", opts.dive_plane_law)
        authority = diveplane.plane_authority(q_dp, c.r_bdp[0])
        moment = 0.0 * t
        if opts.dive_plane_law in (DivePlaneLaw.EXPLICIT, DivePlaneLaw.PD_FF):
            moment = moment + diveplane.restoring_moment_needed(
                theta_d, r_x, c.m_v, c.m_p, c.r_bg[2], c.g)
        if opts.dive_plane_law in (DivePlaneLaw.PD, DivePlaneLaw.PD_FF):
            moment = moment + diveplane.pd_moment(theta_d, theta, q, k.kp_th, k.kd_th)
        return saturate(moment / authority, k.delta_max, opts.smooth)
    if opts.actuation == Actuation.MANUAL:
        return k.delta_manual + 0.0 * t
    if opts.actuation == Actuation.MMA:
        return 0.0 * t
    raise unknown("control.actuation", opts.actuation)


def actuator_chain(r_d, delta, r_x, v_x, m: Measurement, stuck, cs: ControllerState, c: Plant, k: Gains,
                   opts, stage: Stage):
    """From the references to what the plant gets: (tau_p N, the mass force of eq 3.19, limited
    with opts.mma_force_limit; delta rad through the plane servo, held at failure.stuck_dp_deg
    once stuck; the servo's next angle rad, None without opts.dp_servo). r_x m, v_x m/s: the
    mass's position and velocity."""
    down = gravity_direction_body(m.att)
    tau_p = mma.mass_force(r_d, r_x, v_x, k.kp_mm, k.kd_mm, c.m_p, c.g, down)
    if opts.mma_force_limit:
        # staged (as every value with many consumers): the limited force feeds the rates of the
        # nine momenta, the metrics and the power; unstaged XLA recomputed it in each of them
        tau_p = stage(lambda: actuators.limit_mass_force(tau_p, k.act, opts.smooth))
    if opts.dp_servo:
        delta, servo_next = stage(lambda: actuators.servo(delta, cs.act, k.act, k.delta_max, opts))
    else:
        delta, servo_next = actuators.servo(delta, cs.act, k.act, k.delta_max, opts)
    delta = jnp.where(stuck, k.delta_stuck, delta)
    if opts.dp_servo:  # stuck planes override the servo: it stays where they stuck
        servo_next = jnp.where(stuck, k.delta_stuck, servo_next)
    return tau_p, delta, servo_next


def depth_states_next(z_ref, inp: depth.DepthInputs, cs: ControllerState, cp, k: Gains, opts):
    """The depth loop's states at t + dt by forward Euler: z_int (its rate of eq 4.24 / 4.38 /
    4.54-4.63, control/depth.py; held by laws without an integrator) and the reference model's
    x_d m, v_d m/s, a_d m/s^2 (eq 3.53-3.55, Fossen eq 12.14; control/reference.py)."""
    z_int_next = cs.z_int
    if (opts.reference == Reference.DEPTH_STEPS or opts.reference in MANOEUVRES) and (
            opts.depth_law in depth.LAWS_WITH_INTEGRATOR):
        rate = depth.integrator_rate(opts.z_integrator, opts.z_limiter, inp, cp.kappa,
                                     cp.lookahead, cp.zdot_ref_tol, cp.limiter_c, cp.decay_rate,
                                     k.z_int0, opts.smooth)
        z_int_next = cs.z_int + opts.dt * rate
    x_d, v_d, a_d = reference_step(cs.x_d, cs.v_d, cs.a_d, z_ref, cp.omega_ref, cp.zeta_ref,
                                   cp.v_ref_max, opts.dt)
    return z_int_next, x_d, v_d, a_d


def rudder_command(t, x: PlantState, m: Measurement, nu2, cs: ControllerState, c: Plant, k: Gains, opts):
    """The rudder (vehicle.rudder) beside the depth loop: (delta_r rad after the rudder servo, the
    servo's next angle, next heading state, HeadingOutput, next manoeuvre state, ManoeuvreOutput),
    each None where off: the manoeuvres' yaw-rate laws (control/manoeuvres.py), the heading loop
    (PID, Fossen 2021 ch. 16; LOS eq 12.87; ILOS eq 12.108; control/heading.py) or
    manual.delta_rudder_deg."""
    delta_r, hs_next, h_out, ms_next, m_out = None, None, None, None, None
    if manoeuvres.has_state(opts.reference):  # turning circle, zig-zag: the rudder is theirs
        delta_r, ms_next, m_out = manoeuvres.rudder_step(
            opts.reference, t, x, nu2[2], heading.yaw_authority(c.q_rudder * m.flow.U2, c.r_bdp[0]),
            k.heading.kp, k.heading.kd, k.heading.rudder_max, cs.man, k.man, opts.dt, opts.smooth)
    elif opts.rudder and opts.heading_law == HeadingLaw.NONE:
        delta_r = jnp.clip(k.heading.delta_manual, -k.heading.rudder_max, k.heading.rudder_max) + 0.0 * t
    elif opts.rudder:
        delta_r, hs_next, h_out = heading.heading_step(
            opts.heading_law, x, nu2, c.q_rudder * m.flow.U2, c.r_bdp[0], cs.heading, k.heading, opts.waypoints,
            opts.dt, opts.smooth)
    rudder_next = None
    if delta_r is not None:  # the rudder servo (vehicle.rudder_time_constant, rudder_rate_max_deg)
        delta_r, rudder_next = actuators.rudder_servo(delta_r, cs.act, k.act, k.heading.rudder_max, opts)
    return delta_r, rudder_next, hs_next, h_out, ms_next, m_out


def control_output(x: PlantState, z, z_ref, e_y_path, e_z, theta_d, th_max, r_d, q_dp, h_out, m_out,
                   cs: ControllerState, opts) -> ControlOutput:
    """What the step computed, for traces and metrics: with sensor noise the true depth error (the
    laws saw the measured one) and the measured depth z m; a survey's depth and track errors."""
    out = ControlOutput(z_ref, cs.x_d, e_z, theta_d, th_max, r_d, q_dp, h_out)
    if opts.sensor_noise:  # metrics and traces see the true error; the laws saw the measured one
        out = out._replace(e_z=cs.x_d - x.z, z_meas=z)
    if opts.reference == Reference.SURVEY:
        m_out = manoeuvres.survey_output(x.z, z_ref, e_y_path)
    if m_out is not None:
        out = out._replace(man=m_out)
    return out


def pvs_control_step(t, x: PlantState, m: Measurement, z, theta, nu1, nu2, cs: ControllerState, params,
                     c: Plant, k: Gains, opts, sens_next):
    """control_step with control.depth_law = heading_law = pvs (control/pvs_autopilot.py) on a
    REMUS preset: stern planes and rudder commanded by PVS's depthHeadingAutopilot through the
    REMUS actuators (control/remus_inputs.py), the propeller at control.rpm, the moving mass (if
    any) held at the centre. z, theta, nu1, nu2 as the laws read them (measured)."""
    cmd, pvs_next = pvs_autopilot.autopilot_step(
        z, theta, x.psi, nu1[2], nu2[1], nu2[2], params.scenario.depth_cmd, k.heading.psi_cmd, cs.pvs,
        opts.dt, k.pvs)
    zero = 0.0 * z
    # our signs: delta > 0 tail down (nose up), delta_r > 0 tail to starboard (nose to port)
    delta, delta_r = -cmd.delta_s, -cmd.delta_r
    cs_next = cs._replace(delta_prev=delta, sens=sens_next, pvs=pvs_next)
    h_out = heading.HeadingOutput(cmd.psi_d, -pvs_autopilot.ssa(x.psi - cmd.psi_d), zero)
    out = ControlOutput(params.scenario.depth_cmd + zero, cmd.z_d, cmd.z_d - x.z, cmd.theta_d,
                        k.theta_cap + zero, zero, dive_plane_pressure(c, m.flow.U2),
                        h_out,
                        z if opts.sensor_noise else None)
    # the mass's PD (eq 3.19) holds it at the centre
    tau_p = mma.mass_force(zero, x.r_px, m.vel.v_bp[0], k.kp_mm, k.kd_mm, c.m_p, c.g,
                           gravity_direction_body(m.att))
    u, remus_next = remus_inputs.remus_controls(t, Controls(tau_p, zero, delta, delta_r), cs.remus, params,
                                                k.delta_max, k.heading.rudder_max, opts)
    return u, cs_next._replace(remus=remus_next), out


def glide_control_step(t, x: PlantState, m: Measurement, cs: ControllerState, c: Plant, k: Gains):
    """control_step of the Seaglider (scenario.reference = glide, control/glide.py): the dive
    cycle's battery position (through the mass PD, eq 3.19), VBD volume and battery roll; it
    reads the true state (the sensor models are not applied)."""
    r_d, vbd_cc, roll, z_ref, gs_next = glide.glide_step(x, cs.glide, k.glide)
    u = glide.glider_controls(r_d, vbd_cc, roll, x, m, c, k.kp_mm, k.kd_mm)
    zero = 0.0 * t
    out = ControlOutput(z_ref, z_ref + zero, z_ref - x.z, zero, k.theta_cap + zero, r_d + zero, zero)
    return u, cs._replace(glide=gs_next), out
