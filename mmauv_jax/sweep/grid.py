"""Sweep plans: the `[sweep]` and `[output]` tables of a config turned into per-run columns.

Everything here is NumPy and runs before any compute: a bad axis is a `ConfigError` naming it.

Config (TOML)::

    [sweep]
    mode = "grid"          # "grid" (default, full product), "zip" (pair axes), "random"
    samples = 1000         # random mode: number of draws (required there)
    seed = 0               # random mode: seed of the draws (default 0)
    chunk = 1024           # runs per compiled chunk (default min(1024, runs of the variant))

    [sweep.axes]
    "control.actuation" = ["dp", "combined"]            # discrete: one compiled variant each
    "control.u_ref" = { start = 0.0, stop = 8.0, num = 33 }          # linear (step's decimals)
    "control.K_pz" = { start = 0.1, stop = 10.0, num = 5, log = true }  # geometric
    "vehicle.sigma_p" = [0.0125, 0.025, 0.05]           # alias: m_p = sigma_p * m_v
    "environment.current_ned[0]" = [0.0, 0.05, 0.1]     # one component of a vec3 (index 0, 1, 2)
    "vehicle.r_bg" = [[0, 0, 0.02], [0, 0, 0.05]]       # a whole vec3: a list of 3-lists

A Monte-Carlo study (random mode; each draw is validated against the field's range)::

    [sweep]
    mode = "random"
    samples = 1000
    seed = 1
    [sweep.axes]
    "control.actuation" = ["dp", "combined"]            # still one variant per choice
    "vehicle.m_v" = { dist = "normal", rel_std = 0.1 }  # mean = the config's value, std 10 %
    "vehicle.m_p" = { dist = "uniform", rel = 0.1 }     # the config's value * U(0.9, 1.1)
    "control.K_pz" = { dist = "uniform", low = 0.5, high = 2.0 }
    "vehicle.length" = { dist = "normal", mean = 2.0, std = 0.1, low = 1.5, high = 2.5 }  # truncated
    "control.u_ref" = [0.5, 1.0, 2.0]                   # list axes: a grid over the draws

Axis keys are the dotted keys of `--set` (TOML needs quotes around keys with `[i]`; the
unquoted dotted form `control.u_ref = [...]` inside `[sweep.axes]` works too).

One-at-a-time studies: `[[sweep.cases]]`, a list of tables of overrides (continuous keys, as in
`[sweep.axes]`), each crossed with the axes; a case's value holds at every point of the axes, or
a list gives one value per point (in run order). Each case key is a summary column (the run's
own value, set by its case or not). Discrete choices stay axes (one compiled program each)::

    [sweep.axes]
    "control.u_ref" = [1.0, 2.0, 5.0]
    [[sweep.cases]]                    # the config as it is
    [[sweep.cases]]
    "vehicle.zeta_pitch" = 1.5
    [[sweep.cases]]
    "control.K_pz" = [1.0, 0.25, 0.04]  # one per speed

How axes combine (the run id is the row-major position in this order):
* Discrete axes (`schema.STATIC_KEYS`: actuation, depth law, integrator, dt, dtype, ...)
  always form an outer full grid, one compiled variant per combination; the runs of a variant
  are one contiguous block of run ids.
* `mode = "grid"`: the continuous axes form a full product, first axis slowest.
* `mode = "zip"`: the continuous axes are paired element by element (equal lengths).
* `[[sweep.cases]]`: the cases are the slowest of the continuous dimensions (case-major,
  then the axes' own order as above), inside each variant.
* `mode = "random"`: distribution axes are drawn `samples` times; list/range axes form a
  grid over the draws (the same draws at every grid point: common random numbers). Draws come
  from `numpy.random.default_rng([seed, crc32(axis key)])`, so adding an axis leaves the
  draws of the others unchanged.

If an axis key is also set in a config file, the axis wins; `--set` of a swept key is an
error (it would be ignored) that says to replace the axis instead: `--set
sweep.axes.control.u_ref=[1, 2]` replaces (or adds) an axis, `--set sweep.samples=100` a
setting. Derived defaults
(`vehicle.r_max` = l/2, `vehicle.r_bdp`, `control.lookahead`) follow swept values unless set.

`[output]` (all optional)::

    [output]
    traces = true            # write traces.parquet (false: summary only)
    channels = ["z", "z_d", "e_z", "theta_deg"]  # trace channels (default: all of TRACE_CHANNELS)
    trace_every_s = 1.0      # trace decimation, a multiple of scenario.output_every_s
    keep_chunks = true       # keep DIR/chunks after assembling the final files
    figure = true            # write DIR/sweep.png (the CLI's --no-figure turns it off)
    # figures = [{ kind = "time_heatmap", axis = "control.u_ref", channel = "e_z", vmax = 10 }]
"""
from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
import re
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mmauv_jax.config import schema
from mmauv_jax.config.errors import naming_source, show_value
from mmauv_jax.config.loading import Config, ConfigError, check_consistency, check_value, suggest_key
from mmauv_jax.config.options import SWITCH_KEYS, Options, options_from_values
from mmauv_jax.config.params import resolve_derived
from mmauv_jax.sim.trace import TRACE_CHANNELS

