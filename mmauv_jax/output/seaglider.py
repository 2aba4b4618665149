"""Seaglider dive logs (.eng + .log) into the replay format (config/replay.py), in SI units.

The .eng file: `%key: value` header lines, `%columns:` (comma-separated names), `%data:`, then
one whitespace-separated row per sample. The .log file: `$NAME,value[,value...]` parameter and
event lines ($MASS [g], $RHO [g/cc], $HD_A/B/C, $C_PITCH, $PITCH_CNV, $C_VBD, $VBD_CNV, $GCHEAD
with the $GC columns, $STATE ...). Both as the Seaglider basestation writes them.

Columns written (the replay file's names): t = elaps_t [s]; z = depth / 100 [m] (the .eng depth
is in cm); theta_deg = pitchAng, phi_deg = rollAng, psi_deg = head [deg, as logged];
battery_x_cm = -pitchCtl [cm from C_PITCH, > 0 forward: pitchCtl < 0 pitches the nose down]; battery_roll_deg = rollCtl [deg]; vbd_cc = vbdCC
[cc from C_VBD]; zdot [m/s, down] the centred difference of z; gc_phase = GC_phase. The log's
parameters travel as metadata (`seaglider.log`), with the $GC table and the $STATE events.
Every bad input is a ConfigError naming the file, the line and the column (CLI: exit 2).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mmauv_jax.config.errors import ConfigError
from mmauv_jax.config.replay import time_axis_problem

# .eng column -> (replay column, factor to the replay unit)
ENG_COLUMNS = {
    "elaps_t": ("t", 1.0),
    "depth": ("z", 0.01),  # cm -> m
    "head": ("psi_deg", 1.0),
    "pitchAng": ("theta_deg", 1.0),
    "rollAng": ("phi_deg", 1.0),
    "pitchCtl": ("battery_x_cm", -1.0),  # pitchCtl < 0 is the battery forward (nose down): ours > 0
    "rollCtl": ("battery_roll_deg", 1.0),
    "vbdCC": ("vbd_cc", 1.0),
    "GC_phase": ("gc_phase", 1.0),
}
SAMPLE_DIR = Path(__file__).resolve().parents[1] / "data" / "seaglider"
# the sample dives (data/seaglider/README.md): name -> role in a fit
SAMPLE_DIVES = {"sg175_colvos_d013": "fit", "sg195_tropics_d041_descent": "fit",
                "sg175_colvos_d012": "held_out", "sg194_colvos_d010": "held_out",
                "sg195_tropics_d045_apogee": "fit", "sg195_tropics_d092_apogee": "fit",
                "sg195_tropics_d137_apogee": "held_out"}
REQUIRED_LOG = ("MASS", "RHO", "HD_A", "HD_B", "HD_C", "C_PITCH", "PITCH_CNV", "C_VBD", "VBD_CNV")


def _text_lines(p: Path) -> list[str]:
    """The lines of a text file; ConfigError naming it when missing or not text."""
    if not p.is_file():
        raise ConfigError(f"{p}: file not found")
    try:
        return p.read_text(errors="strict").splitlines()
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a text file ({exc.reason} at byte {exc.start})") from None


def read_eng(path: str | Path) -> pd.DataFrame:
    """The needed columns of an .eng file (`ENG_COLUMNS`), as floats in the .eng's units."""
    p = Path(path)
    lines = _text_lines(p)
    names, data_at = None, None
    for n, line in enumerate(lines, 1):
        if line.startswith("%columns:"):
            names = [c.strip() for c in line.split(":", 1)[1].split(",") if c.strip()]
        elif line.startswith("%data:"):
            data_at = n
            break
    if names is None:
        raise ConfigError(f"{p}: no '%columns:' header line: not a Seaglider .eng file")
    if data_at is None:
        raise ConfigError(f"{p}: no '%data:' line after the header: not a Seaglider .eng file")
    for c in ENG_COLUMNS:
        if c not in names:
            raise ConfigError(f"{p}: line {_line_of(lines, '%columns:')}: column {c!r} missing from "
                              f"%columns (needed: {', '.join(ENG_COLUMNS)})")
    idx = {c: names.index(c) for c in ENG_COLUMNS}
    rows: list[list[float]] = []
    for n, line in enumerate(lines[data_at:], data_at + 1):
        if not line.strip() or line.startswith("%"):
            continue
        cells = line.split()
        if len(cells) != len(names):
            raise ConfigError(f"{p}: line {n}: {len(cells)} values for {len(names)} columns")
        row = []
        for c, i in idx.items():
            try:
                row.append(float(cells[i]))
            except ValueError:
                raise ConfigError(f"{p}: line {n}: column {c!r}: {cells[i]!r} is not a number") from None
        rows.append(row)
    if len(rows) < 2:
        raise ConfigError(f"{p}: {len(rows)} data row(s): a dive needs at least 2")
    df = pd.DataFrame(rows, columns=list(idx))
    t = df["elaps_t"].to_numpy()
    data_lines = [n for n, line in enumerate(lines[data_at:], data_at + 1)
                  if line.strip() and not line.startswith("%")]
    row, problem = time_axis_problem(t)
    if problem:
        raise ConfigError(f"{p}: line {data_lines[row]}: column 'elaps_t' {problem}")
    for c in ("pitchCtl", "rollCtl", "vbdCC"):
        bad = ~np.isfinite(df[c].to_numpy())
        if bad.any():
            raise ConfigError(f"{p}: line {data_lines[int(np.argmax(bad))]}: column {c!r} is not finite "
                              "(an actuator history must be)")
    return df


