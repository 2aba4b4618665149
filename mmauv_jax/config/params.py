"""Parameter pytrees (Tables 4.1-4.3) and static options.

* `Params`: frozen dataclass pytree, one section per config table (`vehicle`, `environment`,
  `control`, `manual`, `failure`, `scenario`). Every leaf is a jax array: a scalar (or a (3,)
  vector for `vec3` fields) for one run, with a leading batch axis in a sweep.
* `Options`: frozen, hashable dataclass of the discrete choices (actuation mode, depth law,
  integrator, dt, horizon, decimation, dtype). It is a static argument: one compile per value.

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
_SECTION_CLASSES = {
    "vehicle": VehicleParams,
    "environment": EnvironmentParams,
    "control": ControlParams,
    "manual": ManualParams,
    "failure": FailureParams,
    "scenario": ScenarioParams,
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


@dataclasses.dataclass(frozen=True)
class Options:
    """Static choices: changing one recompiles. Field meanings are in `schema.FIELDS`."""

    actuation: str = "combined"
    depth_law: str = "pi_sat"
    dive_plane_law: str = "explicit"
    pitch_law: str = "open_loop"
    z_integrator: str = "heading"
    z_limiter: str = "none"
    preload: bool = False
    theta_max_form: str = "consistent"
    mma_gain_mass: str = "m_p"
    reference: str = "depth_steps"
    t_end: float = 600.0
    dt: float = 0.01
    integrator: str = "euler"
    output_every_s: float = 1.0
    damping_rows: str = "all"
    dtype: str = "float64"
    smooth: bool = False  # smooth variants of saturations and end stops (for gradients)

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
    def jnp_dtype(self):
        return jnp.float64 if self.dtype == "float64" else jnp.float32


_OPTION_KEYS = {
    "control.actuation": "actuation",
    "control.depth_law": "depth_law",
    "control.dive_plane_law": "dive_plane_law",
    "control.pitch_law": "pitch_law",
    "control.z_integrator": "z_integrator",
    "control.z_limiter": "z_limiter",
    "control.preload": "preload",
    "control.theta_max_form": "theta_max_form",
    "control.mma_gain_mass": "mma_gain_mass",
    "scenario.reference": "reference",
    "scenario.t_end": "t_end",
    "scenario.dt": "dt",
    "scenario.integrator": "integrator",
    "scenario.output_every_s": "output_every_s",
    "scenario.damping_rows": "damping_rows",
    "scenario.dtype": "dtype",
}
assert set(_OPTION_KEYS) == set(schema.STATIC_KEYS)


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
        with np.errstate(divide="ignore"):
            out["control.lookahead"] = np.where(kp > 0, 1.0 / np.where(kp > 0, kp, 1.0), 1.0)
    return out


def default_values() -> dict[str, Any]:
    """Schema defaults as a flat dict key -> value (derived defaults still None)."""
    return {f.key: f.default for f in schema.FIELDS}


def options_from_values(values: Mapping[str, Any]) -> Options:
    return Options(**{attr: values[key] for key, attr in _OPTION_KEYS.items()})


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


def default_options(**changes) -> Options:
    return dataclasses.replace(options_from_values(default_values()), **changes)


def replace(params: Params, **changes: Any) -> Params:
    """Return a copy with dotted-key changes, e.g. ``replace(p, **{"vehicle.m_p": 4.0})``."""
    sections = {s: getattr(params, s) for s in _SECTION_CLASSES}
    for key, value in changes.items():
        section, name = key.split(".", 1)
        old = getattr(sections[section], name)
        sections[section] = dataclasses.replace(
            sections[section], **{name: jnp.asarray(value, dtype=old.dtype)}
        )
    return Params(**sections)


def deg(x):
    return x * (math.pi / 180.0)