MAX_RUNS_WITHOUT_YES = 10_000_000
DEFAULT_CHUNK = 1024
VALIDATE_BLOCK = 65536
MODES = ("grid", "zip", "random")
SWEEP_KEYS = ("mode", "samples", "seed", "chunk", "axes", "cases")
OUTPUT_KEYS = ("traces", "channels", "trace_every_s", "keep_chunks", "figure", "figures")
FIGURE_KINDS = ("auto", "time_heatmap", "heatmap", "lines")
_RANGE_KEYS = {"start", "stop", "num", "log"}
_DIST_KEYS = {"dist", "low", "high", "mean", "std", "rel_std", "rel"}
_COMPONENT = re.compile(r"^(?P<base>[A-Za-z_]+\.[A-Za-z_0-9]+)\[(?P<i>\d+)\]$")


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept key. `values` holds the axis's own values (grid/zip/list axes), or None for a
    distribution axis (`dist`), whose draws are made when the plan is built."""

    key: str  # as written: "control.u_ref", "environment.current_ned[2]"
    base: str  # field key (or the alias "vehicle.sigma_p")
    component: int | None  # vec3 component index, or None
    static: bool  # a discrete choice: one compiled variant per value
    values: Any  # list (static) or np.ndarray (continuous), None for dist axes
    dist: Mapping[str, Any] | None = None

    @property
    def columns(self) -> tuple[str, ...]:
        """Summary columns of this axis (a whole-vec3 axis gives three)."""
        if self.is_vector:
            return tuple(f"{self.key}[{i}]" for i in range(3))
        return (self.key,)

    @property
    def is_vector(self) -> bool:
        f = schema.FIELD_BY_KEY.get(self.base)
        return f is not None and f.kind == "vec3" and self.component is None

    @property
    def size(self) -> int | None:
        return None if self.values is None else len(self.values)


@dataclasses.dataclass(frozen=True)
class OutputSpec:
    traces: bool = True
    channels: tuple[str, ...] = tuple(c for c in TRACE_CHANNELS if c != "t")
    trace_every_s: float | None = None  # None: every sample of scenario.output_every_s
    keep_chunks: bool = True
    figure: bool = True
    figures: tuple = ()  # declared figure specs (dicts)


@dataclasses.dataclass
class Variant:
    """One compiled variant: a combination of the discrete axes and its block of runs."""

    index: int
    static: dict[str, Any]  # discrete axis key -> value
    options: Options
    run_start: int  # its runs are run ids run_start .. run_start + n_runs - 1
    n_runs: int

    @property
    def label(self) -> str:
        return ", ".join(f"{k.split('.', 1)[1]}={v}" for k, v in self.static.items()) or "all"


@dataclasses.dataclass
class SweepPlan:
    """A validated sweep. Run values are built on demand, a chunk at a time (`chunk_values`),
    so memory does not grow with the number of runs (beyond the random draws)."""

    config: Config
    mode: str
    axes: tuple[Axis, ...]
    samples: int | None
    seed: int
    chunk: int | None  # from [sweep] chunk (CLI --chunk wins)
    n_runs: int
    n_cont: int  # runs per variant
    variants: list[Variant]
    output: OutputSpec
    draws: dict[str, np.ndarray]  # random mode: axis key -> (samples,) draws
    # [[sweep.cases]]: per case, key -> value (shape () / (3,)) or one value per point of the axes
    # ((n_axes,) / (n_axes, 3)); case_axes: one Axis (values None) per key any case sets
    cases: tuple[dict[str, np.ndarray], ...] = ()
    case_axes: tuple[Axis, ...] = ()

    @property
    def n_axes(self) -> int:
        """Runs of the axes per case (per variant): n_cont = cases x n_axes."""
        return self.n_cont // max(1, len(self.cases))

    @property
    def static_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.static)

    @property
    def continuous_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.static)

    @property
    def column_names(self) -> list[str]:
        return [c for a in self.axes + self.case_axes for c in a.columns]

    @property
    def numeric_columns(self) -> list[str]:
        return [c for a in self.axes + self.case_axes if not a.static and not (
            schema.FIELD_BY_KEY.get(a.base) and schema.FIELD_BY_KEY[a.base].kind == "bool")
            for c in a.columns]

    def design(self, positions: np.ndarray) -> dict[str, np.ndarray]:
        """Values of the continuous axes at run positions within a variant (0 .. n_cont-1)."""
        positions = np.asarray(positions, dtype=np.int64)
        lists = [a for a in self.continuous_axes if a.dist is None]
        out: dict[str, np.ndarray] = {}
        if self.mode == "zip":
            for a in lists:
                out[a.key] = np.asarray(a.values)[positions]
            return out
        if self.mode == "random":
            grid_pos, sample = np.divmod(positions, self.samples)
            for a in self.continuous_axes:
                if a.dist is not None:
                    out[a.key] = self.draws[a.key][sample]
        else:
            grid_pos = positions
        sizes = [a.size for a in lists]
        if lists:
            for a, ix in zip(lists, np.unravel_index(grid_pos, sizes)):
                out[a.key] = np.asarray(a.values)[ix]
        return out

    def chunk_values(self, variant: Variant, positions: np.ndarray) -> dict[str, Any]:
        """Resolved flat values of the runs at `positions` of `variant`: every continuous leaf
        with a leading run axis, static keys as scalars (ready for `params_from_values`)."""
        positions = np.asarray(positions, dtype=np.int64)
        if not self.cases:
            return _resolve_runs(self.config, variant.static, self.continuous_axes,
                                 self.design(positions), len(positions))
        case, pos = np.divmod(positions, self.n_axes)
        parts = []
        for c in dict.fromkeys(case.tolist()):  # each case's runs resolved with its overrides
            sel = np.flatnonzero(case == c)
            parts.append((sel, _resolve_runs(self.config, variant.static, self.continuous_axes,
                                             self.design(pos[sel]), len(sel),
                                             _case_overrides(self.cases[c], self.case_axes, pos[sel]))))
        return _join_runs(parts, len(positions))

    def axis_columns(self, run_ids: np.ndarray) -> dict[str, np.ndarray]:
        """Summary columns of the swept values for the given run ids (the case keys' columns:
        each run's own resolved value, set by its case or not)."""
        run_ids = np.asarray(run_ids, dtype=np.int64)
        vidx, pos = np.divmod(run_ids, self.n_cont)
        des = self.design(pos % self.n_axes)
        out: dict[str, np.ndarray] = {}
        for a in self.axes:
            if a.static:
                out[a.key] = np.asarray([self.variants[i].static[a.key] for i in vidx])
            elif a.is_vector:
                for i, name in enumerate(a.columns):
                    out[name] = des[a.key][:, i]
            else:
                out[a.key] = des[a.key]
        if self.case_axes:
            out.update(self._case_columns(vidx, pos))
        return out

    def _case_columns(self, vidx: np.ndarray, pos: np.ndarray) -> dict[str, np.ndarray]:
        cols = {c: np.empty(len(pos)) for a in self.case_axes for c in a.columns}
        case = pos // self.n_axes
        for vi in dict.fromkeys(vidx.tolist()):
            sel = np.flatnonzero(vidx == vi)
            values = self.chunk_values(self.variants[vi], pos[sel])
            for a in self.case_axes:
                for i, c in enumerate(a.columns):
                    cols[c][sel] = _column_of(a, values, i if a.is_vector else None)
                if a.base in schema.ALIASES:  # a set alias keeps its exact value (not m_p / m_v)
                    for ci in dict.fromkeys(case[sel].tolist()):
                        if a.key in self.cases[ci]:
                            at = sel[case[sel] == ci]
                            cols[a.key][at] = _case_overrides(
                                self.cases[ci], (a,), pos[at] % self.n_axes)[a.key]
        for a in self.case_axes:
            f = schema.FIELD_BY_KEY.get(a.base)
            if f is not None and f.kind == "bool":
                cols[a.key] = cols[a.key].astype(bool)
        return cols

    def config_dict(self) -> dict[str, Any]:
        """The resolved config as TOML tables, with `[sweep.axes]` as one flat table of the axes
        actually swept (overrides applied), in order: what DIR/config.toml holds."""
        d = self.config.to_toml_dict()
        sweep = dict(d.get("sweep", {}))
        sweep["axes"] = flatten_axes(self.config.tables["sweep"]["axes"])
        d["sweep"] = sweep
        return d

    def describe(self) -> dict[str, Any]:
        """What the sweep is, for the parquet metadata and the manifest."""
        case_keys = {a.key for a in self.case_axes}
        cases = {"cases": [{k: v.tolist() for k, v in c.items()} for c in self.cases]} if self.cases else {}
        return {
            "mode": self.mode, "n_runs": self.n_runs, "samples": self.samples, "seed": self.seed,
            "axes": {a.key: {"static": a.static, "columns": list(a.columns),
                             "size": a.size, "dist": dict(a.dist) if a.dist else None,
                             **({"case": True} if a.key in case_keys else {})}
                     for a in self.axes + self.case_axes},
            "variants": [{"index": v.index, "label": v.label, "static": v.static,
                          "run_start": v.run_start, "n_runs": v.n_runs} for v in self.variants],
            **cases,
        }


# --- parsing ---------------------------------------------------------------------------------

def _axis_error(key: str, msg: str) -> ConfigError:
    return ConfigError(f"sweep axis {key!r}: {msg}")


def _known_axis_key(key: str) -> bool:
    if key in schema.FIELD_BY_KEY or key in schema.ALIASES:
        return True
    m = _COMPONENT.match(key)
    return bool(m) and m.group("base") in schema.FIELD_BY_KEY


def flatten_axes(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables (`control.u_ref = ...` inside [sweep.axes]) to flat axis keys.

    Descends until the key so far is a known axis key; whatever sits there is its spec. The
    quoted form "control.u_ref" and the nested form name the same axis: the later one wins
    (so `--set sweep.axes.control.u_ref=[...]` replaces the file's axis, in its place)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if not _known_axis_key(key) and isinstance(v, Mapping) and not (_RANGE_KEYS | _DIST_KEYS) & set(v):
            out.update(flatten_axes(v, key + "."))
        else:
            out[key] = v
    return out


def _parse_key(key: str) -> tuple[str, int | None, schema.Field | None]:
    if key in schema.ALIASES:
        return key, None, None
    m = _COMPONENT.match(key)
    if m:
        base, i = m.group("base"), int(m.group("i"))
        f = schema.FIELD_BY_KEY.get(base)
        if f is None:
            raise ConfigError(f"unknown sweep axis key {key!r}{suggest_key(base)}")
        if f.kind != "vec3":
            raise _axis_error(key, f"{base} is not a vector: no component [{i}]")
        if i > 2:
            raise _axis_error(key, "component index must be 0, 1 or 2")
        return base, i, f
    f = schema.FIELD_BY_KEY.get(key)
    if f is None:
        hint = suggest_key(key)
        parts = key.rsplit(".", 1)
        if len(parts) == 2 and parts[0] in schema.FIELD_BY_KEY and \
                schema.FIELD_BY_KEY[parts[0]].kind == "vec3":
            hint = f" (a vector component is written {parts[0]}[0], [1] or [2])"
        raise ConfigError(f"unknown sweep axis key {key!r}{hint}")
    return key, None, f


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _numeric_list(key: str, raw: Sequence, vector: bool) -> np.ndarray:
    want = "a list of 3-number lists" if vector else "a list of numbers"
    for v in raw:
        ok = (isinstance(v, (list, tuple)) and len(v) == 3 and all(map(_is_number, v))) \
            if vector else _is_number(v)
        if not ok:
            raise _axis_error(key, f"value {v!r} is not numeric: the axis must be {want}")
    arr = np.asarray(raw, dtype=float)
    if np.any(np.isnan(arr)):
        raise _axis_error(key, "values contain nan")
    return arr


def _range_values(key: str, spec: Mapping[str, Any], vector: bool) -> np.ndarray:
    unknown = set(spec) - _RANGE_KEYS
    if unknown:
        raise _axis_error(key, f"unknown range key(s) {sorted(unknown)}: a range is "
                               "{start, stop, num} with optional log = true")
    missing = [k for k in ("start", "stop", "num") if k not in spec]
    if missing:
        raise _axis_error(key, f"range needs start, stop and num (missing {', '.join(missing)})")
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int):
        raise _axis_error(key, f"num = {num!r} must be a whole number >= 1")
    if num < 1:
        raise _axis_error(key, f"num = {num} gives an empty axis: need num >= 1")
    ends = []
    for name in ("start", "stop"):
        v = spec[name]
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool)) if not vector else (
            isinstance(v, (list, tuple)) and len(v) == 3
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v))
        if not ok:
            want = "a list of 3 numbers" if vector else "a number"
            raise _axis_error(key, f"{name} = {v!r} must be {want}")
        ends.append(np.asarray(v, float))
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise _axis_error(key, f"log = {log!r} must be true or false")
    if num > MAX_RUNS_WITHOUT_YES * 10:
        raise _axis_error(key, f"num = {num} is too large")
    if log:
        if np.any(ends[0] * ends[1] <= 0):
            raise _axis_error(key, "log = true needs start and stop of the same sign, nonzero")
        return np.geomspace(ends[0], ends[1], num)
    values = np.linspace(ends[0], ends[1], num)
    d = _decimals(ends[0], ends[1], (ends[1] - ends[0]) / max(num - 1, 1))
    return values if d is None else np.round(values, d)


