"""TOML configs and `--set key=value` overrides, validated before any compute.

A config file holds the schema sections (`[vehicle]`, `[environment]`, `[control]`,
`[manual]`, `[failure]`, `[scenario]`, keys as in `mmauv_jax.config.schema`) and, for the commands that
use them, the tables `[sweep]`, `[tune]`, `[design]`, `[study]` and `[output]`, which this module passes on
as plain dicts for their own validation. Anything else is an error that names the key.

    cfg = load_config("run.toml", ["control.u_ref=2", "vehicle.m_p=4"])
    params, opts = cfg.params(), cfg.options()

Every error is a `ConfigError` whose message names the field and the allowed range; the CLI
prints it and exits with code 2.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import textwrap
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from mmauv_jax.config import presets, schema
from mmauv_jax.config.errors import ConfigError, show_bad, show_value  # ConfigError: importable here too
from mmauv_jax.config.options import (
    Options,
    check_choice,
    check_points,
    check_profile,
    check_step_counts,
    options_from_values,
)
from mmauv_jax.config.params import Params, default_values, params_from_values, resolve_derived

EXTRA_TABLES = ("sweep", "tune", "design", "fit", "study", "output")
ALLOWED_WIDTH = 50  # `mmauv keys`: the widest "allowed" column before it wraps
MIN_ALLOWED_WIDTH = 20  # ... and the narrowest (narrower, the allowed values go below the key)
MIN_ALLOWED_INLINE = 24  # ... beside a "meaning" column, which is at least
MIN_MEANING_WIDTH = 40  # this wide (else each meaning goes on lines below its key)
# the key each derived default is computed from (params.resolve_derived), for messages
DERIVED_FROM = {"vehicle.r_max": "vehicle.length", "vehicle.r_bdp": "vehicle.length",
                "control.lookahead": "control.K_pz"}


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
    """' (did you mean ...?)' for an unknown key: first the same name in another table
    ('control.rudder' -> 'vehicle.rudder'), then the nearest key, then the nearest name."""
    import difflib

    names = list(schema.FIELD_BY_KEY) + list(schema.ALIASES)
    leaf = key.rsplit(".", 1)[-1]
    same = [n for n in names if n.split(".", 1)[1] == leaf]
    if same:
        return f" (did you mean {same[0]!r}?)"
    close = difflib.get_close_matches(key, names, n=1)
    if not close:  # the table left out or misspelt ('u_ref'): match the name after the dot
        by_leaf = {n.split(".", 1)[1]: n for n in reversed(names)}
        close = [by_leaf[m] for m in difflib.get_close_matches(leaf, list(by_leaf), n=1)]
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
        bad = ~above_lo | (arr > hi)
        if np.any(bad):
            raise ConfigError(f"{key} = {show_bad(value, bad)} is out of range: allowed {allowed}")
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
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected true or false")
    if f.kind == "choice":
        return check_choice(key, value).value  # a plain string in the config values
    if f.kind == "static_points":
        return check_points(key, value)
    if f.kind == "static_profile":
        return check_profile(key, value)
    if f.kind == "static_path":
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected {f.range_text()}")
        return value
    if f.kind == "vec3":
        arr = _as_float_array(key, value, _expected(f))
        if arr.shape[-1:] != (3,):
            raise ConfigError(f"{key} = {_show(value)} must be {f.range_text()}")
        _check_range(f, arr, value)
        return tuple(float(v) for v in arr) if arr.ndim == 1 else arr
    arr = _as_float_array(key, value, _expected(f))
    if f.kind == "static_float" and arr.ndim:
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected one number in "
                          f"{f.range_text()} {f.unit} (a list of values is a sweep axis: [sweep.axes])")
    _check_range(f, arr, value)
    if f.integer and np.any(arr != np.round(arr)):
        raise ConfigError(f"{key} = {_show(value)} is not a whole number: allowed {f.range_text()}")
    return float(arr) if arr.ndim == 0 else arr


def _expected(f: schema.Field) -> str:
    unit = f" {f.unit}" if f.unit != "-" else ""
    if f.kind == "vec3":
        return f"{f.range_text()}{unit}"
    return f"a number in {f.range_text()}{unit}"


def check_scalar_value(key: str, value: Any) -> Any:
    """`check_value` for one run's config value: a number (or 3 for a vector), never a batch."""
    out = check_value(key, value)
    f = schema.FIELD_BY_KEY.get(key)
    shape = np.shape(out) if isinstance(out, np.ndarray) else ()
    if f is not None and f.kind == "vec3":
        ok = out is None or isinstance(out, tuple)
    else:
        ok = shape == ()
    if not ok:
        what = _expected(f) if f is not None and f.kind not in ("bool", "static_bool") else (
            "true or false" if f is not None else "a number")
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected {what}, one value "
                          f"(to run several values, make {key} an axis in [sweep.axes])")
    return out


