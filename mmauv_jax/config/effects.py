"""Keys that have no effect in a configuration: one rule per key group, decided from the static
options and the configured values (never by running).

A rule names its keys, says why they do nothing, and decides it for one case: the Options of a
compiled variant and the values of its runs (a key -> a scalar, or an array over the runs of a
sweep). A key is idle when every case finds it idle (a sweep uses it if any variant does). Only
keys the user set (config file, --set, a sweep axis) are reported, never defaults. The commands
print one warning per key (`warning_lines`); `--strict` makes them an error (`check`).

What "no effect" means: nothing the vehicle does or the controllers command changes (the state,
the actuators, every metric): a sensor that no law reads, a gain of a law that is not in use, a
key of a model that is off. The rules are written from the dispatch in control/controller.py,
control/heading.py and control/remus_inputs.py; tests/config/test_effects.py sets each group's
keys and checks the warning, and for a few that the run is bit-identical with them set.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from mmauv_jax.config.errors import ConfigError, show_value
from mmauv_jax.config.options import (
    MANOEUVRES,
    Actuation,
    DepthLaw,
    DivePlaneLaw,
    HeadingLaw,
    Options,
    PitchLaw,
    Reference,
    VehiclePreset,
    ZIntegrator,
    ZLimiter,
)

Case = tuple  # (Options, Mapping[str, Any]): a variant's options and its runs' values
TURNS = (Reference.TURNING_CIRCLE, Reference.ZIGZAG)  # the manoeuvres that steer the rudder
INTEGRATOR_LAWS = (DepthLaw.ILOS, DepthLaw.PI_SAT)


@dataclasses.dataclass(frozen=True)
class Rule:
    keys: tuple[str, ...]
    why: str  # printed after "has no effect: "
    idle: Callable[[Options, Mapping[str, Any]], bool]  # True: the keys do nothing in this case


def _all(values: Mapping[str, Any], key: str, test) -> bool:
    """test holds for the key's value in every run (a scalar or an array of run values)."""
    return bool(np.all(test(np.asarray(values[key], float))))


# --- what the configuration's laws read and run ----------------------------------------------

def pvs(o: Options) -> bool:
    """PVS's REMUS autopilot replaces every law of the thesis (controller.pvs_control_step)."""
    return o.depth_law == DepthLaw.PVS


def reads_sensors(o: Options) -> bool:
    """Some law may read the sensors: not the Seaglider's dive cycle (it switches on the true
    depth) and not a replay (the logged controls are applied open loop), control/controller.py."""
    return o.preset != VehiclePreset.SEAGLIDER and o.reference != Reference.REPLAY


def reads_pitch(o: Options) -> bool:
    """A law reads the (measured) pitch and pitch rate: the pitch PD of the planes, the
    allocation's pitch PD, or the pvs autopilot (the explicit plane law eq 3.27 and the open-loop
    MMA law eq 3.17 act on theta_d alone)."""
    if not reads_sensors(o):
        return False
    if pvs(o):
        return True
    if o.actuation == Actuation.MANUAL:
        return False
    if o.pitch_law == PitchLaw.ALLOCATION:
        return True
    return o.actuation in (Actuation.DP, Actuation.COMBINED) and o.dive_plane_law in (
        DivePlaneLaw.PD, DivePlaneLaw.PD_FF)


def surge_pi(o: Options) -> bool:
    """The surge PI's thrust drives the vehicle (not manual thrust, not a REMUS propeller)."""
    return not pvs(o) and o.actuation != Actuation.MANUAL and o.preset == VehiclePreset.LOVDAL2021


def plane_law(o: Options) -> bool:
    """The open-loop plane law (control.dive_plane_law) sets the plane angle."""
    return (not pvs(o) and o.actuation in (Actuation.DP, Actuation.COMBINED)
            and o.pitch_law == PitchLaw.OPEN_LOOP)


def allocation(o: Options) -> bool:
    return not pvs(o) and o.actuation != Actuation.MANUAL and o.pitch_law == PitchLaw.ALLOCATION


