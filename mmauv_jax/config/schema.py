"""The parameter schema: every settable key, its Table 4.1-4.3 default, type, unit and range.

One list, `FIELDS`, is the single source of truth for the TOML config, `--set` overrides,
sweep axes and validation. A key is `section.name` (e.g. `vehicle.m_p`).

Kinds:
* ``float`` / ``vec3``: continuous values. They become jax-array leaves of `Params`, so a
  sweep may vary them without recompiling.
* ``bool``: a 0/1 switch that is also a leaf (e.g. `vehicle.neutral_buoyancy`).
* ``choice`` / ``static_float`` / ``static_bool``: discrete choices and step-count settings
  (dt, horizon, decimation). They are static: changing one recompiles, a sweep over one runs
  one compiled variant per value.

Defaults marked ``derived`` are computed from other values of the same run (e.g.
`vehicle.r_max` = l/2, `control.lookahead` = 1/K_p,z) after overrides, so a sweep over
`vehicle.length` moves the default stroke with it.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

from mmauv_jax.config import options
from mmauv_jax.config.options import (  # each choice's allowed values come from its enum
    Actuation,
    DampingRows,
    DepthForceSign,
    DepthLaw,
    DivePlaneLaw,
    Dtype,
    HeadingLaw,
    MmaGainMass,
    PitchLaw,
    PlantIntegrator,
    Reference,
    ThetaMaxForm,
    VehiclePreset,
    ZIntegrator,
    ZLimiter,
    allowed_values,
)

INF = math.inf


@dataclasses.dataclass(frozen=True)
class Field:
    key: str
    default: Any
    kind: str  # float | vec3 | bool | choice | static_float | static_bool | static_points | static_profile | static_path
    unit: str = "-"
    doc: str = ""
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False  # True: value must be > lo (not >=)
    choices: tuple = ()
    derived: bool = False  # default is computed from other fields when left unset
    integer: bool = False  # a float leaf that must hold a whole number (sensors.seed)

    @property
    def section(self) -> str:
        return self.key.split(".")[0]

    @property
    def name(self) -> str:
        return self.key.split(".", 1)[1]

    @property
    def is_static(self) -> bool:
        return self.kind in ("choice", "static_float", "static_bool", "static_points", "static_profile",
                             "static_path")

    def range_text(self) -> str:
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind in ("bool", "static_bool"):
            return "true or false"
        if self.kind == "static_points":
            return "a list of at least 2 [x, y, z] points"
        if self.kind == "static_profile":
            return "a list of [depth, factor] pairs, depth strictly increasing (empty: constant)"
        if self.kind == "static_path":
            return "a path to a .parquet or .csv file (empty: none)"
        left = "(" if self.lo_open else "["
        num = (lambda v: f"{v:.0f}") if self.integer else (lambda v: f"{v:g}")
        lo = "-inf" if self.lo == -INF else num(self.lo)
        hi = "inf" if self.hi == INF else num(self.hi)
        what = "a list of 3 numbers, each in " if self.kind == "vec3" else ""
        what = "an integer in " if self.integer else what
        return f"{what}{left}{lo}, {hi}]"


F = Field
FIELDS: tuple[Field, ...] = (
    # --- environment (Table 4.1) -----------------------------------------------------------
    F("environment.g", 9.81, "float", "m/s^2", "gravity", 1e-12, 100.0),
    F("environment.rho_w", 997.0, "float", "kg/m^3", "water density", 1.0, 2000.0),
    F("environment.current_ned", (0.0, 0.0, 0.0), "vec3", "m/s",
      "constant ocean current in NED (north, east, down)", -5.0, 5.0),
    F("environment.current_profile", (), "static_profile", "m, -",
      "depth profile: [depth, factor] pairs scaling current_ned, linear between them, constant "
      "beyond (empty: the constant current)"),
    F("environment.current_speed_sigma", 0.0, "float", "m/s",
      "stationary sigma of the current speed's first-order Gauss-Markov deviation (seed: sensors.seed)",
      0.0, 5.0),
    F("environment.current_dir_sigma_deg", 0.0, "float", "deg",
      "stationary sigma of the current direction's Gauss-Markov deviation", 0.0, 180.0),
    F("environment.current_time_constant", 600.0, "float", "s",
      "correlation time of the current's Gauss-Markov speed and direction", 0.0, 1e7, True),
    # --- vehicle (Tables 4.1, 4.2) ---------------------------------------------------------
    F("vehicle.m_v", 80.0, "float", "kg", "vehicle mass without the moving mass", 1e-3, 1e5),
    F("vehicle.m_p", 1.0, "float", "kg", "moving (point) mass", 1e-9, 1e4),
    F("vehicle.length", 2.02, "float", "m", "hull length l", 1e-3, 100.0),
    F("vehicle.width", 0.2, "float", "m", "hull width b", 1e-3, 20.0),
    F("vehicle.height", 0.2, "float", "m", "hull height h", 1e-3, 20.0),
    F("vehicle.r_max", None, "float", "m",
      "MMA stroke: the mass travels in [-r_max, r_max] (default l/2)", 0.0, INF, derived=True),
    F("vehicle.r_bg", (0.0, 0.0, 0.05), "vec3", "m", "CO to centre of gravity of the hull", -10, 10),
    F("vehicle.r_bb", (0.0, 0.0, 0.0), "vec3", "m", "CO to centre of buoyancy", -10, 10),
    F("vehicle.r_bl", (0.0, 0.0, 0.0), "vec3", "m", "CO to centre of lift", -10, 10),
    F("vehicle.r_bdp", None, "vec3", "m", "CO to the dive-planes (default [-l/2, 0, 0])",
      -100, 100, derived=True),
    F("vehicle.neutral_buoyancy", False, "bool", "-",
      "displaced volume set to (m_v + m_p)/rho_w instead of b*l*h"),
    F("vehicle.X_udot", 0.0, "float", "kg", "added mass in surge (Table 4.1)", 0.0, 1e5),
    F("vehicle.Y_vdot", 95.54, "float", "kg", "added mass in sway", 0.0, 1e5),
    F("vehicle.Z_wdot", 95.54, "float", "kg", "added mass in heave", 0.0, 1e5),
    F("vehicle.K_pdot", 2.369, "float", "kg m^2", "added inertia in roll", 0.0, 1e5),
    F("vehicle.M_qdot", 32.49, "float", "kg m^2", "added inertia in pitch", 0.0, 1e5),
    F("vehicle.N_rdot", 32.49, "float", "kg m^2", "added inertia in yaw", 0.0, 1e5),
    F("vehicle.T_surge", 5.0, "float", "s", "damping time constant T_Xu (eq 2.93); inf: none", 1e-6, INF),
    F("vehicle.T_sway", 5.0, "float", "s", "damping time constant T_Yv", 1e-6, INF),
    F("vehicle.T_heave", 5.0, "float", "s", "damping time constant T_Zw", 1e-6, INF),
    F("vehicle.T_yaw", 5.0, "float", "s", "damping time constant T_Nr", 1e-6, INF),
    F("vehicle.zeta_roll", 0.3, "float", "-", "relative damping in roll zeta_Kp", 0.0, 100.0),
    F("vehicle.zeta_pitch", 0.6, "float", "-", "relative damping in pitch zeta_Mq", 0.0, 100.0),
    F("vehicle.A_cd", 0.05, "float", "m^2", "projected drag area", 0.0, 100.0),
    F("vehicle.A_cl", 0.5, "float", "m^2", "lift area", 0.0, 100.0),
    F("vehicle.Cd", 2.0, "float", "-", "linear drag constant, C_D = Cd |alpha| (eq 2.51)", 0.0, 100.0),
    F("vehicle.Cl_max", 1.0, "float", "-", "peak lift coefficient (not printed; S809 peak)", 0.0, 10.0),
    F("vehicle.alpha_stall_deg", 25.0, "float", "deg", "stall angle", 0.01, 89.0),
    F("vehicle.alpha_max_deg", 90.0, "float", "deg", "angle of zero post-stall lift", 1.0, 180.0),
    F("vehicle.A_dp", 0.1, "float", "m^2", "dive-plane area", 0.0, 100.0),
    F("vehicle.C_dp", 0.4, "float", "-", "dive-plane lift/drag constant (eq 2.101)", 0.0, 100.0),
    F("vehicle.delta_max_deg", 45.0, "float", "deg", "dive-plane deflection limit", 0.01, 90.0),
    F("vehicle.thrust_nominal", 15.0, "float", "N",
      "nominal thrust F_thrust (Table 4.2); used for A_z ~ F_thrust in the preload eq 4.34",
      1e-3, 1e6),
    F("vehicle.rudder", False, "static_bool", doc="vertical tail fins (rudder) at r_bdp, the "
      "planes' twins (eq 2.101 in the sideslip plane); off: the thesis vehicle"),
    F("vehicle.rudder_max_deg", 30.0, "float", "deg", "rudder deflection limit", 0.0, 90.0, True),
    F("vehicle.A_rudder", 0.3, "float", "m^2", "rudder (vertical fin) area; its coefficient is C_dp",
      0.0, 100.0),
    # --- actuator limits (inf / 0: off, the thesis's ideal actuators) ----------------
    F("vehicle.mma_force_max", INF, "float", "N",
      "moving-mass motor force limit |tau_p,x| (inf: none)", 0.0, INF, True),
    F("vehicle.mma_speed_max", INF, "float", "m/s",
      "rail speed limit |v_p,x| of the mass drive (inf: none)", 0.0, INF, True),
    F("vehicle.mma_efficiency", 1.0, "float", "-",
      "moving-mass drive efficiency: electrical power = |tau_p,x v_p,x| / efficiency", 0.0, 1.0, True),
    F("vehicle.dp_time_constant", 0.0, "float", "s",
      "dive-plane servo first-order time constant T_delta (0: none)", 0.0, 1e4),
    F("vehicle.dp_rate_max_deg", INF, "float", "deg/s",
      "dive-plane servo rate limit (inf: none)", 0.0, INF, True),
    F("vehicle.thrust_min", -INF, "float", "N", "thruster force lower limit (-inf: none)", -INF, 1e6),
    F("vehicle.thrust_max", INF, "float", "N", "thruster force upper limit (inf: none)", -1e6, INF),
    F("vehicle.thrust_time_constant", 0.0, "float", "s",
      "thruster first-order time constant (0: none)", 0.0, 1e4),
    F("vehicle.munk_moment", True, "static_bool",
      doc="keep the added-mass Munk moments -nu1 x (A11 nu1) of eq 2.42 (false: zeroed, as Fossen's "
          "PythonVehicleSimulator REMUS 100 does without quadratic damping)"),
    F("vehicle.rudder_time_constant", 0.0, "float", "s",
      "rudder servo first-order time constant (0: none; the planes' servo model)", 0.0, 1e4),
    F("vehicle.rudder_rate_max_deg", INF, "float", "deg/s", "rudder servo rate limit (inf: none)",
      0.0, INF, True),
    # REMUS 100 presets (config/presets.py, model/remus100.py); the thesis vehicle reads none of
    # the keys below. Defaults: Fossen (2021) §8.4.2 as PythonVehicleSimulator sets them.
    F("vehicle.preset", "lovdal2021", "choice", choices=allowed_values(VehiclePreset),
      doc="vehicle model and its table of keys (`mmauv keys --preset NAME`); remus100: Fossen's "
          "REMUS 100 as PythonVehicleSimulator writes it, remus100_physical: its forces in the "
          "momentum-form Coriolis"),
    F("vehicle.C_rudder", 0.5, "float", "-", "REMUS: rudder lift coefficient CL_delta_r", 0.0, 100.0),
    F("vehicle.Cd_axial", 0.42, "float", "-", "REMUS: hull drag coefficient on the frontal area pi D^2/4",
      0.0, 100.0),
    F("vehicle.hull_area_factor", 0.7, "float", "-", "REMUS: hull planform S = factor * length * width",
      0.0, 10.0, True),
    F("vehicle.oswald", 0.7, "float", "-", "REMUS: Oswald efficiency of the hull's induced drag",
      0.0, 10.0, True),
    F("vehicle.Cd_crossflow", 1.1977288343558283, "float", "-",
      "REMUS: 2D cross-flow drag coefficient of the hull section (Hoerner, B/2T = 0.5)", 0.0, 100.0),
    F("vehicle.damping_fade", 3.0, "float", "s/m",
      "REMUS: surge/sway linear damping times exp(-fade U_r)", 0.0, 1e3),
    F("vehicle.prop_diameter", 0.14, "float", "m", "REMUS: propeller diameter", 1e-3, 100.0),
    F("vehicle.prop_wake_factor", 0.944, "float", "-", "REMUS: advance speed V_a = factor * U", 0.0, 10.0),
    F("vehicle.prop_thrust_deduction", 0.1, "float", "-", "REMUS: thrust deduction t", 0.0, 1.0),
    F("vehicle.prop_KT0", 0.4566, "float", "-", "REMUS: thrust coefficient K_T at J_a = 0", -10.0, 10.0),
    F("vehicle.prop_KQ0", 0.07, "float", "-", "REMUS: torque coefficient K_Q at J_a = 0", -10.0, 10.0),
    F("vehicle.prop_KT_max", 0.1798, "float", "-", "REMUS: K_T at J_a = prop_Ja_max", -10.0, 10.0),
    F("vehicle.prop_KQ_max", 0.0312, "float", "-", "REMUS: K_Q at J_a = prop_Ja_max", -10.0, 10.0),
    F("vehicle.prop_Ja_max", 0.6632, "float", "-", "REMUS: advance number of the K_T, K_Q line's end",
      0.0, 100.0, True),
    F("vehicle.prop_roll_scale", 0.1, "float", "-",
      "REMUS: factor on the propeller roll moment (PVS: 1/10 to match experiments; physical: 1)",
      0.0, 10.0),
    F("vehicle.rpm_max", 1525.0, "float", "rpm", "REMUS: propeller speed limit", 0.0, 1e5, True),
    F("vehicle.rpm_time_constant", 1.0, "float", "s", "REMUS: propeller first-order time constant",
      1e-6, 1e4),
    F("vehicle.fin_time_constant", 0.1, "float", "s",
      "REMUS: rudder and stern-plane first-order time constant", 1e-6, 1e4),
    # Seaglider preset (config/presets.py, model/glider.py, control/glide.py); the other vehicles
    # read none of the keys below. Defaults: sg195's logs (UWOceanTech/Student-Seaglider-Center).
    F("vehicle.hd_a", 0.0038, "float", "1/deg",
      "glider: lift per degree of attack, L = q l^2 hd_a alpha (Eriksen et al. 2001)", 0.0, 1.0, True),
    F("vehicle.hd_b", 0.01, "float", "Pa^(1/4)",
      "glider: parasitic drag, D = q l^2 (hd_b q^(-1/4) + hd_c alpha^2)", 0.0, 10.0),
    F("vehicle.hd_c", 9.85e-6, "float", "1/deg^2", "glider: induced drag hd_c", 0.0, 1.0),
    F("vehicle.volume", None, "float", "m^3",
      "glider: displaced volume at vbd_cc = 0 (default (m_v + m_p) / rho_w: neutral)", 1e-9, 1e5,
      derived=True),
    F("vehicle.side_force_x", -0.5, "float", "m",
      "glider: x_b of the side force q l^2 hd_a beta (the vertical tail fin)", -100.0, 100.0),
    F("vehicle.battery_offset", 0.01, "float", "m",
      "glider: the battery's CG below the rail (its roll eccentricity e)", 0.0, 1.0),
    F("vehicle.battery_roll_max_deg", 50.0, "float", "deg", "glider: battery roll limit", 0.0, 180.0),
    F("vehicle.battery_roll_rate_deg", 18.0, "float", "deg/s", "glider: battery roll motor rate",
      0.0, INF, True),
    F("vehicle.vbd_min_cc", -300.0, "float", "cc", "glider: VBD volume change lower limit", -1e5, 0.0),
    F("vehicle.vbd_max_cc", 540.0, "float", "cc", "glider: VBD volume change upper limit", 0.0, 1e5),
    F("vehicle.vbd_pump_rate", 1.1, "float", "cc/s", "glider: VBD pump rate (volume up)", 0.0, INF, True),
    F("vehicle.vbd_bleed_rate", 2.7, "float", "cc/s", "glider: VBD bleed rate (volume down)",
      0.0, INF, True),
    F("vehicle.vbd_neutral_cc", 0.0, "float", "cc",
      "glider replay: the logged VBD volume at neutral buoyancy (the plant sees vbd_cc minus it)",
      -1e4, 1e4),
    F("vehicle.battery_zero_cm", 0.0, "float", "cm",
      "glider replay: the logged battery position of the rail centre (the plant sees "
      "battery_x_cm minus it)", -100.0, 100.0),
    # --- control (Table 4.3) ---------------------------------------------------------------
    F("control.actuation", "combined", "choice", choices=allowed_values(Actuation),
      doc="dp: dive-planes only; mma: moving mass only; combined; manual: fixed r_px, delta, thrust"),
    F("control.depth_law", "pi_sat", "choice", choices=allowed_values(DepthLaw),
      doc="depth law producing theta_d (ch. 4)"),
    F("control.dive_plane_law", "explicit", "choice", choices=allowed_values(DivePlaneLaw),
      doc="explicit: eq 3.27; pd: pitch PD; pd_ff: pitch PD plus eq 3.27 as feedforward"),
    F("control.pitch_law", "open_loop", "choice", choices=allowed_values(PitchLaw),
      doc="open_loop: the thesis's MMA (eq 3.17) and plane laws in parallel; allocation: one "
          "closed-loop pitch PD whose moment is split between mass and planes by U_r"),
    F("control.z_integrator", "heading", "choice", choices=allowed_values(ZIntegrator),
      doc="integrator of ilos / pi_sat: heading (eq 4.24), course (eq 4.38), plain"),
    F("control.z_limiter", "none", "choice", choices=allowed_values(ZLimiter),
      doc="integrator limiter: reference (eq 4.25), dynamics with decay (eq 4.63)"),
    F("control.preload", False, "static_bool", doc="pre-load z_int with eq 4.32"),
    F("control.theta_max_form", "consistent", "choice", choices=allowed_values(ThetaMaxForm),
      doc="eq 3.34 with the sign-consistent extreme (default) or as printed"),
    F("control.mma_gain_mass", "m_p", "choice", choices=allowed_values(MmaGainMass),
      doc="mass used in the MMA PD pole placement (thesis box prints m_v)"),
    F("control.theta_cap_deg", 45.0, "float", "deg",
      "upper cap on theta_max of eq 3.34 (which reaches 90 deg when the planes can hold any pitch)",
      0.01, 89.0),
    F("control.u_ref", 1.0, "float", "m/s", "surge reference", -20.0, 20.0),
    F("control.omega_u", 0.3, "float", "rad/s", "surge PI bandwidth (eq 3.2)", 0.0, 100.0),
    F("control.K_pz", 1.0, "float", "-", "depth proportional gain K_p,z", 0.0, 1e4),
    F("control.K_dz", 0.0, "float", "s", "depth derivative gain K_d,z (eq 4.5, sat_p only)", 0.0, 1e4),
    F("control.kappa", 0.0, "float", "-", "integral ratio, K_i,z = kappa K_p,z", 0.0, 1e3),
    F("control.lookahead", None, "float", "m", "look-ahead distance Delta (default 1/K_p,z)",
      1e-6, 1e6, derived=True),
    F("control.zdot_ref_tol", 1e-7, "float", "m/s", "reference limiter tolerance (eq 4.25)", 0.0, 10.0),
    F("control.limiter_c", 1.0, "float", "-", "band constant c of the dynamics limiter (eq 4.56)",
      1e-12, 100.0),
    F("control.decay_rate", 0.1, "float", "1/s", "integrator decay rate delta_int (eq 4.63)", 0.0, 100.0),
    F("control.omega_ref", 0.1, "float", "rad/s", "depth reference model bandwidth", 1e-12, 100.0),
    F("control.zeta_ref", 1.0, "float", "-", "depth reference model damping", 1e-12, 100.0),
    F("control.v_ref_max", 0.5, "float", "m/s", "reference model velocity saturation", 1e-12, 100.0),
    F("control.omega_theta", 2.0, "float", "rad/s", "dive-plane pitch PD bandwidth", 1e-12, 100.0),
    F("control.zeta_theta", 0.1, "float", "-", "dive-plane pitch PD damping", 1e-12, 100.0),
    F("control.omega_mma", 0.5, "float", "rad/s", "MMA PD bandwidth", 1e-12, 100.0),
    F("control.zeta_mma", 2.0, "float", "-", "MMA PD damping", 1e-12, 100.0),
    F("control.omega_alloc", 0.5, "float", "rad/s", "allocation pitch PD bandwidth", 1e-12, 100.0),
    F("control.zeta_alloc", 1.0, "float", "-", "allocation pitch PD damping", 1e-12, 100.0),
    F("control.alloc_u_blend", 1.5, "float", "m/s",
      "allocation: the mass takes 1/(1 + (U_r/U_blend)^2) of the pitch moment", 1e-12, 100.0),
    F("control.governor", False, "bool", "-",
      "failsafe governor: with stuck planes lower u_ref to the eq 5.16 limit"),
    F("control.governor_margin", 1.1, "float", "-", "margin C_u of eq 5.16 (U_r = C_u u_ref)",
      1e-12, 10.0),
    F("control.governor_reserve", 0.5, "float", "-",
      "governor: fraction of the MMA stroke kept for manoeuvring (0: eq 5.16 as printed)", 0.0, 0.95),
    F("control.heading_law", "none", "choice", choices=allowed_values(HeadingLaw),
      doc="none; pid: heading autopilot to scenario.heading_cmd_deg; los / ilos: path following "
          "on the lines through scenario.waypoints (needs vehicle.rudder)"),
    F("control.omega_psi", 1.0, "float", "rad/s", "heading PID bandwidth (poles on I_zz + N_rdot)",
      0.0, 100.0, True),
    F("control.zeta_psi", 1.0, "float", "-", "heading PID damping", 0.0, 100.0, True),
    F("control.omega_psi_ref", 0.1, "float", "rad/s", "heading reference model bandwidth",
      0.0, 100.0, True),
    F("control.los_lookahead", 10.0, "float", "m", "LOS look-ahead distance Delta_h", 0.0, 1e6, True),
    F("control.ilos_gain", 0.5, "float", "-", "ILOS integral gain kappa (Fossen eq 12.108)", 0.0, 1e3),
    F("control.yaw_rate_max", 0.1, "float", "rad/s", "heading loop: bound on the commanded yaw rate",
      0.0, 100.0, True),
    F("control.wp_accept", 5.0, "float", "m", "waypoint switch: this far before the segment's end",
      0.0, 1e6),
    F("control.depth_force_sign", "corrected", "choice", choices=allowed_values(DepthForceSign),
      doc="sign of eq 4.6's tau_z,d in the linear / quadratic laws: corrected (+K_p,z e_z, towards "
          "z_d) or printed (-K_p,z e_z)"),
    F("control.rpm", 1525.0, "float", "rpm", "REMUS: propeller command", -1e5, 1e5),
    # PVS's REMUS 100 depth-heading autopilot (control.depth_law = heading_law = "pvs"), its values
    F("control.pvs_wn_z", 0.02, "float", "rad/s", "pvs autopilot: depth low-pass reference bandwidth",
      0.0, 100.0),
    F("control.pvs_kp_z", 0.1, "float", "rad/m", "pvs autopilot: depth PI proportional gain", -1e3, 1e3),
    F("control.pvs_t_z", 100.0, "float", "s", "pvs autopilot: depth PI integral time", 0.0, 1e7, True),
    F("control.pvs_kp_theta", 5.0, "float", "-", "pvs autopilot: pitch PID proportional gain", -1e3, 1e3),
    F("control.pvs_kd_theta", 2.0, "float", "s", "pvs autopilot: pitch PID derivative gain", -1e3, 1e3),
    F("control.pvs_ki_theta", 0.3, "float", "1/s", "pvs autopilot: pitch PID integral gain", -1e3, 1e3),
    F("control.pvs_k_w", 5.0, "float", "s/m", "pvs autopilot: heave-velocity feedback gain", -1e3, 1e3),
    F("control.pvs_wn_psi", 0.1, "float", "rad/s", "pvs autopilot: heading reference model bandwidth",
      0.0, 100.0),
    F("control.pvs_zeta_psi", 1.0, "float", "-", "pvs autopilot: heading reference model damping",
      0.0, 100.0),
    F("control.pvs_r_max_deg", 5.0, "float", "deg/s", "pvs autopilot: reference yaw-rate bound",
      0.0, 1e3),
    F("control.pvs_lambda", 0.1, "float", "rad/s", "pvs autopilot: sliding-surface bandwidth lambda",
      0.0, 100.0),
    F("control.pvs_phi_b", 0.1, "float", "rad/s", "pvs autopilot: sliding-mode boundary-layer thickness",
      0.0, 100.0, True),
    F("control.pvs_k_d", 0.5, "float", "-", "pvs autopilot: sliding-surface feedback gain", -1e3, 1e3),
    F("control.pvs_k_sigma", 0.05, "float", "rad/s", "pvs autopilot: sliding-mode switching gain",
      -1e3, 1e3),
    F("control.pvs_k_nomoto", 0.25, "float", "1/s", "pvs autopilot: Nomoto gain K (r_max / delta_max)",
      0.0, 1e3, True),
    F("control.pvs_t_nomoto", 1.0, "float", "s", "pvs autopilot: Nomoto time constant T", 0.0, 1e4),
    # --- manual actuation ------------------------------------------------------------------
    F("manual.r_px", 0.0, "float", "m", "fixed MMA position reference", -50.0, 50.0),
    F("manual.delta_dp_deg", 0.0, "float", "deg", "fixed dive-plane angle", -90.0, 90.0),
    F("manual.thrust", 15.0, "float", "N", "fixed thrust", -1e6, 1e6),
    F("manual.delta_rudder_deg", 0.0, "float", "deg",
      "fixed rudder angle with control.heading_law = none (> 0: tail to starboard)", -90.0, 90.0),
    # --- failures --------------------------------------------------------------------------
    F("failure.stuck_dp_deg", 0.0, "float", "deg", "angle at which the dive-planes stick",
      -90.0, 90.0),
    F("failure.stuck_from_s", INF, "float", "s", "time the planes stick (inf: never)", 0.0, INF),
    # --- scenario --------------------------------------------------------------------------
    F("scenario.reference", "depth_steps", "choice", choices=allowed_values(Reference),
      doc="depth_steps: the baseline manoeuvre; pitch_sine / pitch_const: theta_d directly; "
          "turning_circle / zigzag / survey: standard manoeuvres (depth held by the depth law); "
          "replay: open loop, the actuator histories of scenario.replay_file"),
    F("scenario.replay_file", "", "static_path", "-",
      "replay: the log (parquet or CSV: t and the actuator channels; docs/replay.md); relative to "
      "the working folder, else to the config file"),
    F("scenario.z_step", 10.0, "float", "m", "depth of the dive", -1e4, 1e4),
    F("scenario.t_dive", 50.0, "float", "s", "start of the dive", 0.0, INF),
    F("scenario.t_rise", 300.0, "float", "s", "start of the rise back to 0", 0.0, INF),
    F("scenario.z0", 0.0, "float", "m", "initial depth", -1e4, 1e4),
    F("scenario.pitch_amp_deg", 20.0, "float", "deg", "pitch sine amplitude", 0.0, 89.0),
    F("scenario.pitch_period_s", 100.0, "float", "s", "pitch sine period", 1e-6, INF),
    F("scenario.pitch_cmd_deg", 0.0, "float", "deg", "constant pitch command", -89.0, 89.0),
    F("scenario.settle_band", 0.2, "float", "m", "settling band around z_ref", 1e-6, 1e3),
    F("scenario.max_speed", 50.0, "float", "m/s", "divergence bound on |u|,|v|,|w|", 1e-6, INF),
    F("scenario.max_pitch_deg", 85.0, "float", "deg",
      "divergence bound on |theta| (the Euler angles are singular at 90 deg)", 1e-6, 90.0),
    F("scenario.max_rate", 20.0, "float", "rad/s", "divergence bound on |p|,|q|,|r|", 1e-6, INF),
    F("scenario.t_end", 600.0, "static_float", "s", "horizon", 1e-5, 1e7),
    F("scenario.dt", 0.01, "static_float", "s", "time step (plant and controller)", 1e-5, 0.05),
    F("scenario.integrator", "euler", "choice", choices=allowed_values(PlantIntegrator),
      doc="plant integrator; controllers are sampled at dt with zero-order hold"),
    F("scenario.output_every_s", 1.0, "static_float", "s", "trace decimation", 1e-5, 1e7),
    F("scenario.damping_rows", "all", "choice", choices=allowed_values(DampingRows),
      doc="D = M(r) D* on all nine momentum rows (eq 2.41) or on the vehicle rows only"),
    F("scenario.dtype", "float64", "choice", choices=allowed_values(Dtype), doc="floating point precision"),
    F("scenario.max_depth_error", 50.0, "float", "m",
      "depth-loss bound: a run whose |e_z| exceeds it is flagged lost_depth (inf: never)", 1e-6, INF),
    F("scenario.glide_depth", 200.0, "float", "m",
      "glide: target depth, where the dive turns into the climb (Seaglider $D_TGT)", 0.0, 1e5, True),
    F("scenario.glide_surface_depth", 3.0, "float", "m",
      "glide: depth where the climb turns into the next dive (Seaglider $D_SURF)", -1e5, 1e5),
    F("control.battery_dive_cm", 0.9, "float", "cm",
      "glide: battery position in the dive (> 0 forward: nose down)", -1e3, 1e3),
    F("control.battery_climb_cm", -0.8, "float", "cm", "glide: battery position in the climb", -1e3, 1e3),
    F("control.vbd_dive_cc", -146.6, "float", "cc", "glide: VBD volume change in the dive", -1e5, 1e5),
    F("control.vbd_climb_cc", 146.6, "float", "cc", "glide: VBD volume change in the climb", -1e5, 1e5),
    F("control.glide_roll_gain", 2.0, "float", "-",
      "glide: battery roll per degree of heading error (deg/deg; reversed in the climb)", 0.0, 1e3),
    F("control.glide_roll_deg", 40.0, "float", "deg",
      "glide: largest battery roll of the heading law (Seaglider $ROLL_DEG)", 0.0, 180.0),
    F("scenario.heading_cmd_deg", 0.0, "float", "deg", "heading command of control.heading_law = pid or pvs",
      -360.0, 360.0),
    F("scenario.waypoints", ((0.0, 0.0, 0.0), (1000.0, 0.0, 0.0)), "static_points", "m",
      "LOS / ILOS path: straight lines through these [x, y, z] points (NED)"),
    # standard manoeuvres (scenario.reference turning_circle / zigzag, control/manoeuvres.py)
    F("scenario.t_manoeuvre", 100.0, "float", "s",
      "turning circle / zig-zag: rudder execute time (rudder amidships before)", 0.0, INF),
    F("scenario.turn_rate_deg_s", 5.0, "float", "deg/s",
      "turning circle / zig-zag: commanded yaw rate (> 0: to starboard)", -90.0, 90.0),
    F("scenario.zigzag_heading_deg", 10.0, "float", "deg",
      "zig-zag: heading change that reverses the rudder", 0.0, 90.0, True),
    F("scenario.depth_cmd", 0.0, "float", "m", "depth command of control.depth_law = pvs (PVS's z_d)",
      -1e4, 1e4),
    # --- sensors: what the controllers read; the plant stays true (0: ideal) --------
    F("sensors.depth_sigma", 0.0, "float", "m", "depth sensor white-noise sigma", 0.0, 100.0),
    F("sensors.depth_bias", 0.0, "float", "m", "depth sensor constant bias", -100.0, 100.0),
    F("sensors.pitch_sigma_deg", 0.0, "float", "deg", "pitch sensor white-noise sigma", 0.0, 45.0),
    F("sensors.pitch_bias_deg", 0.0, "float", "deg", "pitch sensor constant bias", -45.0, 45.0),
    F("sensors.q_sigma_deg", 0.0, "float", "deg/s", "pitch-rate sensor white-noise sigma", 0.0, 100.0),
    F("sensors.u_sigma", 0.0, "float", "m/s", "surge-speed sensor white-noise sigma", 0.0, 10.0),
    F("sensors.depth_drift_sigma", 0.0, "float", "m",
      "stationary sigma of the depth sensor's first-order Gauss-Markov drift", 0.0, 100.0),
    F("sensors.pitch_drift_sigma_deg", 0.0, "float", "deg",
      "stationary sigma of the pitch sensor's first-order Gauss-Markov drift", 0.0, 45.0),
    F("sensors.drift_time_constant", 100.0, "float", "s",
      "correlation time of the Gauss-Markov drifts", 0.0, 1e7, True),
    F("sensors.seed", 0.0, "float", "-",
      "noise seed of the run (an integer; a sweep axis gives independent streams)", 0.0, 2.0**31 - 1,
      integer=True),
    F("sensors.q_drift_sigma_deg", 0.0, "float", "deg/s",
      "stationary sigma of the pitch-rate sensor's first-order Gauss-Markov bias (gyro bias drift)",
      0.0, 100.0),
    F("sensors.u_drift_sigma", 0.0, "float", "m/s",
      "stationary sigma of the surge-speed sensor's first-order Gauss-Markov bias", 0.0, 10.0),
)
del F

FIELD_BY_KEY: dict[str, Field] = {f.key: f for f in FIELDS}
SECTIONS: tuple[str, ...] = tuple(dict.fromkeys(f.section for f in FIELDS))
# Keys accepted in configs that are not fields but are translated into fields
# (params.resolve_derived): one row each, the tables below are views of it.
class Alias(NamedTuple):
    field: str  # the field it sets: giving both, in a config or as sweep axes, is an error
    unit: str
    lo: float
    hi: float  # closed
    lo_open: bool
    doc: str


ALIAS_SPECS = {
    "vehicle.sigma_p": Alias("vehicle.m_p", "-", 0.0, 1.0, True,
                             "mass ratio m_p/m_v; sets vehicle.m_p = sigma_p * m_v"),
    "environment.current_speed": Alias(
        "environment.current_ned", "m/s", 0.0, 5.0, False,
        "horizontal current speed; with current_dir_deg sets current_ned = speed (cos dir, sin dir, 0)"),
    "environment.current_dir_deg": Alias(
        "environment.current_ned", "deg", -360.0, 360.0, False,
        "direction the current flows towards, deg clockwise from north (0: along the track, "
        "90: from port to starboard); default 0"),
}
ALIASES = {k: a.doc for k, a in ALIAS_SPECS.items()}
ALIAS_RANGES = {k: (a.lo, a.hi, a.lo_open) for k, a in ALIAS_SPECS.items()}
ALIAS_FIELD = {k: a.field for k, a in ALIAS_SPECS.items()}
ALIAS_UNITS = {k: a.unit for k, a in ALIAS_SPECS.items()}


def alias_range_text(key: str) -> str:
    a = ALIAS_SPECS[key]
    return f"{'(' if a.lo_open else '['}{a.lo:g}, {a.hi:g}]"


CONTINUOUS_KEYS = tuple(f.key for f in FIELDS if not f.is_static)
# a file path is static (never a leaf) but no Options field: its data are leaves (Params.replay)
STATIC_KEYS = tuple(f.key for f in FIELDS if f.is_static and f.kind != "static_path")
assert set(options.OPTION_KEYS.values()) == set(STATIC_KEYS)
assert set(options.CHOICES) == {f.key for f in FIELDS if f.kind == "choice"}
