"""Replay files: logged actuator histories as jax arrays on the controller's time grid.

A replay file (parquet or CSV) has a time column `t` (s, strictly increasing; the run starts at
its first row) and the trace channels of the actuators the vehicle has, in the trace's names and
units (a `trace.parquet` of `mmauv simulate` is a replay file):

    r_d [m]            mass drive command (the mass's PD, eq 3.19, tracks it)
    r_px [m]           mass position (the drive's command where r_d is absent; initial position)
    battery_x_cm [cm]  glider battery position (the same moving mass, in cm)
    delta_dp_deg       dive-plane angle applied (> 0: tail down)
    delta_rudder_deg   rudder angle applied (> 0: tail to starboard)
    thrust_N [N]       thruster force (thesis vehicle)
    rpm [rpm]          propeller speed (REMUS 100)
    vbd_cc [cc]        buoyancy engine volume (glider)
    battery_roll_deg   glider battery rotation

and, for comparison only, the logged outputs `z` [m], `theta_deg`, `phi_deg`, `psi_deg`, `zdot`
[m/s, down]. Angles applied are the actuators' delivered angles (the servos and lags of the
closed loop are bypassed: the log is what they delivered); the mass is the one actuator driven
through its drive, because it is a degree of freedom of the plant (DESIGN.md, "Replay").

Batching: every history is resampled (linear interpolation) onto the controller grid
t_k = k dt, k = 0 .. n_steps, of ONE horizon for the whole batch; a log shorter than the
horizon holds its last values and its `valid` mask is 0 beyond its end (`ReplayLog.valid` on
the trace's sample grid). The leaves of `ReplayInputs` are (n_steps + 1,) per run, (B, n_steps + 1)
in a batch: `Params.replay`.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.errors import ConfigError

RAD2DEG = 180.0 / math.pi  # the trace's factor (sim/trace.py): deg / RAD2DEG inverts it
MASS_COLUMNS = ("r_d", "r_px", "battery_x_cm")
ACTUATOR_COLUMNS = MASS_COLUMNS + ("delta_dp_deg", "delta_rudder_deg", "thrust_N", "rpm", "vbd_cc",
                                   "battery_roll_deg")
LOGGED_COLUMNS = ("z", "theta_deg", "phi_deg", "psi_deg", "zdot")
POSE_COLUMNS = ("z", "phi_deg", "theta_deg", "psi_deg")  # the initial pose, from the first row


class ReplayInputs(NamedTuple):
    """The actuator histories of one run on the controller grid (each (n_steps + 1,), (B, n) in a
    batch; None: the vehicle has no such actuator) and the initial pose (() per run)."""

    r_d: jax.Array  # m: mass drive command
    thrust: jax.Array | None  # N
    delta: jax.Array | None  # rad: dive planes
    delta_rudder: jax.Array | None  # rad
    rpm: jax.Array | None  # rpm
    vbd: jax.Array | None  # cc: buoyancy engine (glider)
    battery_roll: jax.Array | None  # rad: battery rotation (glider)
    z0: jax.Array  # m
    phi0: jax.Array  # rad
    theta0: jax.Array  # rad
    psi0: jax.Array  # rad
    r_px0: jax.Array  # m: initial mass position


class ReplayLog(NamedTuple):
    """The logged outputs on the trace's sample grid t = 0, output_every_s, ... (each
    (n_samples + 1,), (B, n) in a batch; NaN where not logged) and the mask of the samples within
    the log (1.0) or beyond its end (0.0)."""

    z: np.ndarray  # m
    theta_deg: np.ndarray
    phi_deg: np.ndarray
    psi_deg: np.ndarray
    zdot: np.ndarray  # m/s, down
    valid: np.ndarray


@dataclasses.dataclass(frozen=True)
class ReplayFile:
    """A replay file as read: time from 0 (s), columns (float arrays), parquet metadata."""

    path: str
    t: np.ndarray
    columns: Mapping[str, np.ndarray]
    metadata: Mapping[str, Any]

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def read_replay_file(path: str | Path) -> ReplayFile:
    """Read and check a replay file (.parquet or .csv); ConfigError naming the file, and for a
    bad cell its line and column."""
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"scenario.replay_file = {str(path)!r}: file not found")
    meta: dict[str, Any] = {}
    if p.suffix.lower() == ".parquet":
        import json

        import pyarrow.parquet as pq

        try:
            df = pd.read_parquet(p)
            # the metadata output/io.write_parquet writes (config/ imports nothing outside config/)
            meta = json.loads((pq.read_schema(p).metadata or {}).get(b"mmauv_jax", b"{}"))
        except Exception as exc:  # noqa: BLE001 (pyarrow raises many types): name the file
            raise ConfigError(f"{p}: not a readable parquet file ({exc})") from None
        first_line = None
    elif p.suffix.lower() == ".csv":
        try:
            # cells as written: a blank or "nan" logged cell is a NaN sample (_numeric), not a
            # pandas NA that the cell check would refuse
            df = pd.read_csv(p, comment="#", skip_blank_lines=True, dtype=str, keep_default_na=False)
        except Exception as exc:  # noqa: BLE001
            raise ConfigError(f"{p}: not a readable CSV file ({exc})") from None
        first_line = _csv_first_data_line(p)
        meta = _csv_metadata(p)
    else:
        raise ConfigError(f"scenario.replay_file = {str(path)!r}: allowed a .parquet or .csv file")
    if "t" not in df.columns:
        raise ConfigError(f"{p}: no time column 't' (columns: {', '.join(map(str, df.columns))})")
    cols: dict[str, np.ndarray] = {}
    for name in df.columns:
        if name not in ACTUATOR_COLUMNS + LOGGED_COLUMNS + ("t",):
            continue  # other trace channels or sensor columns: not used
        cols[name] = _numeric(df[name], p, name, first_line)
    t = cols.pop("t")
    if t.size < 2:
        raise ConfigError(f"{p}: {t.size} row(s): a replay needs at least 2")
    row, problem = time_axis_problem(t)
    if problem:
        raise ConfigError(f"{p}: {_where(first_line, row)}column 't' {problem}")
    for name, v in cols.items():
        bad = ~np.isfinite(v)
        if name in ACTUATOR_COLUMNS and bad.any():
            raise ConfigError(f"{p}: {_where(first_line, int(np.argmax(bad)))}column {name!r} is "
                              "not finite (an actuator history must be)")
    return ReplayFile(str(p), t - t[0], cols, meta)


def _csv_metadata(p: Path) -> dict:
    """The '# mmauv_jax: {json}' comment line of a CSV replay file (output/seaglider.py), or {}."""
    import json

    with p.open() as fh:
        for line in fh:
            if line.startswith("# mmauv_jax:"):
                try:
                    return json.loads(line.split(":", 1)[1])
                except ValueError:
                    raise ConfigError(f"{p}: the '# mmauv_jax:' line is not JSON") from None
            if not line.startswith("#"):
                return {}
    return {}


def _csv_first_data_line(p: Path) -> int:
    """1-based line number of the first data row of a CSV (after comments and the header)."""
    with p.open() as fh:
        header_seen = False
        for n, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            if header_seen:
                return n
            header_seen = True
    return 0


def time_axis_problem(t: np.ndarray) -> tuple[int, str]:
    """(row, what is wrong) of the first sample of a time column that is not finite or not
    increasing; (0, "") for a valid time axis."""
    bad = ~np.isfinite(t)
    if bad.any():
        return int(np.argmax(bad)), "is not finite"
    step = np.diff(t)
    if np.any(step <= 0):
        i = int(np.argmax(step <= 0)) + 1
        return i, f"is not increasing ({t[i - 1]:g} then {t[i]:g})"
    return 0, ""


def _where(first_line, row: int) -> str:
    return "" if first_line is None else f"line {first_line + row}: "


def _numeric(series, p: Path, name: str, first_line) -> np.ndarray:
    import pandas as pd

    if first_line is None:  # parquet: typed columns
        try:
            return np.asarray(series, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{p}: column {name!r} is not numeric") from None
    values = pd.to_numeric(series.str.strip(), errors="coerce").to_numpy(float)
    bad = np.isnan(values) & ~series.str.strip().str.lower().isin(["nan", ""]).to_numpy()
    if bad.any():
        i = int(np.argmax(bad))
        raise ConfigError(f"{p}: line {first_line + i}: column {name!r}: {series.iloc[i]!r} is not a "
                          "number")
    return values


# ---- which columns a vehicle needs --------------------------------------------------------------

def vehicle_columns(opts) -> tuple[tuple[str, ...], frozenset]:
    """(required columns, the actuator columns the vehicle can use) for `opts` (`Options`).

    Required: one mass column where the actuation moves the mass (else the mass is held at the
    centre, or at the file's r_px), the planes where it uses them, the rudder with one, the
    thruster (thesis vehicle) or the propeller (REMUS)."""
    from mmauv_jax.config.options import Actuation, VehiclePreset

    if opts.preset == VehiclePreset.SEAGLIDER:  # battery (fore-aft, roll) and buoyancy engine
        req = ("mass", "battery_roll_deg", "vbd_cc")
        return req, frozenset(MASS_COLUMNS + req[1:])
    mass = opts.actuation in (Actuation.MMA, Actuation.COMBINED, Actuation.MANUAL)
    planes = opts.actuation in (Actuation.DP, Actuation.COMBINED, Actuation.MANUAL)
    req = ["mass"] if mass else []
    usable = list(MASS_COLUMNS)
    if opts.remus_form is not None:  # the REMUS's own actuators (control/remus_inputs.py)
        req += ["delta_dp_deg", "delta_rudder_deg", "rpm"]
    else:
        req += ["thrust_N"] + (["delta_dp_deg"] if planes else [])
        req += ["delta_rudder_deg"] if opts.rudder else []
    usable += [c for c in req if c != "mass"]
    if opts.remus_form is None and not planes:  # an all-zero plane column is fine
        usable.append("delta_dp_deg")
    if opts.remus_form is not None:  # a REMUS trace's thrust_N is its propeller's, made from rpm
        usable.append("thrust_N")
    return tuple(req), frozenset(usable)


def check_columns(f: ReplayFile, opts) -> None:
    """ConfigError naming the file and column: a column the vehicle needs is missing, or one of an
    actuator it lacks is nonzero (a trace's constant-0 channels of absent models are fine)."""
    required, usable = vehicle_columns(opts)
    vehicle = f"vehicle.preset = {opts.preset.value!r}, control.actuation = {opts.actuation.value!r}"
    for c in ACTUATOR_COLUMNS:
        if c in f.columns and c not in usable and np.any(f.columns[c] != 0.0):
            raise ConfigError(f"{f.path}: column {c!r} is an actuator that {vehicle} does not have "
                              f"(its columns: {', '.join(sorted(usable))})")
    for c in required:
        if c == "mass":
            if not any(m in f.columns for m in MASS_COLUMNS):
                raise ConfigError(f"{f.path}: no mass column (one of {', '.join(MASS_COLUMNS)}): "
                                  f"the replay on {vehicle} moves the mass")
        elif c not in f.columns:
            raise ConfigError(f"{f.path}: no column {c!r}: the replay on {vehicle} needs "
                              + ", ".join(x if x != "mass" else "a mass column" for x in required))


def horizon(files, output_every_s: float) -> float:
    """The t_end of a batch of replays: the longest duration, rounded down to a multiple of
    output_every_s (s)."""
    longest = max(f.duration for f in files)
    n = math.floor(longest / output_every_s + 1e-9)
    if n < 1:
        raise ConfigError(f"{files[0].path}: lasts {longest:g} s, shorter than "
                          f"scenario.output_every_s = {output_every_s:g} s")
    return n * output_every_s


# ---- resampling onto the grids ------------------------------------------------------------------

def _interp(grid, f: ReplayFile, name):
    """Linear interpolation of a column at `grid` (holding the end values beyond the file)."""
    return np.interp(grid, f.t, f.columns[name])


def mass_command(f: ReplayFile, grid) -> np.ndarray:
    """The mass drive's command (m): r_d, else r_px, else battery_x_cm / 100; 0 without any."""
    if "r_d" in f.columns:
        return _interp(grid, f, "r_d")
    if "r_px" in f.columns:
        return _interp(grid, f, "r_px")
    if "battery_x_cm" in f.columns:
        return _interp(grid, f, "battery_x_cm") / 100.0
    return np.zeros_like(grid)


def replay_inputs(f: ReplayFile, opts) -> ReplayInputs:
    """The histories of one file on `opts`'s controller grid (numpy float64; `to_jax` casts)."""
    check_columns(f, opts)
    grid = np.arange(opts.n_steps + 1) * opts.dt
    required, usable = vehicle_columns(opts)
    have = lambda c: c in f.columns and c in usable  # noqa: E731
    rad = lambda c: _interp(grid, f, c) / RAD2DEG  # noqa: E731
    glider = "vbd_cc" in required
    first = {c: float(f.columns[c][0]) for c in POSE_COLUMNS if c in f.columns
             and np.isfinite(f.columns[c][0])}
    r_d = mass_command(f, grid)
    if "r_px" in f.columns:
        r0 = float(f.columns["r_px"][0])
    elif "battery_x_cm" in f.columns and "r_d" not in f.columns:
        r0 = float(f.columns["battery_x_cm"][0]) / 100.0
    else:
        r0 = float(r_d[0])
    return ReplayInputs(
        r_d=r_d,
        thrust=_interp(grid, f, "thrust_N") if have("thrust_N") else (None if glider else np.zeros_like(grid)),
        delta=rad("delta_dp_deg") if have("delta_dp_deg") else (None if glider else np.zeros_like(grid)),
        delta_rudder=rad("delta_rudder_deg") if opts.rudder else None,
        rpm=_interp(grid, f, "rpm") if opts.remus_form is not None else None,
        vbd=_interp(grid, f, "vbd_cc") if glider else None,
        battery_roll=rad("battery_roll_deg") if glider else None,
        z0=np.float64(first.get("z", 0.0)), phi0=np.float64(first.get("phi_deg", 0.0) / RAD2DEG),
        theta0=np.float64(first.get("theta_deg", 0.0) / RAD2DEG),
        psi0=np.float64(first.get("psi_deg", 0.0) / RAD2DEG), r_px0=np.float64(r0))


def replay_log(f: ReplayFile, opts) -> ReplayLog:
    """The logged outputs of one file on `opts`'s sample grid; NaN where not logged."""
    grid = np.arange(opts.n_samples + 1) * opts.output_every_s
    valid = (grid <= f.duration + 1e-9 * max(1.0, f.duration)).astype(float)
    out = {}
    for c in LOGGED_COLUMNS:
        if c not in f.columns:
            out[c] = np.full(grid.shape, np.nan)
            continue
        v = f.columns[c]
        ok = np.isfinite(v)
        if ok.sum() < 1:
            out[c] = np.full(grid.shape, np.nan)
            continue
        tv, vv = f.t[ok], v[ok]
        if c == "psi_deg":  # compass headings: interpolate the unwrapped angle
            vv = np.rad2deg(np.unwrap(np.deg2rad(vv)))
        out[c] = np.where(valid > 0, np.interp(grid, tv, vv), np.nan)
    return ReplayLog(**out, valid=valid)


def to_jax(inputs: ReplayInputs, dtype=jnp.float64) -> ReplayInputs:
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), inputs)


