"""Parameter pytrees (Tables 4.1-4.3).

* `Params`: frozen dataclass pytree, one section per config table (`vehicle`, `environment`,
  `control`, `manual`, `failure`, `scenario`, `sensors`). Every leaf is a jax array: a scalar (or a (3,)
  vector for `vec3` fields) for one run, with a leading batch axis in a sweep.
* The static choices (actuation mode, depth law, integrator, dt, horizon, decimation, dtype) are
  `options.Options`.

The section dataclasses are generated from `schema.FIELDS`, so the schema stays the one place
where a parameter, its default, unit and range are written down.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config import schema


def _make_section(section: str):
    names = [f.name for f in schema.FIELDS if f.section == section and not f.is_static]
    cls = dataclasses.make_dataclass(
        section.capitalize() + "Params", [(n, Any) for n in names], frozen=True
    )
    cls.__doc__ = f"Continuous `{section}.*` parameters (see `mmauv_jax.config.schema`)."
    cls.__module__ = __name__
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


VehicleParams = _make_section("vehicle")
EnvironmentParams = _make_section("environment")
ControlParams = _make_section("control")
ManualParams = _make_section("manual")
FailureParams = _make_section("failure")
ScenarioParams = _make_section("scenario")
SensorsParams = _make_section("sensors")
_SECTION_CLASSES = {
    "vehicle": VehicleParams,
    "environment": EnvironmentParams,
    "control": ControlParams,
    "manual": ManualParams,
    "failure": FailureParams,
    "scenario": ScenarioParams,
    "sensors": SensorsParams,
}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Params:
    """All continuous parameters of one run (or of a batch, with a leading axis on every leaf)."""

    vehicle: Any
    environment: Any
    control: Any
    manual: Any
    failure: Any
    scenario: Any
    sensors: Any
    # scenario.reference = "replay" only: the actuator histories (config/replay.py ReplayInputs);
    # None (no leaves) otherwise, so every other program is unchanged
    replay: Any = None


def resolve_derived(values: Mapping[str, Any]) -> dict[str, Any]:
    """Fill the derived defaults of one run or of a batch (numpy arrays with a leading axis).

    Returns a new dict; `vehicle.sigma_p`, if present, is turned into `vehicle.m_p`, and
    `environment.current_speed` / `current_dir_deg` into `environment.current_ned`.
    """
    out = dict(values)
    if any(k in out for k in ("environment.current_speed", "environment.current_dir_deg")):
        speed = np.asarray(out.pop("environment.current_speed", 0.0), float)
        direction = np.deg2rad(np.asarray(out.pop("environment.current_dir_deg", 0.0), float))
        speed, direction = np.broadcast_arrays(speed, direction)
        # exact zeros at multiples of 90 deg: sin(pi) = 1.2e-16 would be a cross-track current
        # that excites the (unstable, uncontrolled) lateral mode of a head-on run
        c, sn = np.cos(direction), np.sin(direction)
        c, sn = np.where(np.abs(c) < 1e-12, 0.0, c), np.where(np.abs(sn) < 1e-12, 0.0, sn)
        out["environment.current_ned"] = np.stack([speed * c, speed * sn, np.zeros_like(speed)], axis=-1)
    if "vehicle.sigma_p" in out:
        out["vehicle.m_p"] = np.asarray(out.pop("vehicle.sigma_p"), float) * np.asarray(
            out["vehicle.m_v"], float
        )
    length = np.asarray(out["vehicle.length"], float)
    if out.get("vehicle.r_max") is None:
        out["vehicle.r_max"] = 0.5 * length
    if out.get("vehicle.r_bdp") is None:
        zeros = np.zeros_like(length)
        out["vehicle.r_bdp"] = np.stack([-0.5 * length, zeros, zeros], axis=-1)
    if out.get("control.lookahead") is None:
        kp = np.asarray(out["control.K_pz"], float)
        with np.errstate(divide="ignore", over="ignore"):  # a tiny K_pz: range-checked after
            out["control.lookahead"] = np.where(kp > 0, 1.0 / np.where(kp > 0, kp, 1.0), 1.0)
    return out


def default_values() -> dict[str, Any]:
    """Schema defaults as a flat dict key -> value (derived defaults still None)."""
    return {f.key: f.default for f in schema.FIELDS}


def params_from_values(values: Mapping[str, Any], dtype=jnp.float64) -> Params:
    """Build `Params` from a resolved flat dict (no None left). Leaves keep any batch axis."""
    sections: dict[str, dict[str, Any]] = {s: {} for s in _SECTION_CLASSES}
    for f in schema.FIELDS:
        if f.is_static:
            continue
        v = values[f.key]
        if f.kind == "bool":
            v = np.asarray(v, dtype=float)
        sections[f.section][f.name] = jnp.asarray(np.asarray(v, dtype=float), dtype=dtype)
    return Params(**{s: cls(**sections[s]) for s, cls in _SECTION_CLASSES.items()})


def default_params(dtype=jnp.float64) -> Params:
    """Table 4.1-4.3 parameters for one run."""
    return params_from_values(resolve_derived(default_values()), dtype)


def replace(params: Params, **changes: Any) -> Params:
    """Return a copy with dotted-key changes, e.g. ``replace(p, **{"vehicle.m_p": 4.0})``."""
    sections = {s: getattr(params, s) for s in _SECTION_CLASSES}
    sections["replay"] = params.replay
    for key, value in changes.items():
        section, name = key.split(".", 1)
        old = getattr(sections[section], name)
        sections[section] = dataclasses.replace(
            sections[section], **{name: jnp.asarray(value, dtype=old.dtype)}
        )
    return Params(**sections)


def deg(x):
    return x * (math.pi / 180.0)
