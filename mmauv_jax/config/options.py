"""Static options: one `StrEnum` per discrete choice, and `Options`, validated when built.

A member equals its string (`Actuation.MMA == "mma"`, same hash), so TOML, JSON and parquet
metadata keep plain strings. `Options` is frozen and hashable: a static argument of `jax.jit`,
one compile per value. Building one (`dataclasses.replace` too) turns each choice into its enum
and checks every field as the CLI checks the config keys (`schema.FIELDS`); a bad value raises
`ConfigError` naming the key and the allowed values. A dispatch over an option ends in
`raise unknown(key, value)`, never in a silent default.
"""
from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any, Mapping

import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.errors import ConfigError, show_value


class Actuation(enum.StrEnum):
    DP = "dp"  # dive-planes only (eq 3.27 or the pitch PD), the mass held at the centre
    MMA = "mma"  # moving mass only (eq 3.17, force eq 3.19), planes at 0
    COMBINED = "combined"  # both laws in parallel (s3.2-3.3)
    MANUAL = "manual"  # fixed r_px, delta and thrust (manual.*)


class DepthLaw(enum.StrEnum):
    SAT_P = "sat_p"  # eq 4.4 (+ 4.5 derivative term), saturated to (-pi/2, pi/2)
    ATAN_P = "atan_p"  # eq 4.7
    THETA_MAX_ATAN = "theta_max_atan"  # eq 4.3
    LINEAR = "linear"  # eq 3.41 with tau_z,d from eq 4.6
    QUADRATIC = "quadratic"  # eq 3.47 with tau_z,d from eq 4.6
    LOS = "los"  # eq 4.13
    ILOS = "ilos"  # eq 4.20 with an integrator (ZIntegrator)
    PI_SAT = "pi_sat"  # eq 4.64 (Table 4.3 default)
    PVS = "pvs"  # PVS's REMUS 100 depth autopilot, stern planes to scenario.depth_cmd (control/pvs_autopilot.py)


class DivePlaneLaw(enum.StrEnum):
    EXPLICIT = "explicit"  # eq 3.27
    PD = "pd"  # pitch PD, poles placed on the pitch inertia with added inertia
    PD_FF = "pd_ff"  # pitch PD plus eq 3.27 as feedforward


class PitchLaw(enum.StrEnum):
    OPEN_LOOP = "open_loop"  # the thesis's MMA (eq 3.17) and plane laws in parallel
    ALLOCATION = "allocation"  # one pitch PD split between mass and planes by U_r (control/allocation.py)


class ZIntegrator(enum.StrEnum):
    HEADING = "heading"  # eq 4.24
    COURSE = "course"  # eq 4.38
    PLAIN = "plain"  # z_int' = e_z


class ZLimiter(enum.StrEnum):
    NONE = "none"  # integrate always
    REFERENCE = "reference"  # eq 4.25
    DYNAMICS = "dynamics"  # eq 4.54-4.63, with decay towards z_int,0


class Reference(enum.StrEnum):
    DEPTH_STEPS = "depth_steps"  # the baseline manoeuvre: z_step at t_dive, back to 0 at t_rise
    PITCH_SINE = "pitch_sine"  # theta_d = pitch_amp sin(2 pi t / pitch_period_s)
    PITCH_CONST = "pitch_const"  # theta_d = pitch_cmd
    # standard manoeuvres (control/manoeuvres.py); the depth loop holds the depth_steps reference
    TURNING_CIRCLE = "turning_circle"  # yaw-rate-commanded turn from scenario.t_manoeuvre
    ZIGZAG = "zigzag"  # yaw rate +-scenario.turn_rate_deg_s reversed at +-zigzag_heading_deg
    SURVEY = "survey"  # los / ilos through scenario.waypoints, depth along each leg (yo-yo)
    STEP_INPUT = "step_input"  # PVS's remus100 stepInput: rudder, stern planes and rpm steps (REMUS)
    GLIDE = "glide"  # the Seaglider dive cycle (control/glide.py; vehicle.preset = seaglider)
    REPLAY = "replay"  # open loop: the actuator histories of scenario.replay_file (config/replay.py)