def depth_loop(o: Options) -> bool:
    """A thesis depth law turns e_z into theta_d (the references that command pitch directly
    and the pvs autopilot bypass it)."""
    return not pvs(o) and (o.reference == Reference.DEPTH_STEPS or o.reference in MANOEUVRES)


def reads_depth(o: Options) -> bool:
    """A law reads the (measured) depth: a thesis depth law (its error e_z, eq 3.33) or the pvs
    autopilot; the pitch references, manual actuation (theta_d drives nothing), a replay and the
    Seaglider's dive cycle do not."""
    return reads_sensors(o) and (pvs(o) or (depth_loop(o) and o.actuation != Actuation.MANUAL))


def integrator(o: Options, v: Mapping[str, Any]) -> bool:
    """The depth integrator z_int acts: an integrator law in the depth loop with kappa > 0 in
    some run (K_i,z = kappa K_p,z: with kappa = 0 z_int feeds nothing back)."""
    return depth_loop(o) and o.depth_law in INTEGRATOR_LAWS and not _all(v, "control.kappa", lambda x: x == 0)


def heading_loop(o: Options) -> bool:
    """The heading autopilot (pid / los / ilos) steers the rudder (a turning manoeuvre or the
    pvs autopilot takes it over)."""
    return (o.rudder and o.heading_law in (HeadingLaw.PID, HeadingLaw.LOS, HeadingLaw.ILOS)
            and o.reference not in TURNS and not pvs(o))


def never_stuck(v: Mapping[str, Any]) -> bool:
    return _all(v, "failure.stuck_from_s", lambda x: ~np.isfinite(x))


REMUS_KEYS = ("vehicle.C_rudder", "vehicle.Cd_axial", "vehicle.hull_area_factor", "vehicle.oswald",
              "vehicle.Cd_crossflow", "vehicle.damping_fade", "vehicle.prop_diameter",
              "vehicle.prop_wake_factor", "vehicle.prop_thrust_deduction", "vehicle.prop_KT0",
              "vehicle.prop_KQ0", "vehicle.prop_KT_max", "vehicle.prop_KQ_max", "vehicle.prop_Ja_max",
              "vehicle.prop_roll_scale", "vehicle.rpm_max", "vehicle.rpm_time_constant",
              "vehicle.fin_time_constant", "control.rpm")
GLIDER_KEYS = ("vehicle.hd_a", "vehicle.hd_b", "vehicle.hd_c", "vehicle.volume", "vehicle.side_force_x",
               "vehicle.battery_offset", "vehicle.battery_roll_max_deg", "vehicle.battery_roll_rate_deg",
               "vehicle.vbd_min_cc", "vehicle.vbd_max_cc", "vehicle.vbd_pump_rate", "vehicle.vbd_bleed_rate")
GLIDE_KEYS = ("scenario.glide_depth", "scenario.glide_surface_depth", "control.battery_dive_cm",
              "control.battery_climb_cm", "control.vbd_dive_cc", "control.vbd_climb_cc",
              "control.glide_roll_gain", "control.glide_roll_deg")
PVS_KEYS = ("control.pvs_wn_z", "control.pvs_kp_z", "control.pvs_t_z", "control.pvs_kp_theta",
            "control.pvs_kd_theta", "control.pvs_ki_theta", "control.pvs_k_w", "control.pvs_wn_psi",
            "control.pvs_zeta_psi", "control.pvs_r_max_deg", "control.pvs_lambda", "control.pvs_phi_b",
            "control.pvs_k_d", "control.pvs_k_sigma", "control.pvs_k_nomoto", "control.pvs_t_nomoto",
            "scenario.depth_cmd")
DRIFT_SIGMAS = ("sensors.depth_drift_sigma", "sensors.pitch_drift_sigma_deg", "sensors.q_drift_sigma_deg",
                "sensors.u_drift_sigma")