def _decimals(*xs, most: int = 12) -> int | None:
    """The fewest decimals (<= most) that write every value of `xs` (arrays) to a few ulp of the
    largest (linspace's rounding), or None: a linear range is rounded to them, so that its values are the decimal
    numbers a user writes (0.6, not 0.6000000000000001, for 0 to 8 in steps of 0.2)."""
    x = np.concatenate([np.ravel(np.asarray(v, float)) for v in xs])
    tol = 64 * np.finfo(float).eps * max(float(np.max(np.abs(x))), 1e-300)
    for d in range(most + 1):
        if np.all(np.abs(np.round(x, d) - x) <= tol):
            return d
    return None


def _check_dist(key: str, spec: Mapping[str, Any]) -> dict[str, Any]:
    unknown = set(spec) - _DIST_KEYS
    if unknown:
        raise _axis_error(key, f"unknown distribution key(s) {sorted(unknown)}")
    dist = spec.get("dist")
    for k, v in spec.items():
        if k != "dist" and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise _axis_error(key, f"{k} = {v!r} must be a number")
    if dist == "uniform":
        if "rel" in spec:
            if {"low", "high"} & set(spec):
                raise _axis_error(key, "give either rel or low/high for a uniform axis")
            if not spec["rel"] >= 0:
                raise _axis_error(key, "rel must be >= 0")
        elif not {"low", "high"} <= set(spec):
            raise _axis_error(key, 'dist = "uniform" needs low and high (or rel)')
        elif not spec["high"] >= spec["low"]:
            raise _axis_error(key, f"high = {spec['high']} < low = {spec['low']}")
        extra = set(spec) - {"dist", "low", "high", "rel"}
    elif dist == "normal":
        if "std" in spec and "rel_std" in spec:
            raise _axis_error(key, "give either std or rel_std for a normal axis")
        if not {"std", "rel_std"} & set(spec):
            raise _axis_error(key, 'dist = "normal" needs std or rel_std')
        s = spec.get("std", spec.get("rel_std"))
        if not s >= 0:
            raise _axis_error(key, "std / rel_std must be >= 0")
        if "low" in spec and "high" in spec and not spec["high"] > spec["low"]:
            raise _axis_error(key, f"high = {spec['high']} <= low = {spec['low']}")
        extra = set(spec) - {"dist", "mean", "std", "rel_std", "low", "high"}
    else:
        raise _axis_error(key, f'dist = {dist!r}: allowed "uniform" or "normal"')
    if extra:
        raise _axis_error(key, f"keys {sorted(extra)} do not apply to dist = {dist!r}")
    return {k: (v if k == "dist" else float(v)) for k, v in spec.items()}