class PlantIntegrator(enum.StrEnum):
    EULER = "euler"  # forward Euler, as the thesis's MATLAB loop
    RK4 = "rk4"  # classical Runge-Kutta 4, controls held over the step
    # momenta by forward Euler, then the pose from the NEW velocities (PVS's mainLoop order)
    SEMI_IMPLICIT_EULER = "semi_implicit_euler"


class ThetaMaxForm(enum.StrEnum):
    CONSISTENT = "consistent"  # eq 3.34 with the sign-consistent extreme r_ext = -r_max
    LITERAL = "literal"  # eq 3.34 as printed, r_ext = +r_max


class MmaGainMass(enum.StrEnum):
    M_P = "m_p"  # MMA PD pole placement on the moving mass
    M_V = "m_v"  # on the vehicle mass, as the thesis box prints


class DampingRows(enum.StrEnum):
    ALL = "all"  # D = M(r) D* on all nine momentum rows (eq 2.41)
    VEHICLE = "vehicle"  # on the six vehicle rows only


class HeadingLaw(enum.StrEnum):
    NONE = "none"  # no heading loop: the rudder (if any) holds manual.delta_rudder_deg
    PID = "pid"  # heading PID with yaw-rate feedback and a reference model (Fossen 2021 ch. 16)
    LOS = "los"  # LOS guidance on the lines through scenario.waypoints (Fossen 2021 eq 12.87)
    ILOS = "ilos"  # integral LOS, holds the track in a cross-current (Fossen 2021 eq 12.108)
    PVS = "pvs"  # PVS's REMUS 100 sliding-mode heading autopilot (Fossen 2021 eq 16.479)


class VehiclePreset(enum.StrEnum):
    LOVDAL2021 = "lovdal2021"  # the thesis vehicle (Tables 4.1-4.2)
    REMUS100 = "remus100"  # Fossen's REMUS 100 as PythonVehicleSimulator writes it (model/remus100.py)
    REMUS100_PHYSICAL = "remus100_physical"  # the same forces in the momentum-form Coriolis
    SEAGLIDER = "seaglider"  # a Seaglider: flight model, buoyancy engine, rolling battery (model/glider.py)


class Dtype(enum.StrEnum):
    FLOAT64 = "float64"
    FLOAT32 = "float32"


class DepthForceSign(enum.StrEnum):
    CORRECTED = "corrected"  # tau_z,d = +K_p,z e_z: towards z_d (DESIGN choice 9)
    PRINTED = "printed"  # eq 4.6 as printed, tau_z,d = -K_p,z e_z (linear and quadratic laws only)


class GridGains(enum.StrEnum):
    """`design.grid_gains`: the gains of the brute-force grid's designs (design.checks)."""
    FIXED = "fixed"  # at their start; the check's gradient moves the hardware alone, at those gains
    TUNED = "tuned"  # each grid design's gains tuned by the design's step rule; checked against the co-design


class DesignCoordinates(enum.StrEnum):
    """`design.coordinates`: the optimiser's coordinates of the design keys (design.coords)."""
    BOX = "box"  # each key's place in its bounds, u in [0, 1]; projected steps reach a bound
    UNBOUNDED = "unbounded"  # the tuning's sigmoid map onto (lo, hi): a bound only asymptotically