def _line_of(lines, prefix) -> int:
    return next((n for n, line in enumerate(lines, 1) if line.startswith(prefix)), 0)


def _value(text: str):
    try:
        return float(text)
    except ValueError:
        return text.strip()


def read_log(path: str | Path) -> dict[str, Any]:
    """The $ lines of a .log file: {NAME: value or [values]}, with 'GC' a list of dicts (by
    $GCHEAD) and 'STATE' a list of [t, text...]; ConfigError naming the file and line."""
    p = Path(path)
    lines = _text_lines(p)
    out: dict[str, Any] = {}
    gc_head, gc, state, where = None, [], [], {}
    for n, line in enumerate(lines, 1):
        if not line.startswith("$"):
            continue
        name, _, rest = line[1:].partition(",")
        fields = rest.split(",") if rest else []
        if name == "GCHEAD":
            gc_head = fields
        elif name == "GC":
            if gc_head is None:
                raise ConfigError(f"{p}: line {n}: a $GC line before $GCHEAD")
            if len(fields) != len(gc_head):
                raise ConfigError(f"{p}: line {n}: $GC has {len(fields)} values for {len(gc_head)} "
                                  "$GCHEAD columns")
            gc.append({h: _value(v) for h, v in zip(gc_head, fields)})
        elif name == "STATE":
            state.append([_value(v) for v in fields])
        else:
            vals = [_value(v) for v in fields]
            out[name] = vals[0] if len(vals) == 1 else vals
            where[name] = n
    for key in REQUIRED_LOG:
        if key not in out:
            raise ConfigError(f"{p}: no ${key} line (needed: {', '.join('$' + k for k in REQUIRED_LOG)})")
        if not isinstance(out[key], float):
            raise ConfigError(f"{p}: line {where[key]}: ${key} = {out[key]!r} is not a number")
    out["GC"], out["STATE"] = gc, state
    return out


def sample_dive(name: str) -> tuple[Path, Path]:
    """(.eng, .log) paths of a sample dive (`SAMPLE_DIVES`)."""
    if name not in SAMPLE_DIVES:
        raise ConfigError(f"sample dive {name!r}: allowed {', '.join(SAMPLE_DIVES)}")
    return SAMPLE_DIR / f"{name}.eng", SAMPLE_DIR / f"{name}.log"


def import_dive(eng_path: str | Path, log_path: str | Path):
    """(replay DataFrame, metadata dict, the assumptions line) of one dive."""
    eng = read_eng(eng_path)
    log = read_log(log_path)
    df = pd.DataFrame({new: eng[old].to_numpy() * f for old, (new, f) in ENG_COLUMNS.items()})
    df["t"] = df["t"] - df["t"].iloc[0]
    # vertical speed (down) from the logged depth: centred differences, one-sided at the ends
    df["zdot"] = np.gradient(df["z"].to_numpy(), df["t"].to_numpy())
    rho = log["RHO"] * 1000.0  # g/cc -> kg/m^3
    meta = {"source": {"eng": str(eng_path), "log": str(log_path)},
            "t0_elaps_s": float(eng["elaps_t"].iloc[0]),  # t = elaps_t - t0 ($GC st_secs are elaps_t)
            "seaglider": {"log": {k: v for k, v in log.items()},
                          "mass_kg": log["MASS"] / 1000.0, "rho_kg_m3": rho,
                          "neutral_volume_m3": log["MASS"] / 1000.0 / rho}}
    assumed = (f"assumed: vbd_cc = vbdCC, 0 at C_VBD = {log['C_VBD']:g} AD, the neutral volume "
               f"MASS/RHO = {log['MASS'] / 1000.0:g} kg / {rho:g} kg/m^3 = "
               f"{meta['seaglider']['neutral_volume_m3'] * 1e3:.2f} L; battery_x_cm = -pitchCtl (> 0 forward), 0 at "
               f"C_PITCH = {log['C_PITCH']:g} AD ({log['PITCH_CNV']:g} cm/AD); units: depth cm -> z m, "
               "angles deg as logged (pitch > 0 nose up, heading compass), zdot from d(depth)/dt, "
               "t from the first row")
    return df, meta, assumed


