"""The `[fit]` table of a config: which parameters to identify (bounds, priors), from which logs,
on which channels with which weights, held-out logs, optimiser settings. Validated before any
compute; every error is a ConfigError naming the key (and the log file).

    [fit]
    logs = ["data/seaglider/dives"]    # replay files, or folders of them (*.parquet, *.csv)
    held_out = ["data/seaglider/p1950210.parquet"]   # evaluated, never fitted
    iterations = 40          # optimiser steps (Adam) per start
    learning_rate = 0.05     # Adam step in the transformed (bounded) coordinates
    starts = 1               # multi-start: the start values plus starts - 1 random draws
    seed = 0                 # the random starts
    clip_norm = 1.0          # gradient clipping (global norm)
    segment_steps = 0        # steps per checkpointed segment; 0: about sqrt(steps of a log)
    sample_every_s = 5.0     # the comparison grid (a multiple of scenario.dt)
    window = [0.0, 1e9]      # the part of every log compared (s from its start)
    gradient = "auto"        # reverse | forward | auto (forward up to 3 parameters)
    polish = 5               # Gauss-Newton steps after Adam (from its best iterate)
    log_parameters = true    # each log's own vehicle values from its metadata (a Seaglider
                             # dive's .log: mass, hd_a/b/c, rho, ...) unless set or fitted

    [fit.params]             # the form of [tune.gains]; any continuous (batchable) float key
    "vehicle.hd_a" = { lo = 0.001, hi = 0.02 }
    "vehicle.hd_b" = { lo = 0.001, hi = 0.05, prior = 0.01, weight = 1.0 }

    [fit.channels]           # weights of the per-channel mean squared errors
    pitch_deg = 1.0          # 1/deg^2
    zdot = 1e4               # 1/(m/s)^2
    depth_m = 0.0

    [fit.windows]            # optional: the window of one log (file stem) = [t0, t1] s
    p1950105 = [600.0, 9000.0]

Relative paths: from the working folder, else from the config file's folder. Priors: `weight` w adds w (x - prior)^2 to the loss
(loss units per unit of the key squared); `prior` defaults to the start value.
"""
from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mmauv_jax.config import schema
from mmauv_jax.config.errors import naming_source
from mmauv_jax.config.loading import Config, ConfigError
from mmauv_jax.tune.spec import (
    AUTO_FORWARD_MAX_GAINS,
    GAIN_FIELDS,
    GainSpec,
    command_table,
    flatten_specs,
    number,
    parse_bounded,
    parse_weights,
)

# The compared channels: name -> (trace channel of the simulator, unit). `heading_deg` residuals
# are wrapped to [-180, 180).
CHANNELS = {"pitch_deg": ("theta_deg", "deg"), "depth_m": ("z", "m"), "zdot": ("zdot", "m/s"),
            "roll_deg": ("phi_deg", "deg"), "heading_deg": ("psi_deg", "deg")}
DEFAULT_CHANNELS = {"pitch_deg": 1.0, "zdot": 1e4}
LOG_SUFFIXES = (".parquet", ".csv", ".eng")  # .eng: a Seaglider dive, its .log beside it
TOP_KEYS = {"logs": None, "held_out": [], "iterations": 40, "learning_rate": 0.05, "starts": 1,
            "seed": 0, "clip_norm": 1.0, "segment_steps": 0, "sample_every_s": 5.0,
            "window": None, "gradient": "auto", "log_parameters": True,
            "polish": 5}
SUB_TABLES = ("params", "channels", "windows")
PRIOR_FIELDS = ("prior", "weight")
PER_FIELD = "per"
# `per`: which logs share one value of a parameter. "all" (default): every log; "glider": the
# logs of one vehicle (`fit.logs.vehicle_id`: a Seaglider dive's $ID); "log": each log its own
PER = ("all", "glider", "log")
COMPONENT = re.compile(r"^(?P<base>[a-z_]+\.[A-Za-z0-9_]+)\[(?P<i>[0-2])\]$")