# config key (schema.FIELDS) -> the enum of its allowed values
CHOICES: dict[str, type[enum.StrEnum]] = {
    "control.actuation": Actuation,
    "control.depth_law": DepthLaw,
    "control.dive_plane_law": DivePlaneLaw,
    "control.pitch_law": PitchLaw,
    "control.z_integrator": ZIntegrator,
    "control.z_limiter": ZLimiter,
    "control.theta_max_form": ThetaMaxForm,
    "control.mma_gain_mass": MmaGainMass,
    "scenario.reference": Reference,
    "scenario.integrator": PlantIntegrator,
    "scenario.damping_rows": DampingRows,
    "scenario.dtype": Dtype,
    "control.heading_law": HeadingLaw,
    "control.depth_force_sign": DepthForceSign,
    "vehicle.preset": VehiclePreset,
}
# Options field -> config key; `smooth` has none (tuning sets it)
OPTION_KEYS: dict[str, str] = {
    "actuation": "control.actuation",
    "depth_law": "control.depth_law",
    "dive_plane_law": "control.dive_plane_law",
    "pitch_law": "control.pitch_law",
    "z_integrator": "control.z_integrator",
    "z_limiter": "control.z_limiter",
    "preload": "control.preload",
    "theta_max_form": "control.theta_max_form",
    "mma_gain_mass": "control.mma_gain_mass",
    "reference": "scenario.reference",
    "t_end": "scenario.t_end",
    "dt": "scenario.dt",
    "integrator": "scenario.integrator",
    "output_every_s": "scenario.output_every_s",
    "damping_rows": "scenario.damping_rows",
    "dtype": "scenario.dtype",
    "rudder": "vehicle.rudder",
    "heading_law": "control.heading_law",
    "waypoints": "scenario.waypoints",
    "munk_moment": "vehicle.munk_moment",
    "depth_force_sign": "control.depth_force_sign",
    "current_profile": "environment.current_profile",
    "preset": "vehicle.preset",
}


def allowed_values(choice: type[enum.StrEnum]) -> tuple[str, ...]:
    """The allowed strings of a choice, in declaration order (the schema's `choices`)."""
    return tuple(m.value for m in choice)


def allowed_text(choice: type[enum.StrEnum]) -> str:
    return "one of " + ", ".join(repr(v) for v in allowed_values(choice))


def check_choice(key: str, value: Any) -> enum.StrEnum:
    """`value` as a member of the enum of `key`; ConfigError naming the key and the allowed values."""
    choice = CHOICES[key]
    if isinstance(value, str) and value in allowed_values(choice):
        return choice(value)
    raise ConfigError(f"{key} = {_show(value)} is not allowed: {allowed_text(choice)}"
                      + _nearest(value, allowed_values(choice)))


def _nearest(value: Any, allowed) -> str:
    """' (did you mean 'mma'?)' for a near miss (case, typo), else ''."""
    import difflib

    if not isinstance(value, str):
        return ""
    by_lower = {a.lower(): a for a in allowed}
    close = difflib.get_close_matches(value.lower(), list(by_lower), n=1, cutoff=0.6)
    return f" (did you mean {by_lower[close[0]]!r}?)" if close else ""


def unknown(key: str, value: Any) -> ValueError:
    """The error that ends a dispatch over an option (raised at trace time)."""
    return ValueError(f"unknown {key} {value!r}: {allowed_text(CHOICES[key])}")


def check_step_counts(t_end: float, dt: float, output_every_s: float) -> None:
    """Whole step counts: t_end and output_every_s positive multiples of dt (s), t_end of
    output_every_s. Raises ConfigError."""
    for key, value in (("scenario.t_end", t_end), ("scenario.output_every_s", output_every_s)):
        n = value / dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            raise ConfigError(f"{key} = {value:g} s is not a positive multiple of "
                              f"scenario.dt = {dt:g} s")
    if round(t_end / dt) % round(output_every_s / dt):
        raise ConfigError(f"scenario.t_end = {t_end:g} s is not a multiple of "
                          f"scenario.output_every_s = {output_every_s:g} s")