def _parse_axis(key: str, spec: Any, mode: str) -> Axis:
    base, comp, f = _parse_key(key)
    if base == "vehicle.preset":  # a preset is a table of defaults, applied when a config loads
        raise _axis_error(key, "a vehicle preset cannot be swept: run one sweep per preset "
                               "(--set vehicle.preset=NAME)")
    static = f is not None and f.is_static
    vector = f is not None and f.kind == "vec3" and comp is None
    if isinstance(spec, Mapping) and "dist" in spec:
        if mode != "random":
            raise _axis_error(key, 'a distribution {dist = ...} needs [sweep] mode = "random"')
        if static:
            raise _axis_error(key, "a discrete choice cannot be drawn at random: give a list")
        if vector:
            raise _axis_error(key, f"draw the components separately, e.g. {key}[0]")
        if f is not None and f.kind == "bool":
            raise _axis_error(key, "a true/false switch cannot be drawn at random: give a list")
        return Axis(key, base, comp, False, None, _check_dist(key, spec))
    if isinstance(spec, Mapping):
        if static and f.kind != "static_float":
            raise _axis_error(key, f"a discrete choice takes a list of values: {f.range_text()}")
        values = _range_values(key, spec, vector)
    elif isinstance(spec, (list, tuple)):
        if len(spec) == 0:
            raise _axis_error(key, "the axis is empty: give at least one value")
        if static:
            values = list(spec)
            if f.kind == "static_float":
                values = [float(v) for v in _numeric_list(key, spec, False)]
            for v in values:
                _checked(key, base, v)
            if len(set(map(repr, values))) != len(values):
                raise _axis_error(key, f"values repeat: {values!r}")
            return Axis(key, base, comp, True, values)
        if f is not None and f.kind == "bool":
            if not all(isinstance(v, bool) for v in spec):
                raise _axis_error(key, f"values {list(spec)!r} must be true or false")
            values = np.asarray(spec, dtype=bool)
        else:
            values = _numeric_list(key, spec, vector)
    else:
        raise _axis_error(key, f"{spec!r} is not an axis: give a list, "
                               "{start, stop, num[, log]} or, in random mode, {dist = ...}")
    if not (f is not None and f.kind == "bool"):
        _checked(key, base, values if comp is None else _component_probe(base, comp, values))
    return Axis(key, base, comp, static, values)


