"""Logs for a fit: what was measured (the compared channels, and the inputs the baseline reads),
the run that replays it, and the comparison grid with its valid mask.

A `Log` holds the logged channels of `fit.spec.CHANNELS` (NaN where a channel was not logged)
at the log's own times `t` (s from its start, strictly increasing), the actuator inputs the
field's baseline regresses on (`inputs`, e.g. battery_x_cm, vbd_cc) and `overrides`: the config
values of the run that replays it (e.g. scenario.replay_file, control.rpm).

`grid_targets` puts a batch of logs on one comparison grid t_n = n * sample_every_s (linear
interpolation of each channel; heading unwrapped first), padded to the longest log: the mask
is 1 where the grid time lies inside the log and inside its window and the channel was logged
on both sides, 0 elsewhere (padding, gaps, outside the window).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mmauv_jax.config import replay as rpl
from mmauv_jax.config.errors import ConfigError
from mmauv_jax.config.loading import Config
from mmauv_jax.fit.spec import CHANNELS, FitSpec

BASELINE_INPUTS = ("battery_x_cm", "vbd_cc")  # what the field's regressions read (fit.baseline)


@dataclasses.dataclass(frozen=True)
class Log:
    name: str  # the file stem (summary.json's held_out[LOG])
    t: np.ndarray  # (K,) s from the log's start, strictly increasing
    channels: Mapping[str, np.ndarray]  # CHANNELS name -> (K,) (NaN: not logged)
    overrides: Mapping[str, object]  # config values of the run that replays this log
    inputs: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)  # name -> (K,)
    path: Path | None = None
    replay: object = None  # config.replay.ReplayFile: the actuator histories replayed
    vehicle: str | None = None  # the vehicle that logged it (`vehicle_id`), None: unknown
    own: Mapping[str, float] = dataclasses.field(default_factory=dict)  # fitted key -> its value
    # in the log's metadata (the start of a per-glider / per-log parameter)

    @property
    def duration(self) -> float:
        return float(self.t[-1])


@dataclasses.dataclass(frozen=True)
class Grid:
    """A batch of logs on one comparison grid."""

    t: np.ndarray  # (N,) s
    target: np.ndarray  # (L, C, N) logged channels (0 where masked)
    mask: np.ndarray  # (L, C, N) 1.0 valid, 0.0 not
    steps_per_sample: int

    @property
    def n_samples(self) -> int:
        return len(self.t)

    def counts(self) -> np.ndarray:
        """Valid samples per channel over the batch, (C,)."""
        return self.mask.sum(axis=(0, 2))


def _interp(tg, t, y, wrap=False):
    """y(t) at tg, NaN outside [t0, tK] and next to a NaN sample of y."""
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    if wrap and ok.any():
        y = y.copy()
        y[ok] = np.degrees(np.unwrap(np.radians(y[ok])))
    out = np.interp(tg, t[ok], y[ok]) if ok.sum() >= 2 else np.full(len(tg), np.nan)
    # a grid point is valid only if both neighbouring log samples are valid
    idx = np.clip(np.searchsorted(t, tg, side="right"), 1, len(t) - 1)
    near = ok[idx - 1] & ok[idx]
    inside = (tg >= t[0]) & (tg <= t[-1])
    return np.where(near & inside, out, np.nan)


def grid_targets(logs: Sequence[Log], sample_every_s: float, dt: float,
                 windows: Sequence[tuple[float, float]], n_samples: int | None = None) -> Grid:
    """The logs on the grid t_n = n sample_every_s, n < n_samples (default: to cover the longest
    log). `windows[i]` = (t0, t1) of log i."""
    steps = int(round(sample_every_s / dt))
    longest = max(min(lg.duration, w[1]) for lg, w in zip(logs, windows))
    n = n_samples if n_samples is not None else int(math.floor(longest / sample_every_s + 1e-9)) + 1
    tg = np.arange(n) * sample_every_s
    target = np.zeros((len(logs), len(CHANNELS), n))
    mask = np.zeros_like(target)
    for i, (lg, (t0, t1)) in enumerate(zip(logs, windows)):
        in_win = (tg >= t0) & (tg <= t1)
        for c, name in enumerate(CHANNELS):
            y = lg.channels.get(name)
            if y is None:
                continue
            v = _interp(tg, lg.t, y, wrap=name == "heading_deg")
            ok = np.isfinite(v) & in_win
            target[i, c] = np.where(ok, v, 0.0)
            mask[i, c] = ok
    return Grid(tg, target, mask, steps)


def log_from_trace(name: str, trace: Mapping[str, np.ndarray], overrides: Mapping[str, object],
                   every: int = 1, noise: Mapping[str, float] | None = None, rng=None,
                   path: Path | None = None) -> Log:
    """A Log made from a simulated trace (channel -> (K,) arrays, `sim.trace` names): every
    `every`-th sample, plus white noise of standard deviation `noise[channel]` (for tests and
    studies that fit the simulator's own runs)."""
    t = np.asarray(trace["t"], float)[::every]
    t = t - t[0]
    channels = {}
    for name_c, (tr, _unit) in CHANNELS.items():
        y = np.asarray(trace[tr], float)[::every].copy()
        if noise and noise.get(name_c):
            y = y + (rng or np.random.default_rng(0)).normal(0.0, noise[name_c], size=y.shape)
        channels[name_c] = y
    return Log(name, t, channels, dict(overrides), {}, path)


def window_list(spec, logs: Sequence[Log]) -> list[tuple[float, float]]:
    return [spec.windows.get(lg.name, spec.window) for lg in logs]


def replay_options(cfg: Config, t_end: float | None = None, output_every_s: float | None = None):
    """The Options of the fit's replays: the config's, open loop on the logs (reference replay),
    the exact model; `t_end` / `output_every_s` when given."""
    opts = cfg.options()
    changes = {"reference": "replay", "smooth": False, **rpl.open_loop_laws(opts)}
    if t_end is not None:
        changes["t_end"] = t_end
    if output_every_s is not None:
        changes["output_every_s"] = output_every_s
    return dataclasses.replace(opts, **changes)


def vehicle_id(f) -> str | None:
    """The vehicle that wrote a replay file: its metadata's `vehicle_id`, else a Seaglider dive's
    glider ($ID of its .log: "sg195"); None if neither."""
    meta = f.metadata or {}
    if meta.get("vehicle_id") is not None:
        return str(meta["vehicle_id"])
    gid = (meta.get("seaglider") or {}).get("log", {}).get("ID")
    if isinstance(gid, (int, float)) and math.isfinite(gid):
        return f"sg{int(gid):03d}"
    return None


def log_from_replay(f, overrides: Mapping[str, object] | None = None,
                    own: Mapping[str, float] | None = None) -> Log:
    """A Log of a replay file (`config.replay.ReplayFile`): its logged outputs by the names of
    CHANNELS, the baseline's inputs (battery_x_cm from the file's mass column), its histories."""
    p = Path(f.path)
    channels = {name: np.asarray(f.columns[tr], float) for name, (tr, _u) in CHANNELS.items()
                if tr in f.columns}
    inputs = {}
    if any(c in f.columns for c in rpl.MASS_COLUMNS):
        inputs["battery_x_cm"] = 100.0 * rpl.mass_command(f, f.t)
    if "vbd_cc" in f.columns:
        inputs["vbd_cc"] = np.asarray(f.columns["vbd_cc"], float)
    return Log(p.stem, np.asarray(f.t, float), channels, dict(overrides or {}), inputs, p, f,
               vehicle_id(f), dict(own or {}))


def _metadata_values(cfg: Config, spec: FitSpec, f) -> dict:
    if not spec.log_parameters or "seaglider" not in f.metadata or cfg.options().preset.value != "seaglider":
        return {}
    from mmauv_jax.output import seaglider

    return {k: v for k, v in seaglider.glider_overrides(f.metadata).items() if k not in cfg.explicit}


def log_overrides(cfg: Config, spec: FitSpec, f) -> dict:
    """The log's own vehicle values where its metadata has them and `fit.log_parameters` is on:
    a Seaglider dive's glider from its .log (`output.seaglider.glider_overrides`: mass, hd_a/b/c,
    rho, CG height, stroke, VBD range); keys set in the config or fitted keep those values (a
    fitted component "KEY[i]" replaces that component only)."""
    return {k: v for k, v in _metadata_values(cfg, spec, f).items() if k not in spec.keys}


def own_values(cfg: Config, spec: FitSpec, f) -> dict:
    """Fitted key -> the log's own value of it (its metadata, as `log_overrides`), for the keys
    (and components "KEY[i]") the metadata sets."""
    from mmauv_jax.fit.spec import component_of

    vals = _metadata_values(cfg, spec, f)
    out = {}
    for key in spec.keys:
        base, comp = component_of(key)
        if base in vals:
            out[key] = float(vals[base] if comp is None else vals[base][comp])
    return out


def read_log_file(p: Path):
    """A log as a `config.replay.ReplayFile`: a replay file (.parquet, .csv), or a Seaglider dive's
    .eng with its .log beside it, imported as `mmauv import seaglider` does."""
    if Path(p).suffix != ".eng":
        return rpl.read_replay_file(p)
    from mmauv_jax.output import seaglider

    df, meta, _assumed = seaglider.import_dive(p, Path(p).with_suffix(".log"))
    cols = {c: df[c].to_numpy(float) for c in df.columns
            if c in rpl.ACTUATOR_COLUMNS + rpl.LOGGED_COLUMNS}
    return rpl.ReplayFile(str(p), df["t"].to_numpy(float), cols, meta)


def load_logs(cfg: Config, spec: FitSpec) -> tuple[list[Log], list[Log]]:
    """(training logs, held-out logs) of `spec`, each read and checked against the vehicle: a
    file the vehicle cannot replay (a missing actuator column, one it lacks) is a ConfigError
    naming the file, before any compute."""
    opts = replay_options(cfg)
    out = []
    for role, paths in (("fit.logs", spec.logs), ("fit.held_out", spec.held_out)):
        logs = []
        for p in paths:
            try:
                f = read_log_file(p)
                rpl.check_columns(f, opts)
            except ConfigError as exc:
                raise ConfigError(f"{role}: {p} cannot be replayed on this vehicle: {exc}") from None
            if f.duration < spec.sample_every_s:
                raise ConfigError(f"{role}: {p} lasts {f.duration:g} s, shorter than "
                                  f"fit.sample_every_s = {spec.sample_every_s:g} s")
            logs.append(log_from_replay(f, log_overrides(cfg, spec, f), own_values(cfg, spec, f)))
        out.append(logs)
    return out[0], out[1]