def check_points(key: str, value: Any) -> tuple:
    """A list of at least two [x, y, z] points (m, NED) as a tuple of float 3-tuples (hashable:
    a static value of Options); ConfigError naming the key otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros((0,))
    if isinstance(value, (str, bool)) or arr.ndim != 2 or arr.shape[1] != 3:
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: allowed a list of [x, y, z] "
                          "points (m)")
    if arr.shape[0] < 2:
        raise ConfigError(f"{key} = {_show(value)} has {arr.shape[0]} point(s): allowed a list of "
                          "at least 2 [x, y, z] points (m)")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key} = {_show(value)} is not finite: allowed a list of [x, y, z] points")
    if np.any(np.hypot(np.diff(arr[:, 0]), np.diff(arr[:, 1])) < 1e-6):
        raise ConfigError(f"{key} = {_show(value)}: consecutive points must differ in x or y")
    return tuple(tuple(float(c) for c in row) for row in arr)


MANOEUVRES = (Reference.TURNING_CIRCLE, Reference.ZIGZAG, Reference.SURVEY)


def _check_manoeuvre(o) -> None:
    """The standard manoeuvres' needs: turning_circle and zigzag drive the rudder themselves (no
    heading law); survey follows its waypoints with los or ilos. ConfigError naming the key."""
    if o.reference in (Reference.TURNING_CIRCLE, Reference.ZIGZAG):
        if not o.rudder:
            raise ConfigError(f"scenario.reference = {o.reference.value!r} turns with the rudder: it needs "
                              "vehicle.rudder = true")
        if o.heading_law != HeadingLaw.NONE:
            raise ConfigError(f"scenario.reference = {o.reference.value!r} drives the rudder itself: "
                              f"control.heading_law = {o.heading_law.value!r} is not allowed: 'none'")
    if o.reference == Reference.SURVEY and o.heading_law not in (HeadingLaw.LOS, HeadingLaw.ILOS):
        raise ConfigError(f"scenario.reference = 'survey' follows scenario.waypoints: control.heading_law "
                          f"= {o.heading_law.value!r} is not allowed: 'los' or 'ilos'")


def check_profile(key: str, value: Any) -> tuple:
    """A list of [depth, factor] pairs, depths strictly increasing (monotone in depth), as a
    tuple of float 2-tuples (hashable, static); empty: no profile. ConfigError naming the key."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros((1,))
    if arr.size == 0 and not isinstance(value, str):
        return ()
    if isinstance(value, (str, bool)) or arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2:
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: allowed a list of at least 2 "
                          "[depth, factor] pairs (m, -), or [] for a constant current")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key} = {_show(value)} is not finite: allowed [depth, factor] pairs")
    if np.any(np.diff(arr[:, 0]) <= 0.0):
        raise ConfigError(f"{key} = {_show(value)} is not monotone in depth: allowed [depth, factor] "
                          "pairs with depth strictly increasing")
    return tuple(tuple(float(c) for c in row) for row in arr)


def _show(value: Any) -> str:
    return show_value(value)


def _check_bool(key: str, value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected true or false")


def _check_field(key: str, value: Any):
    """One Options value checked against its schema field (as `loading.check_value`, scalars only)."""
    from mmauv_jax.config import schema  # read at call time: schema takes its choices from here

    f = schema.FIELD_BY_KEY[key]
    if f.kind == "choice":
        return check_choice(key, value)
    if f.kind == "static_bool":
        return _check_bool(key, value)
    if f.kind == "static_points":
        return check_points(key, value)
    if f.kind == "static_profile":
        return check_profile(key, value)
    if f.kind != "static_float":
        raise ValueError(f"{key}: kind {f.kind!r} is not an option")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected a number in "
                          f"{f.range_text()} {f.unit}")
    v = float(value)
    if math.isnan(v):
        raise ConfigError(f"{key} = {_show(value)} is not a number: allowed {f.range_text()}")
    if (v <= f.lo if f.lo_open else v < f.lo) or v > f.hi:
        raise ConfigError(f"{key} = {_show(value)} is out of range: allowed {f.range_text()} {f.unit}")
    return v