def _parse_cases(cfg: Config, raw: Any, axes: Sequence[Axis]
                 ) -> tuple[tuple[dict[str, np.ndarray], ...], tuple[Axis, ...]]:
    """`[[sweep.cases]]`: a list of tables of overrides (continuous keys, as in [sweep.axes]),
    each a value for every point of the axes or a list of one value per point. Returns the
    cases (key -> array) and one Axis per key any case sets, in order of first appearance."""
    if raw is None:
        return (), ()
    if not isinstance(raw, list) or not all(isinstance(c, Mapping) for c in raw):
        raise ConfigError("[sweep] cases must be a list of tables of key = value overrides: "
                          '[[sweep.cases]] then e.g. "vehicle.zeta_pitch" = 1.0')
    cases, case_axes = [], {}
    for i, table in enumerate(raw):
        where = f"[[sweep.cases]] {i + 1} of {len(raw)}"
        parsed = {}
        for key, v in flatten_axes(table).items():
            if not _known_axis_key(key):
                raise ConfigError(f"{where}: unknown key {key!r}{suggest_key(key.split('[')[0])}")
            base, comp, f = _parse_key(key)
            if f is not None and f.is_static or base == "vehicle.preset":
                raise ConfigError(f"{where}: {key} is a discrete choice, which a case cannot change "
                                  "(each value compiles its own program): make it a [sweep.axes] "
                                  "axis or run one sweep per value")
            other = next((a for a in axes if a.base == base and (
                a.component is None or comp is None or a.component == comp)), None)
            if other is not None:
                raise ConfigError(f"{where}: {key!r} is also a sweep axis ([sweep.axes] "
                                  f"{other.key!r}): give it in one place")
            if base in getattr(cfg, "set_keys", ()):
                raise ConfigError(f"--set {base}=...: {base} is set by [[sweep.cases]] ({where}), "
                                  "so the value would be ignored there: change the cases instead")
            parsed[key] = _case_value(where, key, base, comp, f, v)
            case_axes.setdefault(key, Axis(key, base, comp, False, None))
        cases.append(parsed)
    return tuple(cases), tuple(case_axes.values())


def _case_value(where: str, key: str, base: str, comp: int | None, f, v) -> np.ndarray:
    """A case's value of `key`, checked against the field's range: shape () or (3,) for one
    value, (n,) or (n, 3) for one value per point of the axes."""
    vector = f is not None and f.kind == "vec3" and comp is None
    per_point = isinstance(v, (list, tuple)) and (not vector or any(isinstance(x, (list, tuple)) for x in v))
    if isinstance(v, Mapping):
        raise ConfigError(f"{where}: {key} = {show_value(v)}: a case gives a value, or a list of "
                          "one value per point of the axes (ranges and draws go in [sweep.axes])")
    if f is not None and f.kind == "bool":
        items = list(v) if per_point else [v]
        if not items or not all(isinstance(x, bool) for x in items):
            raise ConfigError(f"{where}: {key} = {show_value(v)} must be true or false")
        return np.asarray(v if per_point else v, dtype=bool)
    items = list(v) if per_point else [v]
    try:
        arr = _numeric_list(key, items, vector)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    try:
        check_value(base, arr if comp is None else _component_probe(base, comp, arr))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return arr if per_point else arr[0]


def _check_case_lengths(cases, case_axes, n_axes: int) -> None:
    """A case's list of one value per point has as many values as the axes have points."""
    for i, case in enumerate(cases):
        for a in case_axes:
            v = case.get(a.key)
            if v is not None and v.ndim > (1 if a.is_vector else 0) and len(v) != n_axes:
                raise ConfigError(f"[[sweep.cases]] {i + 1} of {len(cases)}: {a.key} lists {len(v)} "
                                  f"values, but a list gives one value per point of the axes: "
                                  f"{n_axes} (or give one value for all of them)")


def _case_overrides(case: Mapping[str, np.ndarray], case_axes: Sequence[Axis],
                    pos: np.ndarray) -> dict[str, np.ndarray]:
    """The case's values at the points `pos` of the axes, one row per run."""
    out = {}
    for a in case_axes:
        if a.key not in case:
            continue
        v = case[a.key]
        one = v.ndim == (1 if a.is_vector else 0)
        out[a.key] = np.array(np.broadcast_to(v, (len(pos),) + v.shape)) if one else v[pos]
    return out


def _join_runs(parts, n: int) -> dict[str, Any]:
    """The resolved values of several groups of runs (`(indices, values)`) as one set of n runs:
    the continuous leaves interleaved back in run order, static values from the first group."""
    out = dict(parts[0][1])
    for key, v in out.items():
        f = schema.FIELD_BY_KEY.get(key)
        if f is None or f.is_static:
            continue
        joined = np.empty((n,) + np.shape(v)[1:], dtype=np.asarray(v).dtype)
        for sel, values in parts:
            joined[sel] = values[key]
        out[key] = joined
    return out


def _column_of(a: Axis, values: Mapping[str, Any], i: int | None) -> np.ndarray:
    """The summary column of case key `a` (component i of a whole vector) from resolved values."""
    if a.base == "vehicle.sigma_p":
        return values["vehicle.m_p"] / values["vehicle.m_v"]
    if a.base in ("environment.current_speed", "environment.current_dir_deg"):
        n, e = values["environment.current_ned"][:, 0], values["environment.current_ned"][:, 1]
        return np.hypot(n, e) if a.base.endswith("speed") else np.degrees(np.arctan2(e, n))
    v = values[a.base]
    comp = a.component if a.component is not None else i
    return v[:, comp] if comp is not None else v


def _component_probe(base: str, comp: int, values: np.ndarray) -> np.ndarray:
    """Values of one component placed in otherwise in-range vectors, for check_value."""
    f = schema.FIELD_BY_KEY[base]
    mid = 0.0 if f.lo <= 0 <= f.hi else f.lo
    vec = np.full((len(values), 3), mid)
    vec[:, comp] = values
    return vec


def _checked(key: str, base: str, value):
    try:
        return check_value(base, value)
    except ConfigError as exc:
        raise _axis_error(key, str(exc)) from None


def _positive_int(table: Mapping, name: str, where: str) -> int | None:
    v = table.get(name)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ConfigError(f"{where} {name} = {v!r} must be a whole number >= 1")
    return v


def parse_output(cfg: Config) -> OutputSpec:
    """Validate the config's `[output]` table (a ConfigError names the file and the key)."""
    with naming_source(cfg.source):
        return _parse_output(cfg)