def glider_overrides(meta, battery_kg: float | None = None) -> dict[str, float]:
    """Config values of the `seaglider` preset for the glider of a dive, from its log (metadata of
    `import_dive`): the mass split hull / battery (battery `battery_kg`, default the preset's
    estimate), $HD_A/B/C, $RHO, the hull CG height from $PITCH_GAIN (the static pitch per cm of
    battery: (m_v z_g + m_p e) = m_p / PITCH_GAIN, as the preset), the rail half-stroke from
    $PITCH_MIN/MAX about $C_PITCH and the VBD range from $VBD_MIN/MAX about $C_VBD."""
    import math

    from mmauv_jax.config import presets

    log = meta["seaglider"]["log"]
    table = presets.preset_values("seaglider")
    m_p = table["vehicle.m_p"] if battery_kg is None else float(battery_kg)
    mass = log["MASS"] / 1000.0
    e = table["vehicle.battery_offset"]
    gain = log.get("PITCH_GAIN", None)
    out = {"vehicle.m_v": mass - m_p, "vehicle.m_p": m_p, "vehicle.hd_a": log["HD_A"],
           "vehicle.hd_b": log["HD_B"], "vehicle.hd_c": log["HD_C"], "environment.rho_w": round(log["RHO"] * 1000.0, 9)}
    if isinstance(gain, float) and gain > 0:
        per_m = math.radians(gain) * 100.0  # deg/cm -> rad/m
        out["vehicle.r_bg"] = (0.0, 0.0, (m_p / per_m - m_p * e) / (mass - m_p))
    if all(isinstance(log.get(k), float) for k in ("PITCH_MIN", "PITCH_MAX")):
        travel = [abs(log[k] - log["C_PITCH"]) * log["PITCH_CNV"] for k in ("PITCH_MIN", "PITCH_MAX")]
        out["vehicle.r_max"] = max(travel) / 100.0
    if all(isinstance(log.get(k), float) for k in ("VBD_MIN", "VBD_MAX")):
        ends = sorted((log[k] - log["C_VBD"]) * log["VBD_CNV"] for k in ("VBD_MIN", "VBD_MAX"))
        out["vehicle.vbd_min_cc"], out["vehicle.vbd_max_cc"] = ends
    return out


def dive_config(meta, replay_file: str | Path | None = None, extra: dict | None = None):
    """The validated Config of the `seaglider` preset with `glider_overrides(meta)` (and `extra`,
    flat key -> value, over them); with `replay_file`, scenario.reference = 'replay' on it."""
    from mmauv_jax.config.loading import config_from_dict

    flat = {"vehicle.preset": "seaglider", **glider_overrides(meta), **(extra or {})}
    if replay_file is not None:
        flat.update({"scenario.reference": "replay", "scenario.replay_file": str(replay_file)})
    tables: dict[str, dict] = {}
    for key, v in flat.items():
        section, name = key.split(".", 1)
        tables.setdefault(section, {})[name] = list(v) if isinstance(v, tuple) else v
    return config_from_dict(tables)


def write_dive(df: pd.DataFrame, meta, out: str | Path) -> Path:
    """Write a replay file: parquet (metadata under the mmauv_jax key) or CSV (metadata as a
    leading '# mmauv_jax: {json}' comment line)."""
    import json

    from mmauv_jax.output import io

    out = Path(out)
    if out.suffix.lower() == ".csv":
        text = "# mmauv_jax: " + json.dumps(io.jsonable(meta), sort_keys=True) + "\n" + df.to_csv(index=False)
        io.atomic_write_bytes(out, text.encode())
    elif out.suffix.lower() == ".parquet":
        io.write_parquet(df, out, meta)
    else:
        raise ConfigError(f"--out {str(out)!r}: allowed a .parquet or .csv file")
    return out


def cmd_import(args) -> int:
    """`mmauv import seaglider DIVE.eng DIVE.log --out dive.parquet`."""
    df, meta, assumed = import_dive(args.eng, args.log)
    path = write_dive(df, meta, args.out)
    print(f"import seaglider: {assumed}")
    print(f"import seaglider: wrote {len(df)} rows ({df['t'].iloc[-1]:.0f} s, max depth "
          f"{df['z'].max():.1f} m) to {path}")
    return 0