@dataclasses.dataclass(frozen=True)
class Options:
    """Static choices: changing one recompiles. Field meanings are in `schema.FIELDS`.

    Validated when built: choices become enums, t_end, dt, output_every_s floats (s) in the
    schema's ranges with whole step counts; ConfigError otherwise."""

    actuation: Actuation = Actuation.COMBINED
    depth_law: DepthLaw = DepthLaw.PI_SAT
    dive_plane_law: DivePlaneLaw = DivePlaneLaw.EXPLICIT
    pitch_law: PitchLaw = PitchLaw.OPEN_LOOP
    z_integrator: ZIntegrator = ZIntegrator.HEADING
    z_limiter: ZLimiter = ZLimiter.NONE
    preload: bool = False
    theta_max_form: ThetaMaxForm = ThetaMaxForm.CONSISTENT
    mma_gain_mass: MmaGainMass = MmaGainMass.M_P
    reference: Reference = Reference.DEPTH_STEPS
    t_end: float = 600.0
    dt: float = 0.01
    integrator: PlantIntegrator = PlantIntegrator.EULER
    output_every_s: float = 1.0
    damping_rows: DampingRows = DampingRows.ALL
    dtype: Dtype = Dtype.FLOAT64
    smooth: bool = False  # smooth variants of saturations and end stops (for gradients)
    rudder: bool = False  # vertical tail fins (model/hydrodynamics.rudder_force)
    heading_law: HeadingLaw = HeadingLaw.NONE
    waypoints: tuple = ((0.0, 0.0, 0.0), (1000.0, 0.0, 0.0))  # m, NED: LOS path (static)
    # Static switches of the actuator and sensor models, not config keys: derived
    # from the values (`model_switches`), on where any run of a variant has the model on, so
    # that a sweep over e.g. vehicle.mma_force_max = [inf, 5, 10] compiles one program that
    # limits with jnp.minimum(., inf) in its first run. All off: the thesis's program (but
    # depth_loss_time, on with the default depth-loss bound: one accumulator, sim/metrics.py).
    mma_force_limit: bool = False  # vehicle.mma_force_max finite
    mma_speed_limit: bool = False  # vehicle.mma_speed_max finite
    dp_servo: bool = False  # vehicle.dp_time_constant > 0 or dp_rate_max_deg finite
    thrust_limit: bool = False  # vehicle.thrust_min or thrust_max finite
    thrust_lag: bool = False  # vehicle.thrust_time_constant > 0
    sensor_noise: bool = False  # any sensors.* sigma or bias nonzero
    munk_moment: bool = True
    depth_loss_time: bool = True  # scenario.max_depth_error finite (default 50 m): t_lost_depth
    imu_drift: bool = False  # sensors.q_drift_sigma_deg or u_drift_sigma nonzero
    depth_force_sign: DepthForceSign = DepthForceSign.CORRECTED
    rudder_servo: bool = False  # vehicle.rudder_time_constant > 0 or rudder_rate_max_deg finite
    current_profile: tuple = ()  # ((depth m, factor), ...): environment.current_profile (static)
    current_gm: bool = False  # environment.current_speed_sigma or current_dir_sigma_deg nonzero
    preset: VehiclePreset = VehiclePreset.LOVDAL2021

    def __post_init__(self):
        for name, key in OPTION_KEYS.items():
            object.__setattr__(self, name, _check_field(key, getattr(self, name)))
        object.__setattr__(self, "smooth", _check_bool("Options.smooth", self.smooth))
        for name in SWITCHES:
            object.__setattr__(self, name, _check_bool(f"Options.{name}", getattr(self, name)))
        check_step_counts(self.t_end, self.dt, self.output_every_s)
        if self.imu_drift and not self.sensor_noise:
            raise ConfigError("Options.imu_drift (the pitch-rate and surge-speed drifts) needs "
                              "Options.sensor_noise = True")
        if self.heading_law != HeadingLaw.NONE and not self.rudder:
            raise ConfigError(f"control.heading_law = {self.heading_law.value!r} steers with the rudder: "
                              "it needs vehicle.rudder = true")
        _check_manoeuvre(self)
        if self.reference == Reference.STEP_INPUT and self.preset == VehiclePreset.LOVDAL2021:
            raise ConfigError("scenario.reference = 'step_input' steps the REMUS 100's rudder, stern "
                              "planes and propeller: it needs vehicle.preset = 'remus100' or "
                              "'remus100_physical'")
        if self.remus_form is not None and not self.rudder:
            raise ConfigError(f"vehicle.preset = {self.preset.value!r} has a tail rudder: it needs "
                              "vehicle.rudder = true")
        check_glider(self)
        check_pvs_autopilot(self)
        if self.reference == Reference.REPLAY and self.heading_law != HeadingLaw.NONE:
            raise ConfigError(f"scenario.reference = 'replay' is open loop: control.heading_law = "
                              f"{self.heading_law.value!r} is not allowed: 'none' (the rudder angle "
                              "comes from scenario.replay_file)")

    @property
    def remus_form(self) -> str | None:
        """The plant's REMUS flag (`Plant.remus_form`): None for the thesis vehicle."""
        if self.preset in (VehiclePreset.LOVDAL2021, VehiclePreset.SEAGLIDER):
            return None
        if self.preset == VehiclePreset.REMUS100:
            return "pvs"
        if self.preset == VehiclePreset.REMUS100_PHYSICAL:
            return "physical"
        raise unknown("vehicle.preset", self.preset)

    @property
    def glider(self) -> bool:
        """The plant's Seaglider switch (`dynamics.plant_constants(is_glider=...)`)."""
        return self.preset == VehiclePreset.SEAGLIDER

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

    @property
    def steps_per_sample(self) -> int:
        return int(round(self.output_every_s / self.dt))

    @property
    def n_samples(self) -> int:
        return self.n_steps // self.steps_per_sample

    @property
    def damping_vehicle_rows_only(self) -> bool:
        """The plant's flag (`Plant.damping_vehicle_rows_only`) for `damping_rows`."""
        if self.damping_rows == DampingRows.ALL:
            return False
        if self.damping_rows == DampingRows.VEHICLE:
            return True
        raise unknown("scenario.damping_rows", self.damping_rows)

    @property
    def jnp_dtype(self):
        if self.dtype == Dtype.FLOAT64:
            return jnp.float64
        if self.dtype == Dtype.FLOAT32:
            return jnp.float32
        raise unknown("scenario.dtype", self.dtype)