@dataclasses.dataclass(frozen=True)
class FitParam:
    """One identified key: its bounded coordinate (`tune.spec.GainSpec`: init, lo, hi,
    transform, config value) and its prior (weight 0: none)."""

    bounds: GainSpec
    prior: float
    weight: float
    per: str = "all"  # PER
    explicit_init: bool = False  # `init` given: every group starts there (else its log's value)
    explicit_prior: bool = False  # `prior` given (else each group's prior is its start)

    @property
    def key(self) -> str:
        return self.bounds.key


@dataclasses.dataclass(frozen=True)
class FitSpec:
    params: tuple[FitParam, ...]
    logs: tuple[Path, ...]
    held_out: tuple[Path, ...]
    channels: Mapping[str, float]  # CHANNELS name -> weight (every name present; 0: unused)
    window: tuple[float, float]
    windows: Mapping[str, tuple[float, float]]  # log stem -> window
    iterations: int
    learning_rate: float
    starts: int
    seed: int
    clip_norm: float
    segment_steps: int  # 0: chosen from the horizon
    sample_every_s: float
    gradient: str  # "reverse" | "forward"
    log_parameters: bool = True  # each log's own vehicle values from its metadata (fit.logs)
    polish: int = 5  # Gauss-Newton steps after Adam

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(p.key for p in self.params)

    @property
    def gains(self) -> tuple[GainSpec, ...]:
        return tuple(p.bounds for p in self.params)

    def start_vector(self) -> np.ndarray:
        return np.array([p.bounds.init for p in self.params], float)

    def config_vector(self) -> np.ndarray:
        return np.array([p.bounds.config_value for p in self.params], float)

    def channel_weights(self) -> np.ndarray:
        return np.array([self.channels[c] for c in CHANNELS], float)

    def window_of(self, path: Path) -> tuple[float, float]:
        return self.windows.get(Path(path).stem, self.window)


def component_of(key: str) -> tuple[str, int | None]:
    """("vehicle.r_bg", 2) of "vehicle.r_bg[2]"; (key, None) of a plain key."""
    m = COMPONENT.match(key)
    return (m["base"], int(m["i"])) if m else (key, None)


def _check_param_key(where: str, key: str) -> None:
    base, comp = component_of(key)
    if comp is not None:
        f = schema.FIELD_BY_KEY.get(base)
        if f is None or f.kind != "vec3" or f.is_static:
            raise ConfigError(f"{where}: {base!r} is not a vec3 key; a component [0], [1], [2] "
                              "is fitted of a vec3 key only (e.g. \"vehicle.r_bg[2]\")")
        return
    f = schema.FIELD_BY_KEY.get(key)
    if f is None:
        import difflib

        close = difflib.get_close_matches(key, list(schema.FIELD_BY_KEY), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"{where}: unknown key {key!r}{hint}; fitted parameters are the "
                          "continuous float keys (`mmauv keys`)")
    if f.is_static:
        raise ConfigError(f"{where}: {key!r} is a static setting (changing it recompiles) and is "
                          "not a batchable key; fitted parameters are the continuous float keys")
    if f.kind != "float":
        raise ConfigError(f"{where}: {key!r} is of kind {f.kind}, not a batchable float key; "
                          "fitted parameters are the continuous float keys (a 0/1 switch cannot "
                          "be fitted; of a vec3, fit one component: \"KEY[i]\", i = 0, 1, 2)")


def _parse_param(key: str, body, cfg: Config) -> FitParam:
    where = f"fit.params.{key}"
    _check_param_key(where, key)
    g = parse_bounded(where, key, body, cfg, extra_fields=PRIOR_FIELDS + (PER_FIELD,),
                      component=component_of(key)[1])
    per = body.get(PER_FIELD, "all")
    if per not in PER:
        raise ConfigError(f"{where}.per = {per!r}: allowed {', '.join(map(repr, PER))}")
    weight = number(f"{where}.weight", body.get("weight", 0.0))
    if weight < 0:
        raise ConfigError(f"{where}.weight = {weight:g} must be >= 0")
    prior = number(f"{where}.prior", body["prior"]) if "prior" in body else g.init
    if "prior" in body and weight == 0:
        raise ConfigError(f"{where}: prior = {prior:g} has no effect with weight = 0 (give a "
                          "weight > 0)")
    return FitParam(g, prior, weight, per, "init" in body, "prior" in body)