def _parse_output(cfg: Config) -> OutputSpec:
    table = dict(cfg.tables.get("output", {}))
    unknown = set(table) - set(OUTPUT_KEYS)
    if unknown:
        raise ConfigError(f"[output] unknown key(s) {sorted(unknown)}: allowed {', '.join(OUTPUT_KEYS)}")
    kw: dict[str, Any] = {}
    for name in ("traces", "keep_chunks", "figure"):
        if name in table:
            if not isinstance(table[name], bool):
                raise ConfigError(f"[output] {name} = {table[name]!r} must be true or false")
            kw[name] = table[name]
    if "channels" in table:
        ch = table["channels"]
        if not isinstance(ch, list) or not ch or not all(isinstance(c, str) for c in ch):
            raise ConfigError(f"[output] channels = {ch!r} must be a non-empty list of channel names")
        bad = [c for c in ch if c not in TRACE_CHANNELS]
        if bad:
            raise ConfigError(f"[output] channels: unknown channel(s) {bad}: allowed "
                              + ", ".join(TRACE_CHANNELS))
        kw["channels"] = tuple(dict.fromkeys(c for c in ch if c != "t"))
    if "trace_every_s" in table:
        v = table["trace_every_s"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise ConfigError(f"[output] trace_every_s = {v!r} must be a number > 0 (seconds)")
        kw["trace_every_s"] = float(v)  # checked against each variant's output_every_s
    if "figures" in table:
        figs = table["figures"]
        if not isinstance(figs, list) or not all(isinstance(x, Mapping) for x in figs):
            raise ConfigError("[output] figures must be a list of tables, e.g. "
                              '[{ kind = "time_heatmap", axis = "control.u_ref" }]')
        for i, fig in enumerate(figs):
            if fig.get("kind", "auto") not in FIGURE_KINDS:
                raise ConfigError(f"[output] figures[{i}] kind = {fig.get('kind')!r}: allowed "
                                  + ", ".join(FIGURE_KINDS))
        kw["figures"] = tuple(dict(x) for x in figs)
    return OutputSpec(**kw)


def build_plan(cfg: Config, yes: bool = False) -> SweepPlan:
    """Parse and validate the sweep of `cfg` and build every run's values. No jax compute.

    A ConfigError names the config file(s) (`cfg.source`) and the key."""
    with naming_source(cfg.source):
        return _build_plan(cfg, yes)


def _build_plan(cfg: Config, yes: bool) -> SweepPlan:
    mode, samples, seed, chunk, raw_axes = _sweep_table(cfg)
    flat = flatten_axes(raw_axes)
    axes = tuple(_parse_axis(k, v, mode) for k, v in flat.items())
    cases, case_axes = _parse_cases(cfg, cfg.tables["sweep"].get("cases"), axes)
    _check_axis_set(cfg, axes + case_axes)
    output = parse_output(cfg)

    static_axes = [a for a in axes if a.static]
    cont = [a for a in axes if not a.static]
    dist_axes = [a for a in cont if a.dist is not None]
    list_axes = [a for a in cont if a.dist is None]
    _check_mode(mode, samples, dist_axes, list_axes)
    n_cont, n_runs = _run_counts(mode, axes, static_axes, list_axes, samples, cases, case_axes, yes)
    draws = _all_draws(cfg, dist_axes, samples, seed)
    variants = _variants(cfg, static_axes, list_axes, draws, cases, n_cont)
    plan = SweepPlan(cfg, mode, axes, samples, seed, chunk, n_runs, n_cont, variants, output, draws,
                     cases, case_axes)
    _check_runs(plan)
    _check_figures(output, plan.numeric_columns)
    return plan


def _sweep_table(cfg: Config) -> tuple[str, int | None, int, int | None, Mapping]:
    """The [sweep] table's (mode, samples, seed, chunk, raw axes table), checked; ConfigError
    for a replay, a missing table, an unknown key, a bad mode, seed, samples or chunk, no axes."""
    if cfg.values.get("scenario.reference") == "replay":
        raise ConfigError("scenario.reference = 'replay' is not swept: replay one log with mmauv simulate, "
                          "a batch of logs with the Python API (sim.replay.run_replays, docs/replay.md)")
    if "sweep" not in cfg.tables:
        raise ConfigError("the config has no [sweep] table (docs/guide.md, section 1, `[sweep]` "
                          "and `[sweep.axes]`, gives the syntax)")
    table = dict(cfg.tables["sweep"])
    unknown = set(table) - set(SWEEP_KEYS)
    if unknown:
        hint = ""
        if any(k in schema.SECTIONS for k in unknown):
            hint = " (axes go in the [sweep.axes] table)"
        raise ConfigError(f"[sweep] unknown key(s) {sorted(unknown)}: allowed "
                          f"{', '.join(SWEEP_KEYS)}{hint}")
    mode = table.get("mode", "grid")
    if mode not in MODES:
        close = difflib.get_close_matches(str(mode), MODES, n=1)
        raise ConfigError(f"[sweep] mode = {show_value(mode)}: allowed " + ", ".join(repr(m) for m in MODES)
                          + (f" (did you mean {close[0]!r}?)" if close else ""))
    samples = _positive_int(table, "samples", "[sweep]")
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"[sweep] seed = {seed!r} must be a whole number >= 0")
    chunk = _positive_int(table, "chunk", "[sweep]")
    raw_axes = table.get("axes")
    if not isinstance(raw_axes, Mapping) or not raw_axes:
        raise ConfigError("[sweep.axes] is missing or empty: name at least one axis, e.g. "
                          '"control.u_ref" = [0.5, 1.0, 2.0]')
    return mode, samples, seed, chunk, raw_axes


def _check_mode(mode: str, samples: int | None, dist_axes, list_axes) -> None:
    """random needs samples and a distribution axis (samples only applies there); zip needs list
    axes of equal length. ConfigError otherwise."""
    if mode == "random":
        if samples is None:
            names = ", ".join(a.key for a in dist_axes) or "(none)"
            raise ConfigError(f'[sweep] mode = "random" needs samples = N (the number of draws of '
                              f"the axes {names})")
        if not dist_axes:
            raise ConfigError('[sweep] mode = "random" but no axis is a distribution '
                              '{dist = "uniform" | "normal", ...}')
    elif samples is not None:
        raise ConfigError(f'[sweep] samples = {samples} only applies to mode = "random"')
    if mode == "zip" and list_axes:
        sizes = {a.key: a.size for a in list_axes}
        if len(set(sizes.values())) > 1:
            raise ConfigError('[sweep] mode = "zip" needs axes of equal length: '
                              + ", ".join(f"{k} has {n}" for k, n in sizes.items()))