def _show(v) -> str:
    return show_value(v)


def _as_float_array(key, value, allowed) -> np.ndarray:
    if isinstance(value, (bool, np.bool_, str)):
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected {allowed}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected {allowed}") from None
    if arr.dtype == object:
        raise ConfigError(f"{key} = {_show(value)} has the wrong type: expected {allowed}")
    return arr


def _check_range(f: schema.Field, arr: np.ndarray, value) -> None:
    # one flag per value: a vector is bad as a whole; a batch (sweep) names its first bad value
    per_value = (lambda m: m.any(-1)) if f.kind == "vec3" else (lambda m: m)
    nan = per_value(np.isnan(arr))
    if np.any(nan):
        raise ConfigError(f"{f.key} = {show_bad(value, nan)} is not a number: allowed {f.range_text()}")
    bad = per_value((arr <= f.lo if f.lo_open else arr < f.lo) | (arr > f.hi))
    if np.any(bad):
        raise ConfigError(f"{f.key} = {show_bad(value, bad)} is out of range: allowed {f.range_text()}"
                          + (f" {f.unit}" if f.unit != "-" else ""))


def check_consistency(values: Mapping[str, Any]) -> None:
    """Cross-field checks on resolved values (scalars or arrays over a batch)."""
    for f in schema.FIELDS:  # a derived default must be in range too (lookahead = 1/K_pz)
        if f.derived and values.get(f.key) is not None:
            try:
                check_value(f.key, values[f.key])
            except ConfigError as exc:
                src = DERIVED_FROM.get(f.key, "")
                raise ConfigError(f"{exc}: it is derived ({f.doc}) from {src} = "
                                  f"{_show(values.get(src))}; set {f.key}, or {src} in its range") from None
    # over a sweep's runs each check names the first bad run's values and how many runs fail
    def at(key, bad):
        v = values.get(key)
        arr = np.asarray(v, float)
        per_run = bad.ndim and arr.ndim > (1 if key == "vehicle.r_bg" else 0)
        return show_value(arr[int(np.argmax(bad))] if per_run else v)

    def runs(bad):
        return f" ({int(bad.sum())} of {bad.size} runs)" if bad.size > 1 else ""

    length = np.asarray(values["vehicle.length"], float)
    r_max = np.asarray(values["vehicle.r_max"], float)
    bad = np.asarray(r_max > 0.5 * length + 1e-12)
    if np.any(bad):
        raise ConfigError(
            f"vehicle.r_max = {at('vehicle.r_max', bad)} m is longer than the hull allows: allowed "
            f"[0, l/2] = [0, {float(np.min(0.5 * length)):g}] m (vehicle.length / 2){runs(bad)}")
    r_bg = np.asarray(values["vehicle.r_bg"], float)
    bad = np.asarray(r_bg[..., 2] <= 0)
    if np.any(bad):
        raise ConfigError("vehicle.r_bg z-component must be > 0 (centre of gravity below CO): "
                          f"got {at('vehicle.r_bg', bad)}{runs(bad)}")
    st, am = np.asarray(values["vehicle.alpha_stall_deg"]), np.asarray(values["vehicle.alpha_max_deg"])
    bad = np.asarray(am <= st)
    if np.any(bad):
        raise ConfigError(f"vehicle.alpha_max_deg = {at('vehicle.alpha_max_deg', bad)} must be > "
                          f"vehicle.alpha_stall_deg = {at('vehicle.alpha_stall_deg', bad)}{runs(bad)}")
    dmax = np.asarray(values["vehicle.delta_max_deg"], float)
    stuck = np.asarray(values["failure.stuck_dp_deg"], float)
    bad = np.asarray(np.abs(stuck) > dmax)
    if np.any(bad):
        raise ConfigError(f"failure.stuck_dp_deg = {at('failure.stuck_dp_deg', bad)} is out of "
                          f"range: allowed [-delta_max, delta_max] = [-{float(np.min(dmax)):g}, "
                          f"{float(np.min(dmax)):g}] deg (vehicle.delta_max_deg){runs(bad)}")
    t_lo = np.asarray(values.get("vehicle.thrust_min", -np.inf), float)
    t_hi = np.asarray(values.get("vehicle.thrust_max", np.inf), float)
    bad = np.asarray(t_lo >= t_hi)
    if np.any(bad):
        raise ConfigError(f"vehicle.thrust_min = {at('vehicle.thrust_min', bad)} N must be < "
                          f"vehicle.thrust_max = {at('vehicle.thrust_max', bad)} N{runs(bad)}")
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
    set_keys: frozenset = frozenset()  # keys set by --set (a swept one is an error in build_plan)

    def resolved(self) -> dict[str, Any]:
        return resolve_derived(self.values)

    def params(self) -> Params:
        opts = self.options()
        params = params_from_values(self.resolved(), opts.jnp_dtype)
        if opts.reference == "replay":
            from mmauv_jax.config import replay

            f = replay.read_replay_file(self.values["scenario.replay_file"])
            params = replay.with_replay(params, replay.to_jax(replay.replay_inputs(f, opts),
                                                              opts.jnp_dtype))
        return params

    def replay_file(self):
        """The `config.replay.ReplayFile` of a replay run (None for another reference)."""
        if self.options().reference != "replay":
            return None
        from mmauv_jax.config import replay

        return replay.read_replay_file(self.values["scenario.replay_file"])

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