RULES: tuple[Rule, ...] = (
    Rule(("sensors.pitch_sigma_deg", "sensors.pitch_bias_deg", "sensors.pitch_drift_sigma_deg",
          "sensors.q_sigma_deg", "sensors.q_drift_sigma_deg"),
         "no law in this configuration reads pitch (the explicit plane law and the open-loop MMA "
         "law act on theta_d alone; control.dive_plane_law = pd / pd_ff, control.pitch_law = "
         "allocation or the pvs autopilot read pitch and pitch rate)",
         lambda o, v: not reads_pitch(o)),
    Rule(("sensors.depth_sigma", "sensors.depth_bias", "sensors.depth_drift_sigma"),
         "no law in this configuration reads depth (a thesis depth law or the pvs autopilot do; "
         "scenario.reference = pitch_sine / pitch_const / step_input, manual actuation, a replay "
         "and the Seaglider's dive cycle do not)",
         lambda o, v: not reads_depth(o)),
    Rule(("sensors.u_sigma", "sensors.u_drift_sigma"),
         "no law in this configuration reads the surge speed (the surge PI is not in use: manual "
         "actuation, the pvs autopilot or a REMUS preset's propeller)",
         lambda o, v: not surge_pi(o)),
    Rule(("sensors.drift_time_constant",),
         "no sensor drift is on (every sensors.*drift_sigma* is 0)",
         lambda o, v: all(_all(v, k, lambda x: x == 0) for k in DRIFT_SIGMAS)),
    Rule(("sensors.seed",),
         "nothing random is on (no sensor noise, bias or drift, no Gauss-Markov current)",
         lambda o, v: not (o.sensor_noise or o.current_gm)),
    Rule(("environment.current_time_constant",),
         "the current is constant in time (environment.current_speed_sigma and current_dir_sigma_deg "
         "are 0)",
         lambda o, v: not o.current_gm),
    Rule(("vehicle.rudder_max_deg", "vehicle.A_rudder", "vehicle.rudder_time_constant",
          "vehicle.rudder_rate_max_deg"),
         "the vehicle has no rudder (vehicle.rudder = false)",
         lambda o, v: not o.rudder),
    Rule(("manual.delta_rudder_deg",),
         "the rudder is not held by hand (it needs vehicle.rudder = true, control.heading_law = none "
         "and no manoeuvre or step input)",
         lambda o, v: not (o.rudder and o.heading_law == HeadingLaw.NONE and o.reference not in TURNS
                           and o.reference != Reference.STEP_INPUT and not pvs(o))),
    Rule(("scenario.waypoints",),
         "no law follows waypoints (control.heading_law = los / ilos or scenario.reference = survey do)",
         lambda o, v: not ((heading_loop(o) and o.heading_law in (HeadingLaw.LOS, HeadingLaw.ILOS))
                           or o.reference == Reference.SURVEY)),
    Rule(("control.los_lookahead", "control.wp_accept"),
         "no LOS heading law is in use (control.heading_law = los / ilos with vehicle.rudder = true)",
         lambda o, v: not (heading_loop(o) and o.heading_law in (HeadingLaw.LOS, HeadingLaw.ILOS))),
    Rule(("control.ilos_gain",),
         "control.heading_law is not ilos",
         lambda o, v: not (heading_loop(o) and o.heading_law == HeadingLaw.ILOS)),
    Rule(("control.omega_psi", "control.zeta_psi"),
         "no heading loop steers the rudder (control.heading_law = pid / los / ilos or a turning "
         "circle / zig-zag do)",
         lambda o, v: not (heading_loop(o) or (o.rudder and o.reference in TURNS))),
    Rule(("control.yaw_rate_max",),
         "no heading autopilot is in use (control.heading_law = pid / los / ilos)",
         lambda o, v: not heading_loop(o)),
    Rule(("control.omega_psi_ref",),
         "control.heading_law is not pid",
         lambda o, v: not (heading_loop(o) and o.heading_law == HeadingLaw.PID)),
    Rule(("scenario.heading_cmd_deg",),
         "no law follows a heading command (control.heading_law = pid or the pvs autopilot do)",
         lambda o, v: not ((heading_loop(o) and o.heading_law == HeadingLaw.PID) or pvs(o))),
    Rule(("scenario.t_manoeuvre", "scenario.turn_rate_deg_s"),
         "scenario.reference is not turning_circle or zigzag",
         lambda o, v: o.reference not in TURNS),
    Rule(("scenario.zigzag_heading_deg",),
         "scenario.reference is not zigzag",
         lambda o, v: o.reference != Reference.ZIGZAG),
    Rule(("scenario.pitch_amp_deg", "scenario.pitch_period_s"),
         "scenario.reference is not pitch_sine",
         lambda o, v: o.reference != Reference.PITCH_SINE),
    Rule(("scenario.pitch_cmd_deg",),
         "scenario.reference is not pitch_const",
         lambda o, v: o.reference != Reference.PITCH_CONST),
    Rule(GLIDER_KEYS,
         "only the Seaglider preset (vehicle.preset = seaglider) has a flight model, buoyancy engine "
         "and rolling battery (model/glider.py)",
         lambda o, v: o.preset != VehiclePreset.SEAGLIDER),
    Rule(GLIDE_KEYS,
         "scenario.reference is not glide (the Seaglider's dive cycle)",
         lambda o, v: o.reference != Reference.GLIDE),
    Rule(REMUS_KEYS,
         "the thesis vehicle (vehicle.preset = lovdal2021) has no REMUS 100 hull, fins or propeller: "
         "its thrust comes from the surge PI (control.u_ref)",
         lambda o, v: o.preset == VehiclePreset.LOVDAL2021),
    Rule(("control.u_ref", "control.omega_u"),
         "the surge PI is not in use (a REMUS preset's propeller runs at control.rpm; manual "
         "actuation uses manual.thrust)",
         lambda o, v: not surge_pi(o)),
    Rule(("control.governor",),
         "the governor has nothing to govern (the planes never stick, failure.stuck_from_s = inf, or "
         "the surge PI is not in use)",
         lambda o, v: not surge_pi(o) or never_stuck(v)),
    Rule(("control.governor_margin", "control.governor_reserve"),
         "the failsafe governor is off (control.governor = false, or the planes never stick)",
         lambda o, v: not surge_pi(o) or never_stuck(v) or _all(v, "control.governor", lambda x: x == 0)),
    Rule(("vehicle.thrust_min", "vehicle.thrust_max", "vehicle.thrust_time_constant"),
         "a REMUS preset's propeller (control.rpm) drives the vehicle: no thruster force is applied",
         lambda o, v: o.preset != VehiclePreset.LOVDAL2021),
    Rule(PVS_KEYS,
         "control.depth_law is not pvs (PVS's REMUS 100 autopilot)",
         lambda o, v: not pvs(o)),
    Rule(("manual.r_px", "manual.delta_dp_deg", "manual.thrust"),
         "control.actuation is not manual",
         lambda o, v: o.actuation != Actuation.MANUAL or pvs(o)),
    Rule(("control.dive_plane_law",),
         "no open-loop plane law sets the planes (dive-planes off, control.pitch_law = allocation "
         "or the pvs autopilot)",
         lambda o, v: not plane_law(o)),
    Rule(("control.omega_theta", "control.zeta_theta"),
         "the planes' pitch PD is not in use (control.dive_plane_law = pd / pd_ff with dive-planes "
         "and the open-loop pitch law)",
         lambda o, v: not (plane_law(o) and o.dive_plane_law in (DivePlaneLaw.PD, DivePlaneLaw.PD_FF))),
    Rule(("control.omega_alloc", "control.zeta_alloc"),
         "control.pitch_law is not allocation",
         lambda o, v: not allocation(o)),
    Rule(("control.alloc_u_blend",),
         "the allocation has no split to blend (control.pitch_law = allocation with combined "
         "actuation)",
         lambda o, v: not (allocation(o) and o.actuation == Actuation.COMBINED)),
    Rule(("failure.stuck_dp_deg",),
         "the planes never stick (failure.stuck_from_s = inf)",
         lambda o, v: never_stuck(v)),
    Rule(("control.K_dz",),
         "control.depth_law is not sat_p (the only law with K_d,z, eq 4.5)",
         lambda o, v: not (depth_loop(o) and o.depth_law == DepthLaw.SAT_P)),
    Rule(("control.depth_force_sign",),
         "control.depth_law is not linear or quadratic (the laws of eq 4.6's tau_z,d)",
         lambda o, v: not (depth_loop(o) and o.depth_law in (DepthLaw.LINEAR, DepthLaw.QUADRATIC))),
    Rule(("control.kappa",),
         "control.depth_law has no integrator (ilos and pi_sat do)",
         lambda o, v: not (depth_loop(o) and o.depth_law in INTEGRATOR_LAWS)),
    Rule(("control.z_integrator", "control.z_limiter", "control.preload"),
         "the depth integrator does not act (it needs an ilos / pi_sat depth law and control.kappa > 0)",
         lambda o, v: not integrator(o, v)),
    Rule(("control.zdot_ref_tol",),
         "control.z_limiter is not reference (or the depth integrator does not act)",
         lambda o, v: not (integrator(o, v) and o.z_limiter == ZLimiter.REFERENCE)),
    Rule(("control.limiter_c", "control.decay_rate"),
         "control.z_limiter is not dynamics (or the depth integrator does not act)",
         lambda o, v: not (integrator(o, v) and o.z_limiter == ZLimiter.DYNAMICS)),
    Rule(("control.lookahead",),
         "the depth integrator does not read the look-ahead (z_integrator = plain without the "
         "dynamics limiter, or the integrator does not act)",
         lambda o, v: not (integrator(o, v) and (o.z_integrator != ZIntegrator.PLAIN
                                                 or o.z_limiter == ZLimiter.DYNAMICS))),
    Rule(("vehicle.thrust_nominal",),
         "the depth integrator is not pre-loaded (control.preload = true, eq 4.32-4.34, is its only "
         "use)",
         lambda o, v: not (integrator(o, v) and o.preload)),
)
RULE_OF_KEY = {k: r for r in RULES for k in r.keys}
assert len(RULE_OF_KEY) == sum(len(r.keys) for r in RULES), "a key in two rules"


