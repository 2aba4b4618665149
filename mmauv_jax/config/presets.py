"""Vehicle presets: `vehicle.preset` names a table of config keys (data, never code) that
replaces the schema defaults of the keys a config does not set itself.

A user copies a table (`mmauv keys --preset remus100` prints it as TOML) into a config and edits
it into their own vehicle. `lovdal2021` is the schema defaults themselves (the thesis vehicle,
Tables 4.1-4.2): an empty table. The REMUS 100 numbers are Fossen (2021) §8.4.2 as
PythonVehicleSimulator sets them; the mass and added masses are the prolate-spheroid and Lamb
k-factor values of L = 1.6 m, D = 0.19 m, rho = 1026 kg/m^3 (model/remus100.py computes them:
`spheroid_mass`, `lamb_added_mass`; tests/model/test_remus100.py checks these numbers).
The REMUS-only keys (vehicle.C_rudder ... vehicle.fin_time_constant, control.rpm) keep their
schema defaults, which are the REMUS values.
"""
from __future__ import annotations

from typing import Any

_REMUS100: dict[str, Any] = {
    "environment.rho_w": 1026.0,
    "environment.g": 9.81,
    "vehicle.m_v": 31.029384975800244,  # 4/3 pi rho (L/2) (D/2)^2
    "vehicle.m_p": 1e-9,  # no moving mass (the lower bound): PVS's 6-DOF model
    "vehicle.length": 1.6,
    "vehicle.width": 0.19,  # hull diameter D
    "vehicle.height": 0.19,
    "vehicle.r_bg": (0.0, 0.0, 0.02),
    "vehicle.r_bb": (0.0, 0.0, 0.0),
    "vehicle.neutral_buoyancy": True,
    "vehicle.X_udot": 0.8389085933377652,  # Lamb's k1 m
    "vehicle.Y_vdot": 29.43763661573727,  # k2 m
    "vehicle.Z_wdot": 29.43763661573727,
    "vehicle.K_pdot": 0.03360482392879167,  # 0.3 I_x
    "vehicle.M_qdot": 3.4262101147236135,  # k' I_y
    "vehicle.N_rdot": 3.4262101147236135,
    "vehicle.T_surge": 20.0,
    "vehicle.T_sway": 20.0,
    "vehicle.T_heave": 20.0,
    "vehicle.T_yaw": 1.0,
    "vehicle.zeta_roll": 0.3,
    "vehicle.zeta_pitch": 0.8,
    "vehicle.A_dp": 0.0133,  # two stern planes of 0.00665 m^2
    "vehicle.C_dp": 0.7,  # stern-plane lift coefficient CL_delta_s
    "vehicle.delta_max_deg": 15.0,
    "vehicle.rudder": True,
    "vehicle.rudder_max_deg": 15.0,
    "vehicle.A_rudder": 0.0133,
    "control.actuation": "dp",  # the (tiny) mass held at the centre
}