def load_config(path: str | Path | Iterable[str | Path] | None = None, overrides: Iterable[str] = (),
                allowed_tables: Iterable[str] = EXTRA_TABLES) -> Config:
    """Read TOML file(s) (or start from the Table 4 defaults), apply `--set` overrides, validate.

    Several files are merged in order, table by table and key by key: a later file's value
    replaces an earlier one's (`mmauv sweep study.toml tuned.toml`). An error in a file names it
    and, where it can be found, the line.
    """
    paths = [] if path is None else [path] if isinstance(path, (str, Path)) else list(path)
    raw: dict[str, Any] = {}
    origin: dict[str, str] = {}  # dotted key -> "file:line" of the value that won
    for item in paths:
        p = Path(item)
        if not p.is_file():
            raise ConfigError(f"config file {str(p)!r} not found")
        text = p.read_text()
        try:
            body = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}{_toml_hint(text, str(exc))}") from None
        for section, table in body.items():
            if isinstance(table, dict) and section in schema.SECTIONS:
                for key in _flatten(table, section + "."):
                    origin[key] = f"{p}:{_line_of(text, key)}" if _line_of(text, key) else str(p)
            elif section not in schema.SECTIONS:
                origin.setdefault(f"[{section}]", str(p))
        raw = _merge(raw, body)
    source = None if not paths else " + ".join(str(p) for p in paths)
    return config_from_dict(raw, overrides, allowed_tables, source=source, origin=origin)


def _toml_hint(text: str, message: str) -> str:
    """A hint for the usual TOML slip: a text value without quotes (`actuation = mma`)."""
    import re

    at = re.search(r"at line (\d+)", message)
    lines = text.splitlines()
    if not at or not 0 < int(at.group(1)) <= len(lines):
        return ""
    m = re.match(r"\s*([\w.\"-]+)\s*=\s*([A-Za-z_][\w.-]*)\s*(#.*)?$", lines[int(at.group(1)) - 1])
    if not m or m.group(2) in ("true", "false", "inf", "nan"):
        return ""
    return f" (a text value needs quotes: {m.group(1)} = \"{m.group(2)}\")"


def _merge(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    """`b` over `a`: tables merged key by key, anything else (values, arrays of tables) replaced."""
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and not _is_axis_spec(v):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _line_of(text: str, key: str) -> int | None:
    """Line number (1-based) of `name = ...` under `[section]` in TOML text, or None."""
    import re

    section, name = key.split(".", 1)
    current = None
    leaf = name.rsplit(".", 1)[-1]
    for n, line in enumerate(text.splitlines(), 1):
        head = re.match(r"\s*\[([^\[\]]+)\]\s*(#.*)?$", line)
        if head:
            current = head.group(1).strip()
            continue
        if current is not None and current.split(".", 1)[0] == section and re.match(
                rf"\s*\"?{re.escape(leaf)}\"?\s*=", line):
            return n
    return None


def config_from_dict(raw: Mapping[str, Any], overrides: Iterable[str] = (),
                     allowed_tables: Iterable[str] = EXTRA_TABLES, source: str | None = None,
                     origin: Mapping[str, str] | None = None) -> Config:
    """The Config of a parsed TOML mapping `raw` (files merged), then the `--set` `overrides`;
    `allowed_tables` are kept as tables (sweep, tune, ...), every other section is schema keys.
    Errors name the file and line (`origin`: key -> "file:line") or `source`."""
    allowed_tables = tuple(allowed_tables)
    origin = origin or {}
    values = default_values()

    def where(key: str) -> str:
        at = origin.get(key) or source
        return f"{at}: " if at else ""

    tables, explicit = _read_sections(raw, allowed_tables, values, where)
    set_keys = _apply_overrides(overrides, allowed_tables, values, tables)
    explicit |= set_keys
    _apply_preset(values, explicit, tables)
    for alias, field in schema.ALIAS_FIELD.items():
        if alias in values and field in explicit:
            raise ConfigError(f"{alias} and {field} are both set: give one of them")
    try:
        check_consistency(resolve_derived(values))
        _check_replay(values, explicit, origin)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}" if source and not str(exc).startswith(source) else str(exc)) from None
    return Config(values, tables, source, frozenset(explicit), frozenset(set_keys))