def _run_counts(mode, axes, static_axes, list_axes, samples, cases, case_axes, yes) -> tuple[int, int]:
    """(runs per variant, runs in all), before materialising anything: more than
    MAX_RUNS_WITHOUT_YES without `yes` is a ConfigError listing the sizes."""
    n_static = math.prod(a.size for a in static_axes)
    if mode == "grid":
        n_cont = math.prod(a.size for a in list_axes)
    elif mode == "zip":
        n_cont = list_axes[0].size if list_axes else 1
    else:
        n_cont = math.prod(a.size for a in list_axes) * samples
    _check_case_lengths(cases, case_axes, n_cont)
    n_cont *= max(1, len(cases))
    n_runs = n_static * n_cont
    if n_runs > MAX_RUNS_WITHOUT_YES and not yes:
        sizes = ", ".join(f"{a.key}: {a.size}" for a in axes if a.size is not None)
        if mode == "random":
            sizes += f", samples: {samples}"
        if cases:
            sizes += f", cases: {len(cases)}"
        raise ConfigError(f"the sweep has {n_runs:,} runs ({sizes}), more than "
                          f"{MAX_RUNS_WITHOUT_YES:,}: pass --yes to run it anyway")
    return n_cont, n_runs


def _all_draws(cfg: Config, dist_axes, samples, seed) -> dict[str, np.ndarray]:
    """Each distribution axis's (samples,) draws (`_draw`), checked against the key's range."""
    draws: dict[str, np.ndarray] = {}
    for a in dist_axes:
        drawn = _draw(cfg, a, samples, seed)
        probe = drawn if a.component is None else _component_probe(a.base, a.component, drawn)
        _checked(a.key, a.base, probe)
        draws[a.key] = drawn
    return draws


def _variants(cfg: Config, static_axes, list_axes, draws, cases, n_cont: int) -> list[Variant]:
    """One `Variant` per combination of the static axes' values, with its validated `Options`
    (the switches on where any of its runs has the model on, `_with_axis_values`)."""
    variants: list[Variant] = []
    for vi, combo in enumerate(itertools.product(*(a.values for a in static_axes))):
        static = {a.key: v for a, v in zip(static_axes, combo)}
        values = dict(cfg.values)
        values.update(static)
        try:
            opts = options_from_values(_with_axis_values(values, list_axes, draws, cases))
        except ConfigError as exc:  # e.g. step counts of a static axis value
            label = Variant(vi, static, None, 0, 0).label
            raise ConfigError(f"sweep{f' (variant {label})' if static else ''}: {exc}") from None
        variants.append(Variant(vi, static, opts, vi * n_cont, n_cont))
    return variants


def _check_runs(plan: SweepPlan) -> None:
    """Every variant's trace stride and the cross-field checks of every run, in blocks of
    VALIDATE_BLOCK runs so that memory stays bounded. ConfigError naming the variant."""
    for v in plan.variants:
        _trace_stride(plan.output, v)
        for start in range(0, plan.n_cont, VALIDATE_BLOCK):
            block = plan.chunk_values(v, np.arange(start, min(plan.n_cont, start + VALIDATE_BLOCK)))
            try:
                check_consistency(block)
            except ConfigError as exc:
                where = f" (variant {v.label})" if v.static else ""
                raise ConfigError(f"sweep{where}: {exc}") from None


def _with_axis_values(values: dict, list_axes, draws, cases=()) -> dict:
    """`values` with each continuous axis (and case value) of an `Options` switch key
    (options.SWITCH_KEYS) joined in, so that the switch is on when any run of the variant has its
    model on."""
    out = dict(values)
    for case in cases:
        for key, v in case.items():
            if key in SWITCH_KEYS:
                out[key] = np.append(np.ravel(np.asarray(out[key], float)), np.ravel(np.asarray(v, float)))
    for a in list_axes:
        if a.base in SWITCH_KEYS and a.component is None:
            out[a.base] = np.append(np.ravel(np.asarray(out[a.base], float)), np.asarray(a.values, float))
    for key, drawn in draws.items():
        if key in SWITCH_KEYS:
            out[key] = np.append(np.ravel(np.asarray(out[key], float)), np.asarray(drawn, float))
    return out


_FIGURE_KEYS = {
    "auto": {"kind", "file", "title"},
    "time_heatmap": {"kind", "file", "title", "axis", "channel", "abs", "vmax", "vmin", "metrics",
                     "where", "cmap"},
    "heatmap": {"kind", "file", "title", "x", "y", "metric", "vmax", "vmin", "where", "cmap"},
    "lines": {"kind", "file", "title", "x", "metrics", "where"},
}


def _check_figures(output: OutputSpec, numeric: Sequence[str]) -> None:
    """Declared figures name existing axis columns, metrics and channels (checked before compute)."""
    from mmauv_jax.sim.metrics import METRICS

    for i, fig in enumerate(output.figures):
        kind = fig.get("kind", "auto")
        where = f"[output] figures[{i}] (kind = {kind!r})"
        unknown = set(fig) - _FIGURE_KEYS[kind]
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}: allowed "
                              + ", ".join(sorted(_FIGURE_KEYS[kind])))
        need = {"time_heatmap": ("axis",), "heatmap": ("x", "y"), "lines": ("x",)}.get(kind, ())
        for k in need:
            if k not in fig:
                raise ConfigError(f"{where} needs {k} = <axis>")
        for k in ("axis", "x", "y"):
            if k in fig and fig[k] not in numeric:
                raise ConfigError(f"{where}: {k} = {fig[k]!r} is not a numeric sweep axis: allowed "
                                  + (", ".join(numeric) or "(none)"))
        ms = fig.get("metrics", []) + ([fig["metric"]] if "metric" in fig else [])
        bad = [m for m in ms if m not in METRICS]
        if bad or not isinstance(fig.get("metrics", []), list):
            close = [c for m in bad for c in difflib.get_close_matches(str(m), METRICS, n=1)]
            hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
            raise ConfigError(f"{where}: unknown metric(s) {bad}{hint}: allowed " + ", ".join(METRICS))
        if kind == "time_heatmap":
            ch = fig.get("channel", "e_z")
            if not output.traces or ch not in output.channels:
                raise ConfigError(f"{where}: channel {ch!r} is not written ([output] traces / channels)")
        if "file" in fig and (not isinstance(fig["file"], str) or "/" in fig["file"]
                              or not fig["file"].endswith(".png")):
            raise ConfigError(f"{where}: file = {fig['file']!r} must be a name ending in .png")
        if "where" in fig and not isinstance(fig["where"], Mapping):
            raise ConfigError(f"{where}: where must be a table of axis = value")


