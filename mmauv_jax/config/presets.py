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

A preset may also bring its vehicle's autopilot (`AUTOPILOT`): the REMUS presets fly PVS's
depth-heading autopilot (control.depth_law = heading_law = "pvs", to scenario.depth_cmd and
heading_cmd_deg), not the thesis's laws tuned for another hull. The two laws are one default:
`config.loading` applies them only to a config that sets neither law and flies what that
autopilot flies (stern planes: control.actuation = "dp", scenario.reference = "depth_steps",
neither swept); a config that sets one law (e.g. depth_law = "pi_sat" with a moving mass) keeps
the schema default of the other.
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

PRESETS: dict[str, dict[str, Any]] = {
    "lovdal2021": {},
    "remus100": {**_REMUS100, "vehicle.preset": "remus100"},
    # the physical form: all Munk moments, the full propeller roll moment
    "remus100_physical": {**_REMUS100, "vehicle.preset": "remus100_physical",
                          "vehicle.prop_roll_scale": 1.0},
}


_PVS_AUTOPILOT = {"control.depth_law": "pvs", "control.heading_law": "pvs"}
AUTOPILOT: dict[str, dict[str, Any]] = {
    "lovdal2021": {},  # the schema defaults: the thesis's laws
    "remus100": _PVS_AUTOPILOT,
    "remus100_physical": _PVS_AUTOPILOT,
}
# what the autopilot defaults need, and the keys whose setting (or sweeping) turns them off
AUTOPILOT_NEEDS = {"control.actuation": "dp", "scenario.reference": "depth_steps"}
AUTOPILOT_KEYS = ("control.depth_law", "control.heading_law")


def autopilot_applies(name: str, values: dict[str, Any], explicit: set[str], swept: set[str]) -> bool:
    """Whether preset `name`'s autopilot sets the laws of a config with `values`, whose keys
    `explicit` the user set and `swept` are sweep axes (see the module docstring)."""
    if not AUTOPILOT[name] or (explicit | swept) & set(AUTOPILOT_KEYS):
        return False
    return all(key not in swept and getattr(values.get(key), "value", values.get(key)) == want
               for key, want in AUTOPILOT_NEEDS.items())


def preset_values(name: str) -> dict[str, Any]:
    """The table of preset `name` (key -> value); the caller has validated the name."""
    return dict(PRESETS[name])


def preset_toml(name: str) -> str:
    """The preset as TOML tables, ready to paste into a config: its table, then (REMUS) the
    REMUS-only keys at their defaults; lovdal2021: the thesis vehicle's keys at their defaults."""
    import tomli_w

    from mmauv_jax.config import schema

    values: dict[str, Any] = {"vehicle.preset": name, **AUTOPILOT[name]}
    if name == "lovdal2021":
        values.update({f.key: f.default for f in schema.FIELDS if f.section == "vehicle" and
                       f.default is not None and not f.doc.startswith("REMUS") and f.key not in values})
    else:
        values.update(PRESETS[name])
        values.update({f.key: f.default for f in schema.FIELDS
                       if f.doc.startswith("REMUS") and f.key not in values})
    tables: dict[str, dict[str, Any]] = {}
    for key, v in values.items():
        section, leaf = key.split(".", 1)
        tables.setdefault(section, {})[leaf] = list(v) if isinstance(v, tuple) else v
    return tomli_w.dumps(tables)