def idle_keys(keys: Iterable[str], cases: Sequence[Case]) -> list[tuple[str, str]]:
    """(key, why) for each of `keys` (in the rules' order) that is idle in every case."""
    keys = set(keys)
    out = []
    for rule in RULES:
        hit = [k for k in rule.keys if k in keys]
        if hit and all(rule.idle(o, v) for o, v in cases):
            out += [(k, rule.why) for k in hit]
    return out


def config_cases(cfg) -> list[Case]:
    """The one case of a config without a sweep (or the base run of a study config)."""
    return [(cfg.options(), cfg.values)]


def plan_cases(plan) -> list[Case]:
    """One case per compiled variant of a sweep plan, with every value its axes give the runs."""
    cases = []
    for v in plan.variants:
        values = dict(plan.config.values, **v.static)
        for a in plan.continuous_axes:
            vals = plan.draws.get(a.key) if a.values is None else a.values
            if a.component is None and vals is not None:
                values[a.base] = np.asarray(vals)
        cases.append((v.options, values))
    return cases


def plan_keys(plan) -> frozenset:
    """The keys a sweep's user set: the config's explicit keys and every axis."""
    return plan.config.explicit | frozenset(a.base for a in plan.axes)


def warning_lines(keys: Iterable[str], cases: Sequence[Case], values: Mapping[str, Any]) -> list[str]:
    """One line per idle key: '<key> = <value> has no effect: <why>'."""
    return [f"{k} = {show_value(values[k]) if k in values else 'swept'} has no effect: {why}"
            for k, why in idle_keys(keys, cases)]


def check(keys: Iterable[str], cases: Sequence[Case], values: Mapping[str, Any], strict: bool,
          emit: Callable[[str], None]) -> list[str]:
    """Emit each warning line; with `strict`, a ConfigError listing them instead."""
    lines = warning_lines(keys, cases, values)
    if lines and strict:
        raise ConfigError("; ".join(lines) + " (--strict: a key with no effect is an error)")
    for line in lines:
        emit(line)
    return lines