def expand_logs(where: str, value, beside: Path | None = None) -> tuple[Path, ...]:
    """Files and folders (their *.parquet / *.csv, sorted) -> the log files; errors name them. A
    relative path is taken from the working folder, else from `beside` (the config's folder), as
    scenario.replay_file is."""
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not all(isinstance(v, str) for v in items):
        raise ConfigError(f"{where} = {value!r} must be a list of replay files or folders")
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if not p.is_absolute() and not p.exists() and beside is not None and (beside / p).exists():
            p = beside / p
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.suffix in LOG_SUFFIXES and q.is_file()
                           and (q.suffix != ".eng" or q.with_suffix(".log").is_file()))
            if not found:
                raise ConfigError(f"{where}: folder {item!r} holds no replay files "
                                  f"({', '.join('*' + s for s in LOG_SUFFIXES)})")
            out.extend(found)
        elif p.is_file():
            if p.suffix not in LOG_SUFFIXES:
                raise ConfigError(f"{where}: {item!r} is not a replay file (allowed "
                                  f"{', '.join(LOG_SUFFIXES)})")
            if p.suffix == ".eng" and not p.with_suffix(".log").is_file():
                raise ConfigError(f"{where}: {item!r} is a Seaglider .eng file without its .log "
                                  f"beside it ({p.with_suffix('.log').name} not found)")
            out.append(p)
        else:
            raise ConfigError(f"{where}: replay file {item!r} not found")
    stems = [p.stem for p in out]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise ConfigError(f"{where}: two logs share the name {dup[0]!r} (logs are named by their "
                          "file stem)")
    return tuple(out)


def _window(where: str, v) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise ConfigError(f"{where} = {v!r} must be [t0, t1] (s from the log's start)")
    t0, t1 = number(f"{where}[0]", v[0]), number(f"{where}[1]", v[1])
    if not 0 <= t0 < t1:
        raise ConfigError(f"{where} = [{t0:g}, {t1:g}]: need 0 <= t0 < t1")
    return t0, t1


def _positive_int(where, v, zero_ok=False) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < (0 if zero_ok else 1):
        raise ConfigError(f"{where} = {v!r} must be a {'non-negative' if zero_ok else 'positive'} "
                          "integer")
    return v


def parse_fit(cfg: Config) -> FitSpec:
    """Validate `cfg.tables["fit"]`; raises ConfigError naming the config file(s) and the key.
    The logs are checked for existence and overlap here; `fit.logs.load_logs` checks each one
    against the vehicle (`check_logs`)."""
    with naming_source(cfg.source):
        return _parse_fit(cfg)


def _parse_fit(cfg: Config) -> FitSpec:
    raw = command_table(cfg, "fit", list(TOP_KEYS) + list(SUB_TABLES), "docs/fit.md")
    top = _top_settings(raw, cfg)
    params = _fit_params(raw, cfg)
    ch_raw = raw.get("channels", DEFAULT_CHANNELS)
    if not isinstance(ch_raw, Mapping):
        raise ConfigError("fit.channels must be a table of channel = weight")
    channels = parse_weights("fit.channels", ch_raw, CHANNELS, "channel")
    logs, held = _fit_logs(top, cfg.source)
    window = _window("fit.window", top["window"]) if top["window"] is not None else (0.0, math.inf)
    windows = _log_windows(raw.get("windows", {}), logs + held)
    gradient = top["gradient"]
    if gradient == "auto":
        gradient = "forward" if len(params) <= AUTO_FORWARD_MAX_GAINS else "reverse"
    return FitSpec(params=params, logs=logs, held_out=held, channels=channels, window=window,
                   windows=windows, iterations=top["iterations"],
                   learning_rate=top["learning_rate"], starts=top["starts"], seed=top["seed"],
                   clip_norm=top["clip_norm"], segment_steps=top["segment_steps"],
                   sample_every_s=top["sample_every_s"], gradient=gradient,
                   log_parameters=top["log_parameters"], polish=top["polish"])