def stack(items):
    """A batch of ReplayInputs (or ReplayLog) of the same structure: each leaf stacked on axis 0."""
    return jax.tree_util.tree_map(lambda *a: np.stack([np.asarray(x) for x in a]), *items)


def replay_batch(files, opts, dtype=jnp.float64):
    """(ReplayInputs with (B, n_steps + 1) jax leaves, ReplayLog with (B, n_samples + 1) numpy
    arrays) of the files on `opts`'s grids: the histories of a log shorter than opts.t_end hold its
    last values, its `valid` is 0 beyond its end."""
    inputs = to_jax(stack([replay_inputs(f, opts) for f in files]), dtype)
    return inputs, stack([replay_log(f, opts) for f in files])


def with_replay(params, inputs: ReplayInputs):
    """`params` (one run or a batch) with `inputs` as its `replay` leaves."""
    return dataclasses.replace(params, replay=inputs)


def options_for(files, opts):
    """`opts` with t_end the batch's horizon (`horizon`) and scenario.reference = 'replay' (and
    `open_loop_laws`)."""
    return dataclasses.replace(opts, reference="replay", t_end=horizon(files, opts.output_every_s),
                               **open_loop_laws(opts))


def open_loop_laws(opts) -> dict:
    """The law fields a replay of `opts` takes: a preset's autopilot (the REMUS's pvs, which
    follows depth_steps) becomes the schema's laws, which an open-loop replay does not run either."""
    return {"depth_law": "pi_sat", "heading_law": "none"} if opts.depth_law == "pvs" else {}