# Seaglider sg195 (logs of UWOceanTech/Student-Seaglider-Center, 2024_11_19_Tropics, p1950040.log:
# $MASS 54002 g, $RHO 1.023, $HD_A/B/C, $PITCH_GAIN 24 deg/cm, $PITCH_CNV, $VBD_CNV, $ROLL_CNV and
# the $GC motor times); the estimates are marked and argued in DESIGN.md "Underwater glider".
SEAGLIDER_MASS = 54.002  # kg, $MASS
SEAGLIDER_BATTERY = 10.0  # kg, estimated: the moving battery pack
SEAGLIDER_LENGTH = 1.8  # m, the flight model's l (the basestation's glider_length)
SEAGLIDER_RHO = 1023.0  # kg/m^3, $RHO
_SEAGLIDER: dict[str, Any] = {
    "vehicle.preset": "seaglider",
    "environment.rho_w": SEAGLIDER_RHO,
    "environment.g": 9.81,
    "vehicle.m_v": SEAGLIDER_MASS - SEAGLIDER_BATTERY,
    "vehicle.m_p": SEAGLIDER_BATTERY,
    "vehicle.length": SEAGLIDER_LENGTH,
    # the prolate spheroid of the glider's volume (m / rho) and length: D = sqrt(6 V / (pi l))
    "vehicle.width": 0.23666364098197423,
    "vehicle.height": 0.23666364098197423,
    "vehicle.neutral_buoyancy": True,  # neutral at vbd_cc = 0 ($C_VBD)
    # hull CG: (m_v z_g + m_p e) = m_p / PITCH_GAIN, the static pitch of 24 deg per cm of battery
    "vehicle.r_bg": (0.0, 0.0, 0.0031528661114913646),
    "vehicle.r_bb": (0.0, 0.0, 0.0),
    "vehicle.r_bl": (-0.2, 0.0, 0.0),  # estimated: the wings aft of CO
    "vehicle.side_force_x": -0.6,  # estimated: the vertical tail fin
    "vehicle.battery_offset": 0.01,  # estimated
    "vehicle.r_max": 0.05,  # symmetric rail: $PITCH_MIN/MAX give -3.2 ... +8.4 cm about $C_PITCH
    "vehicle.mma_speed_max": 0.0082,  # m/s: 7.5 cm in 9.2 s ($GC pitch_secs)
    # Lamb's k-factors of that spheroid (model/remus100.lamb_added_mass, roll ratio 0.3)
    "vehicle.X_udot": 1.7066201424435161,
    "vehicle.Y_vdot": 50.791671157868734,
    "vehicle.Z_wdot": 50.791671157868734,
    "vehicle.K_pdot": 0.09073904050054633,
    "vehicle.M_qdot": 7.365386602177828,
    "vehicle.N_rdot": 7.365386602177828,
    # translation: the flight model's drag, lift and side force only (no linear damping)
    "vehicle.T_surge": float("inf"),
    "vehicle.T_sway": float("inf"),
    "vehicle.T_heave": float("inf"),
    "vehicle.T_yaw": 5.0,  # estimated
    "vehicle.zeta_roll": 0.5,  # estimated
    "vehicle.zeta_pitch": 0.5,  # estimated
    "vehicle.A_dp": 0.0,  # no planes
    "vehicle.hd_a": 0.0038000001,
    "vehicle.hd_b": 0.0099999998,
    "vehicle.hd_c": 9.8500004e-06,
    "vehicle.vbd_min_cc": -307.0,  # ($VBD_MAX - $C_VBD) $VBD_CNV
    "vehicle.vbd_max_cc": 541.0,  # ($VBD_MIN - $C_VBD) $VBD_CNV
    "vehicle.vbd_pump_rate": 1.1,  # cc/s: 146.6 cc in 128-136 s at 1000 m
    "vehicle.vbd_bleed_rate": 2.7,  # cc/s: 146.6 cc in 55 s
    "vehicle.battery_roll_max_deg": 50.0,  # $ROLL_MIN/MAX: -56 ... +44 deg about $C_ROLL_DIVE
    "vehicle.battery_roll_rate_deg": 18.0,  # 40 deg in 2.2 s ($GC roll_secs)
    "scenario.reference": "glide",
    "scenario.max_pitch_deg": 85.0,
    "scenario.max_depth_error": float("inf"),  # the cycle leaves its target depth by design
}

PRESETS: dict[str, dict[str, Any]] = {
    "lovdal2021": {},
    "remus100": {**_REMUS100, "vehicle.preset": "remus100"},
    # the physical form: all Munk moments, the full propeller roll moment
    "remus100_physical": {**_REMUS100, "vehicle.preset": "remus100_physical",
                          "vehicle.prop_roll_scale": 1.0},
    "seaglider": _SEAGLIDER,
}


def preset_values(name: str) -> dict[str, Any]:
    """The table of preset `name` (key -> value); the caller has validated the name."""
    return dict(PRESETS[name])


def preset_toml(name: str) -> str:
    """The preset as TOML tables, ready to paste into a config: its table, then (REMUS) the
    REMUS-only keys at their defaults; lovdal2021: the thesis vehicle's keys at their defaults."""
    import tomli_w

    from mmauv_jax.config import schema

    values: dict[str, Any] = {"vehicle.preset": name}
    if name == "lovdal2021":
        values.update({f.key: f.default for f in schema.FIELDS if f.section == "vehicle" and
                       f.default is not None and not f.doc.startswith(("REMUS", "glider"))
                       and f.key not in values})
    else:
        values.update(PRESETS[name])
        own = "glider" if name == "seaglider" else "REMUS"
        values.update({f.key: f.default for f in schema.FIELDS
                       if f.doc.startswith(own) and f.key not in values})
    tables: dict[str, dict[str, Any]] = {}
    for key, v in values.items():
        section, leaf = key.split(".", 1)
        tables.setdefault(section, {})[leaf] = list(v) if isinstance(v, tuple) else v
    return tomli_w.dumps(tables)