def _read_sections(raw: Mapping[str, Any], allowed_tables: tuple, values: dict, where) -> tuple:
    """(tables, keys set): each section of `raw` either an allowed table (copied) or schema
    keys, checked and written into `values`; `where(key)` prefixes an error with its place."""
    tables: dict[str, Any] = {}
    explicit: set[str] = set()
    for section, body in raw.items():
        if section in allowed_tables:
            if not isinstance(body, dict):
                raise ConfigError(f"{where(section)}[{section}] must be a table")
            tables[section] = dict(body)
            continue
        if section not in schema.SECTIONS:
            import difflib

            known = ", ".join(f"[{s}]" for s in schema.SECTIONS + allowed_tables)
            close = difflib.get_close_matches(section, schema.SECTIONS + allowed_tables, n=1)
            hint = f" (did you mean [{close[0]}]?)" if close else ""
            raise ConfigError(f"{where('[' + section + ']')}unknown table [{section}]{hint}: allowed {known}")
        if not isinstance(body, dict):
            raise ConfigError(f"{where(section)}[{section}] must be a table, got {body!r}")
        for key, v in _flatten(body, section + ".").items():
            try:
                values[key] = check_scalar_value(key, v)
            except ConfigError as exc:
                raise ConfigError(f"{where(key)}{exc}") from None
            explicit.add(key)
    return tables, explicit


def _apply_overrides(overrides: Iterable[str], allowed_tables: tuple, values: dict,
                     tables: dict) -> set[str]:
    """The `--set key=value` texts in order: a key of an allowed table into `tables`, any other
    checked into `values`; returns the schema keys set."""
    set_keys: set[str] = set()
    for text in overrides:
        key, v = parse_override(text)
        top = key.split(".", 1)[0]
        if top in allowed_tables:
            _set_nested(tables, key, v)
            continue
        values[key] = check_scalar_value(key, v)  # the message names the key: no prefix needed
        set_keys.add(key)
    return set_keys


def _apply_preset(values: dict, explicit: set, tables: Mapping) -> None:
    """The preset's table into `values` for the keys not set (config/presets.py), and its
    autopilot's laws for a config that sets neither and flies what it flies."""
    for key, v in presets.preset_values(values["vehicle.preset"]).items():
        if key not in explicit and not (key == "vehicle.m_p" and "vehicle.sigma_p" in values):
            values[key] = check_scalar_value(key, v)
    swept = set(_flatten(tables.get("sweep", {}).get("axes", {}) or {}))
    if presets.autopilot_applies(values["vehicle.preset"], values, explicit, swept):
        for key, v in presets.AUTOPILOT[values["vehicle.preset"]].items():
            values[key] = check_scalar_value(key, v)


def _check_replay(values: dict, explicit, origin) -> None:
    """scenario.reference = 'replay': the file exists and has the columns the vehicle needs
    (config/replay.py); the path is resolved (the working folder, else the config file's folder)
    and t_end, unless set, is the file's duration. In place on `values`. A replay_file without
    the replay reference is warned about (it has no effect)."""
    import sys

    path = values.get("scenario.replay_file", "")
    if values["scenario.reference"] != "replay":
        if path:
            print(f"warning: scenario.replay_file = {path!r} has no effect: scenario.reference = "
                  f"{values['scenario.reference']!r} (set 'replay' to replay it)", file=sys.stderr)
        return
    from mmauv_jax.config import replay

    if not path:
        raise ConfigError("scenario.reference = 'replay' needs scenario.replay_file (a .parquet or "
                          ".csv log: docs/replay.md)")
    p = Path(path)
    at = origin.get("scenario.replay_file", "").rsplit(":", 1)[0]
    if not p.is_absolute() and not p.exists() and at:
        beside = Path(at).parent / p
        if beside.exists():
            p = beside
    values["scenario.replay_file"] = str(p)
    f = replay.read_replay_file(p)
    if "scenario.t_end" not in explicit:
        values["scenario.t_end"] = replay.horizon([f], float(values["scenario.output_every_s"]))
    replay.check_columns(f, options_from_values(values))