def check_pvs_autopilot(opts) -> None:
    """PVS's depthHeadingAutopilot is one autopilot of the REMUS 100: its depth and heading laws
    come together, on a REMUS preset, with the depth reference of scenario.depth_cmd.
    ConfigError naming the key otherwise."""
    depth_pvs, heading_pvs = opts.depth_law == DepthLaw.PVS, opts.heading_law == HeadingLaw.PVS
    if (depth_pvs or heading_pvs) and opts.preset == VehiclePreset.LOVDAL2021:
        key = "control.depth_law" if depth_pvs else "control.heading_law"
        raise ConfigError(f"{key} = 'pvs' is PVS's REMUS 100 autopilot (rudder, stern planes, rpm): "
                          "it needs vehicle.preset = 'remus100' or 'remus100_physical' (the thesis "
                          "vehicle has no rudder)")
    if depth_pvs and not heading_pvs:
        raise ConfigError(f"control.depth_law = 'pvs' is PVS's depthHeadingAutopilot: it needs "
                          f"control.heading_law = 'pvs' (got {opts.heading_law.value!r})")
    if heading_pvs and not depth_pvs:
        raise ConfigError(f"control.heading_law = 'pvs' is PVS's depthHeadingAutopilot: it needs "
                          f"control.depth_law = 'pvs' (got {opts.depth_law.value!r})")
    if depth_pvs and opts.actuation != Actuation.DP:
        raise ConfigError(f"control.depth_law = 'pvs' is PVS's stern-plane autopilot (the moving mass "
                          f"is held at the centre): it needs control.actuation = 'dp' (got "
                          f"{opts.actuation.value!r}); to pitch the REMUS with a moving mass, fly the "
                          "thesis's laws: control.depth_law = 'pi_sat', control.heading_law = 'none'")
    if depth_pvs and opts.reference != Reference.DEPTH_STEPS:
        raise ConfigError(f"control.depth_law = 'pvs' follows scenario.depth_cmd: it needs "
                          f"scenario.reference = 'depth_steps' (got {opts.reference.value!r})")