def _top_settings(raw: Mapping, cfg: Config) -> dict:
    """The [fit] table's own keys (TOP_KEYS, defaults filled) checked: whole counts, positive
    numbers, sample_every_s a whole multiple of scenario.dt (s), the flags and gradient mode."""
    top = {k: raw.get(k, d) for k, d in TOP_KEYS.items()}
    for k in ("iterations", "starts"):
        top[k] = _positive_int(f"fit.{k}", top[k])
    for k in ("seed", "segment_steps", "polish"):
        top[k] = _positive_int(f"fit.{k}", top[k], zero_ok=True)
    for k in ("learning_rate", "clip_norm", "sample_every_s"):
        v = number(f"fit.{k}", top[k])
        if v <= 0:
            raise ConfigError(f"fit.{k} = {v:g} must be > 0")
        top[k] = v
    dt = cfg.options().dt
    ratio = top["sample_every_s"] / dt
    if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
        raise ConfigError(f"fit.sample_every_s = {top['sample_every_s']:g} must be a whole "
                          f"multiple of scenario.dt = {dt:g}")
    if not isinstance(top["log_parameters"], bool):
        raise ConfigError(f"fit.log_parameters = {top['log_parameters']!r} must be true or false")
    if top["gradient"] not in ("auto", "reverse", "forward"):
        raise ConfigError(f"fit.gradient = {top['gradient']!r}: allowed 'auto', 'reverse', "
                          "'forward'")
    return top


def _fit_params(raw: Mapping, cfg: Config) -> tuple[FitParam, ...]:
    """The [fit.params] table (nested or dotted keys) as FitParams; at least one."""
    params_raw = raw.get("params")
    if not isinstance(params_raw, Mapping) or not params_raw:
        raise ConfigError("fit.params: no parameters to fit (give e.g. \"vehicle.hd_a\" = "
                          "{lo = 0.001, hi = 0.02})")
    flat = flatten_specs(params_raw, "",
                         lambda v: bool(set(v) & (set(GAIN_FIELDS) | set(PRIOR_FIELDS))))
    return tuple(_parse_param(k, v, cfg) for k, v in flat.items())


def _fit_logs(top: dict, source: str | None) -> tuple[tuple[Path, ...], tuple[Path, ...]]:
    """(fitted logs, held-out logs) from fit.logs / fit.held_out (relative paths also beside the
    first config file `source`); a held-out log may not be a fitted one (path or file stem)."""
    if top["logs"] is None:
        raise ConfigError("fit.logs: missing: the replay files to fit (a list of files or folders)")
    beside = Path(source.split(" + ")[0]).parent if source else None
    logs = expand_logs("fit.logs", top["logs"], beside)
    held = expand_logs("fit.held_out", top["held_out"], beside) if top["held_out"] else ()
    fitted = {p.resolve(): p for p in logs}
    fitted_stems = {p.stem: p for p in logs}
    for p in held:
        if p.resolve() in fitted or p.stem in fitted_stems:
            raise ConfigError(f"fit.held_out: {str(p)!r} is also a fitted log (fit.logs: "
                              f"{str(fitted.get(p.resolve(), fitted_stems.get(p.stem)))!r}); a "
                              "held-out log is evaluated, never fitted")
    return logs, held


def _log_windows(windows_raw, logs: tuple[Path, ...]) -> dict[str, tuple[float, float]]:
    """The [fit.windows] table: log file stem -> (t0, t1) s, each stem one of `logs`."""
    if not isinstance(windows_raw, Mapping):
        raise ConfigError("fit.windows must be a table of log name = [t0, t1]")
    names = {p.stem for p in logs}
    windows = {}
    for k, v in windows_raw.items():
        if k not in names:
            raise ConfigError(f"fit.windows.{k}: no log of that name in fit.logs or fit.held_out "
                              f"(names are file stems: {', '.join(sorted(names)[:6])}...)")
        windows[k] = _window(f"fit.windows.{k}", v)
    return windows