def _set_nested(tables: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = tables
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--set {key}: {part} is not a table")
    node[parts[-1]] = value


def key_rows(section: str | None = None) -> list[tuple[str, str, str, str, str]]:
    """(key, default, unit, allowed, meaning) of every key (or one section's), as `mmauv keys`
    prints them; aliases last."""
    if section is not None and section not in schema.SECTIONS:
        import difflib

        close = difflib.get_close_matches(section, schema.SECTIONS, n=1)
        raise ConfigError(f"--section {section!r} is not a config table: allowed "
                          + ", ".join(schema.SECTIONS) + (f" (did you mean {close[0]!r}?)" if close else ""))
    rows = []
    def shown(v) -> str:
        if v is True or v is False:
            return "true" if v else "false"
        if isinstance(v, float) and math.isfinite(v):
            return f"{v:g}"
        if isinstance(v, tuple):  # vec3 and lists of points
            return "[" + ", ".join(shown(c) for c in v) + "]"
        return repr(v)

    for f in schema.FIELDS:
        default = "derived" if f.default is None else shown(f.default)
        rows.append((f.key, default, f.unit, f.range_text(), f.doc))
    for k, doc in schema.ALIASES.items():
        rows.append((k, "-", schema.ALIAS_UNITS.get(k, "-"), schema.alias_range_text(k), doc))
    if section is not None:
        rows = [r for r in rows if r[0].split(".", 1)[0] == section]
    return rows


def describe_fields(section: str | None = None, width: int | None = None) -> str:
    """A table of every key (or one section's): key, default, unit, allowed, meaning (`mmauv keys`),
    wrapped to `width` columns (default: the terminal's, 100 when not a terminal).

    Wide enough, the meaning is the fifth column; narrower, each key's meaning follows its row on
    lines of its own, indented by four spaces; narrower still, so do its allowed values. The key,
    default and unit never wrap."""
    import shutil

    if width is None:
        width = shutil.get_terminal_size((100, 24)).columns
    rows = key_rows(section)
    head = ("key", "default", "unit", "allowed", "meaning")
    widths = [max(len(r[i]) for r in rows + [head]) for i in range(4)]
    fixed = sum(widths[:3]) + 6  # where the allowed column starts
    natural = min(widths[3], ALLOWED_WIDTH)
    inline = width - fixed - 2 - MIN_MEANING_WIDTH >= MIN_ALLOWED_INLINE
    room = width - fixed - (2 + MIN_MEANING_WIDTH if inline else 0)
    below = room < MIN_ALLOWED_WIDTH  # the allowed values go below the key too
    widths[3] = min(natural, room)
    cols = 3 if below else 4

    def wrap(text, w, indent=""):
        return textwrap.wrap(text, w, break_on_hyphens=False, break_long_words=False,
                             initial_indent=indent, subsequent_indent=indent) or [""]

    lines = []
    for r in [head] + rows:
        cells = list(r[:cols])
        allowed = wrap(r[3], widths[3]) if not below else []
        if not below:
            cells[3] = allowed[0]
        first = "  ".join(c.ljust(w) for c, w in zip(cells, widths))
        if inline:
            meaning = wrap(r[4], width - fixed - widths[3] - 2)
            lines.append(first + "  " + meaning[0])
            lines += [" " * fixed + a.ljust(widths[3]) + "  " + m
                      for a, m in itertools.zip_longest(allowed[1:], meaning[1:], fillvalue="")]
        else:
            lines.append(first)
            lines += [" " * fixed + a for a in allowed[1:]]
            if below:
                lines += wrap(("allowed: " if r is not head else "") + r[3], width - 4, "    ")
            lines += wrap(r[4], width - 4, "    ")
        if r is head:
            lines.append("  ".join("-" * w for w in widths[:cols]) + ("  " + "-" * 7 if inline else ""))
    return "\n".join(line.rstrip() for line in lines)
