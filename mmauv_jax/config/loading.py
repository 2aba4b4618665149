"""TOML configs and `--set key=value` overrides, validated before any compute.

A config file holds the schema sections (`[vehicle]`, `[environment]`, `[control]`,
`[manual]`, `[failure]`, `[scenario]`, keys as in `mmauv_jax.config.schema`) and, for the commands that
use them, the tables `[sweep]`, `[tune]`, `[study]` and `[output]`, which this module passes on
as plain dicts for their own validation. Anything else is an error that names the key.

    cfg = load_config("run.toml", ["control.u_ref=2", "vehicle.m_p=4"])
    params, opts = cfg.params(), cfg.options()

Every error is a `ConfigError` whose message names the field and the allowed range; the CLI
prints it and exits with code 2.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from mmauv_jax.config import schema
from mmauv_jax.config.errors import ConfigError  # importable from here as before
from mmauv_jax.config.options import Options, check_choice, check_step_counts, options_from_values
from mmauv_jax.config.params import Params, default_values, params_from_values, resolve_derived

EXTRA_TABLES = ("sweep", "tune", "study", "output")


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not _is_axis_spec(v):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _is_axis_spec(v) -> bool:
    return isinstance(v, dict) and ("start" in v or "stop" in v or "num" in v or "dist" in v)


def suggest_key(key: str) -> str:
    import difflib

    names = list(schema.FIELD_BY_KEY) + list(schema.ALIASES)
    close = difflib.get_close_matches(key, names, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_value(key: str, value: Any) -> Any:
    """Type- and range-check one value (a scalar, or an array of sweep values) for `key`.

    Returns the value normalised (floats for numbers, tuple for vec3). Raises ConfigError.
    """
    if key in schema.ALIAS_RANGES:
        lo, hi, lo_open = schema.ALIAS_RANGES[key]
        allowed = schema.alias_range_text(key)
        arr = _as_float_array(key, value, f"a number in {allowed}")
        above_lo = arr > lo if lo_open else arr >= lo
        if np.any(~above_lo) or np.any(arr > hi):
            raise ConfigError(f"{key} = {_show(value)} is out of range: allowed {allowed}")
        return arr if arr.ndim else float(arr)
    f = schema.FIELD_BY_KEY.get(key)
    if f is None:
        raise ConfigError(f"unknown key {key!r}{suggest_key(key)}")
    if value is None and f.derived:
        return None
    if f.kind in ("bool", "static_bool"):
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, (list, tuple, np.ndarray)) and f.kind == "bool" and all(
                isinstance(v, (bool, np.bool_)) for v in np.ravel(value)):
            return np.asarray(value, dtype=bool)
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: allowed true or false")
    if f.kind == "choice":
        return check_choice(key, value).value  # a plain string in the config values
    if f.kind == "vec3":
        arr = _as_float_array(key, value, f.range_text())
        if arr.shape[-1:] != (3,):
            raise ConfigError(f"{key} = {_show(value)} must be {f.range_text()}")
        _check_range(f, arr, value)
        return tuple(float(v) for v in arr) if arr.ndim == 1 else arr
    arr = _as_float_array(key, value, f.range_text())
    _check_range(f, arr, value)
    if f.integer and np.any(arr != np.round(arr)):
        raise ConfigError(f"{key} = {_show(value)} is not a whole number: allowed {f.range_text()}")
    return float(arr) if arr.ndim == 0 else arr


def _show(v) -> str:
    if isinstance(v, np.ndarray):
        return np.array2string(v, threshold=6)
    return repr(v)


def _as_float_array(key, value, allowed) -> np.ndarray:
    if isinstance(value, (bool, np.bool_, str)):
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: allowed {allowed}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: allowed {allowed}") from None
    if arr.dtype == object:
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: allowed {allowed}")
    return arr


def _check_range(f: schema.Field, arr: np.ndarray, value) -> None:
    if np.any(np.isnan(arr)):
        raise ConfigError(f"{f.key} = {_show(value)} is not a number: allowed {f.range_text()}")
    low_bad = arr <= f.lo if f.lo_open else arr < f.lo
    if np.any(low_bad) or np.any(arr > f.hi):
        raise ConfigError(f"{f.key} = {_show(value)} is out of range: allowed {f.range_text()}"
                          + (f" {f.unit}" if f.unit != "-" else ""))


def check_consistency(values: Mapping[str, Any]) -> None:
    """Cross-field checks on resolved values (scalars or arrays over a batch)."""
    length = np.asarray(values["vehicle.length"], float)
    r_max = np.asarray(values["vehicle.r_max"], float)
    if np.any(r_max > 0.5 * length + 1e-12):
        raise ConfigError(
            f"vehicle.r_max = {_show(values['vehicle.r_max'])} m is longer than the hull allows: "
            f"allowed [0, l/2] = [0, {float(np.min(0.5 * length)):g}] m (vehicle.length / 2)")
    r_bg = np.asarray(values["vehicle.r_bg"], float)
    if np.any(r_bg[..., 2] <= 0):
        raise ConfigError("vehicle.r_bg z-component must be > 0 (centre of gravity below CO): "
                          f"got {_show(values['vehicle.r_bg'])}")
    st, am = np.asarray(values["vehicle.alpha_stall_deg"]), np.asarray(values["vehicle.alpha_max_deg"])
    if np.any(am <= st):
        raise ConfigError(f"vehicle.alpha_max_deg = {_show(values['vehicle.alpha_max_deg'])} must "
                          f"be > vehicle.alpha_stall_deg = {_show(values['vehicle.alpha_stall_deg'])}")
    dmax = np.asarray(values["vehicle.delta_max_deg"], float)
    stuck = np.asarray(values["failure.stuck_dp_deg"], float)
    if np.any(np.abs(stuck) > dmax):
        raise ConfigError(f"failure.stuck_dp_deg = {_show(values['failure.stuck_dp_deg'])} is out of "
                          f"range: allowed [-delta_max, delta_max] = [-{float(np.min(dmax)):g}, "
                          f"{float(np.min(dmax)):g}] deg (vehicle.delta_max_deg)")
    t_lo = np.asarray(values.get("vehicle.thrust_min", -np.inf), float)
    t_hi = np.asarray(values.get("vehicle.thrust_max", np.inf), float)
    if np.any(t_lo >= t_hi):
        raise ConfigError(f"vehicle.thrust_min = {_show(values['vehicle.thrust_min'])} N must be < "
                          f"vehicle.thrust_max = {_show(values['vehicle.thrust_max'])} N")
    check_step_counts(float(values["scenario.t_end"]), float(values["scenario.dt"]),
                      float(values["scenario.output_every_s"]))


def parse_override(text: str) -> tuple[str, Any]:
    """'key=value' with value in TOML syntax (1.5, true, [0, 0, 0.1], "pd"); bare words are strings."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ConfigError(f"--set {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


@dataclasses.dataclass(frozen=True)
class Config:
    """A validated config: the schema values (flat dict, derived defaults still None where unset)
    and the extra tables (`sweep`, `tune`, `study`, `output`) as given."""

    values: Mapping[str, Any]
    tables: Mapping[str, Any]
    source: str | None = None
    explicit: frozenset = frozenset()  # keys set by the file or --set

    def resolved(self) -> dict[str, Any]:
        return resolve_derived(self.values)

    def params(self) -> Params:
        opts = self.options()
        return params_from_values(self.resolved(), opts.jnp_dtype)

    def options(self) -> Options:
        return options_from_values(self.values)

    def with_values(self, changes: Mapping[str, Any]) -> "Config":
        values = dict(self.values)
        values.update(changes)
        return dataclasses.replace(self, values=values,
                                   explicit=self.explicit | frozenset(changes))

    def to_toml_dict(self) -> dict[str, Any]:
        """The resolved config as nested tables, ready for `io.dump_toml`."""
        out: dict[str, Any] = {}
        for key, v in self.resolved().items():
            section, name = key.split(".", 1)
            if isinstance(v, np.ndarray):
                v = v.tolist()
            if isinstance(v, tuple):
                v = list(v)
            out.setdefault(section, {})[name] = v
        for name, table in self.tables.items():
            out[name] = table
        return out


def load_config(path: str | Path | None = None, overrides: Iterable[str] = (),
                allowed_tables: Iterable[str] = EXTRA_TABLES) -> Config:
    """Read a TOML file (or start from the Table 4 defaults), apply `--set` overrides, validate."""
    raw: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file {str(p)!r} not found")
        try:
            raw = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return config_from_dict(raw, overrides, allowed_tables, source=None if path is None else str(path))


def config_from_dict(raw: Mapping[str, Any], overrides: Iterable[str] = (),
                     allowed_tables: Iterable[str] = EXTRA_TABLES, source: str | None = None) -> Config:
    allowed_tables = tuple(allowed_tables)
    values = default_values()
    tables: dict[str, Any] = {}
    explicit: set[str] = set()
    for section, body in raw.items():
        if section in allowed_tables:
            if not isinstance(body, dict):
                raise ConfigError(f"[{section}] must be a table")
            tables[section] = dict(body)
            continue
        if section not in schema.SECTIONS:
            known = ", ".join(f"[{s}]" for s in schema.SECTIONS + allowed_tables)
            raise ConfigError(f"unknown table [{section}]: allowed {known}")
        if not isinstance(body, dict):
            raise ConfigError(f"[{section}] must be a table, got {body!r}")
        for key, v in _flatten(body, section + ".").items():
            values[key] = check_value(key, v)
            explicit.add(key)
    for text in overrides:
        key, v = parse_override(text)
        top = key.split(".", 1)[0]
        if top in allowed_tables:
            _set_nested(tables, key, v)
            continue
        values[key] = check_value(key, v)
        explicit.add(key)
    for alias, field in schema.ALIAS_FIELD.items():
        if alias in values and field in explicit:
            raise ConfigError(f"{alias} and {field} are both set: give one of them")
    check_consistency(resolve_derived(values))
    return Config(values, tables, source, frozenset(explicit))


def _set_nested(tables: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = tables
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--set {key}: {part} is not a table")
    node[parts[-1]] = value


def describe_fields() -> str:
    """A table of every key, default, unit and range (for `mmauv keys`)."""
    lines = []
    for f in schema.FIELDS:
        default = "derived" if f.default is None else (
            f"{f.default:g}" if isinstance(f.default, float) and math.isfinite(f.default)
            else repr(f.default))
        lines.append(f"{f.key:32s} {default:>14s}  {f.unit:8s} {f.range_text():28s} {f.doc}")
    for k, doc in schema.ALIASES.items():
        lines.append(f"{k:32s} {'-':>14s}  {schema.ALIAS_UNITS.get(k, '-'):8s} "
                     f"{schema.alias_range_text(k):28s} {doc}")
    return "\n".join(lines)