def _trace_stride(output: OutputSpec, variant: Variant) -> int:
    if output.trace_every_s is None:
        return 1
    every = variant.options.output_every_s
    n = output.trace_every_s / every
    if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
        raise ConfigError(f"[output] trace_every_s = {output.trace_every_s:g} s must be a whole "
                          f"multiple of scenario.output_every_s = {every:g} s")
    return round(n)


def trace_stride(plan: SweepPlan, variant: Variant) -> int:
    """Every how many simulated samples a trace row is written."""
    return _trace_stride(plan.output, variant)


def _check_axis_set(cfg: Config, axes: Sequence[Axis]) -> None:
    bases = {}
    for a in axes:
        if a.base in bases and (a.component is None or bases[a.base] is None):
            raise _axis_error(a.key, f"overlaps the axis {bases[a.base]!r}" if bases[a.base]
                              else f"overlaps another axis over {a.base}")
        bases.setdefault(a.base, a.key if a.component is None else None)
    seen_comp = set()
    for a in axes:
        if a.component is not None:
            if (a.base, a.component) in seen_comp:
                raise _axis_error(a.key, "given twice")
            seen_comp.add((a.base, a.component))
    keys = {a.base for a in axes}
    for a in axes:  # a --set of a swept key would be silently replaced by the axis values
        if a.base in getattr(cfg, "set_keys", ()):
            raise ConfigError(
                f"--set {a.base}=...: {a.base} is a sweep axis of this config ([sweep.axes] "
                f"{a.key!r}), so the value would be ignored; to run other values of the axis, "
                f"replace it: --set 'sweep.axes.{a.key}=[1.0, 2.0]'")
    for alias, field in schema.ALIAS_FIELD.items():
        if alias in keys and (field in keys or field in cfg.explicit):
            raise ConfigError(f"sweep axis {alias!r}: {field} is also set or swept: give one of them")
        if field in keys and alias in cfg.values:
            raise ConfigError(f"sweep axis {field!r}: {alias} is set in the config: give one of them")


def _base_value(cfg: Config, axis: Axis) -> np.ndarray:
    """The config's value of the axis's key (derived defaults resolved), for relative draws."""
    res = cfg.resolved()
    if axis.base == "vehicle.sigma_p":
        v = cfg.values.get("vehicle.sigma_p")
        if v is None:
            v = res["vehicle.m_p"] / res["vehicle.m_v"]
    elif axis.base == "environment.current_speed":
        v = np.hypot(*np.asarray(res["environment.current_ned"], float)[:2])
    elif axis.base == "environment.current_dir_deg":
        n, e = np.asarray(res["environment.current_ned"], float)[:2]
        v = np.degrees(np.arctan2(e, n))
    else:
        v = res[axis.base]
    v = np.asarray(v, float)
    return v[axis.component] if axis.component is not None else v


def _draw(cfg: Config, axis: Axis, samples: int, seed: int) -> np.ndarray:
    d = axis.dist
    rng = np.random.default_rng([seed, zlib.crc32(axis.key.encode())])
    base = float(_base_value(cfg, axis))
    if d["dist"] == "uniform":
        if "rel" in d:
            lo, hi = sorted((base * (1 - d["rel"]), base * (1 + d["rel"])))
        else:
            lo, hi = d["low"], d["high"]
        return rng.uniform(lo, hi, samples) if hi > lo else np.full(samples, lo)
    mean = d.get("mean", base)
    std = d["std"] if "std" in d else d["rel_std"] * abs(mean)
    lo, hi = d.get("low", -math.inf), d.get("high", math.inf)
    x = rng.normal(mean, std, samples)
    for _ in range(1000):  # truncated normal by redrawing the out-of-bounds samples
        bad = (x < lo) | (x > hi)
        if not bad.any():
            break
        x[bad] = rng.normal(mean, std, int(bad.sum()))
    else:
        raise _axis_error(axis.key, f"the bounds [{lo:g}, {hi:g}] hold almost none of the "
                                    f"normal({mean:g}, {std:g}) draws")
    return x


def _resolve_runs(cfg: Config, static: Mapping[str, Any], cont: Sequence[Axis],
                  design: Mapping[str, np.ndarray], n: int,
                  case: Mapping[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Resolved flat values of n runs: every continuous leaf with a leading axis of n runs.
    `case`: a case's overrides at these runs (`_case_overrides`), applied like axes."""
    values = dict(cfg.values)
    values.update(static)
    case = dict(case or {})
    comp_case = {k: v for k, v in case.items() if _COMPONENT.match(k)}
    for k, v in case.items():
        if k not in comp_case:
            values[k] = v
    for a in cont:
        if a.component is None:
            values[a.base] = design[a.key]
    for k in schema.ALIASES:
        if values.get(k) is not None:
            values[k] = np.asarray(values[k], float)
    values = resolve_derived(values)
    for f in schema.FIELDS:
        if f.is_static:
            continue
        v = np.asarray(values[f.key], dtype=float)
        shape = (n, 3) if f.kind == "vec3" else (n,)
        values[f.key] = np.array(np.broadcast_to(v, shape), dtype=float)
    for a in cont:
        if a.component is not None:
            values[a.base][:, a.component] = design[a.key]
    for k, v in comp_case.items():
        m = _COMPONENT.match(k)
        values[m.group("base")][:, int(m.group("i"))] = v
    # a component axis can push a derived or set vector out of range: check the whole field
    for base in {a.base for a in cont if a.component is not None} | {
            _COMPONENT.match(k).group("base") for k in comp_case}:
        try:
            check_value(base, values[base])
        except ConfigError as exc:
            keys = ", ".join(a.key for a in cont if a.base == base)
            raise _axis_error(keys, str(exc)) from None
    return values