def check_glider(opts) -> None:
    """The Seaglider flies its own dive cycle: vehicle.preset = 'seaglider' and scenario.reference =
    'glide' go together; it has no rudder, planes or propeller (so no heading law, no PVS laws).
    ConfigError naming the key otherwise."""
    glider = opts.preset == VehiclePreset.SEAGLIDER
    if opts.reference == Reference.GLIDE and not glider:
        raise ConfigError("scenario.reference = 'glide' is the Seaglider dive cycle (buoyancy engine, "
                          f"battery): it needs vehicle.preset = 'seaglider' (got {opts.preset.value!r})")
    if not glider:
        return
    if opts.reference not in (Reference.GLIDE, Reference.REPLAY):
        raise ConfigError(f"vehicle.preset = 'seaglider' flies by buoyancy and battery: scenario.reference "
                          f"= {opts.reference.value!r} is not allowed: 'glide' or 'replay'")
    if opts.rudder:
        raise ConfigError("vehicle.preset = 'seaglider' has no rudder (it turns by rolling its battery): "
                          "vehicle.rudder = true is not allowed: false")
    if opts.depth_law == DepthLaw.PVS:
        raise ConfigError("vehicle.preset = 'seaglider' has no stern planes: control.depth_law = 'pvs' "
                          "is not allowed (the glide cycle sets its battery and buoyancy)")


# Options switch -> the (config key, "the model is on" test of a value array) pairs that set it
_finite = np.isfinite
_nonzero = lambda a: a != 0.0  # noqa: E731
SWITCHES: dict[str, tuple[tuple[str, Any], ...]] = {
    "mma_force_limit": (("vehicle.mma_force_max", _finite),),
    "mma_speed_limit": (("vehicle.mma_speed_max", _finite),),
    "dp_servo": (("vehicle.dp_time_constant", _nonzero), ("vehicle.dp_rate_max_deg", _finite)),
    "thrust_limit": (("vehicle.thrust_min", _finite), ("vehicle.thrust_max", _finite)),
    "thrust_lag": (("vehicle.thrust_time_constant", _nonzero),),
    "sensor_noise": tuple((k, _nonzero) for k in (
        "sensors.depth_sigma", "sensors.depth_bias", "sensors.pitch_sigma_deg",
        "sensors.pitch_bias_deg", "sensors.q_sigma_deg", "sensors.u_sigma",
        "sensors.depth_drift_sigma", "sensors.pitch_drift_sigma_deg", "sensors.q_drift_sigma_deg",
        "sensors.u_drift_sigma")),
    # not a model: the first time |e_z| > scenario.max_depth_error, one more accumulator per step
    "depth_loss_time": (("scenario.max_depth_error", _finite),),
    "imu_drift": tuple((k, _nonzero) for k in ("sensors.q_drift_sigma_deg", "sensors.u_drift_sigma")),
    "rudder_servo": (("vehicle.rudder_time_constant", _nonzero), ("vehicle.rudder_rate_max_deg", _finite)),
    "current_gm": (("environment.current_speed_sigma", _nonzero), ("environment.current_dir_sigma_deg", _nonzero)),
}
SWITCH_KEYS = tuple(k for pairs in SWITCHES.values() for k, _ in pairs)


def model_switches(values: Mapping[str, Any]) -> dict[str, bool]:
    """The switches of `Options` from config values (scalars, or arrays over the runs of a
    variant): a switch is on when its model is on in any run. Keys missing from `values`: off."""
    return {name: any(bool(np.any(test(np.asarray(values[k], float))))
                      for k, test in pairs if values.get(k) is not None)
            for name, pairs in SWITCHES.items()}


def options_from_values(values: Mapping[str, Any]) -> Options:
    """Options from a flat dict of config values (key -> value, as `Config.values`)."""
    return Options(**{name: values[key] for name, key in OPTION_KEYS.items()}, **model_switches(values))


def default_options(**changes) -> Options:
    """The schema defaults, with `changes` by field name (e.g. ``actuation="mma"``), validated."""
    from mmauv_jax.config import schema  # read at call time: schema takes its choices from here

    return dataclasses.replace(options_from_values({f.key: f.default for f in schema.FIELDS}),
                               **changes)
