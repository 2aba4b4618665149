"""Study seaglider_fit: `mmauv fit` on the sample Seaglider dives (fit / held out as
mmauv_jax/data/seaglider/README.md marks them); the fitted values against the gliders' logs; the
held-out errors of the fitted model, the unfitted preset and the field's baseline; the study's
criteria per held-out dive (a table: they are not claims of the thesis)."""
from __future__ import annotations

import dataclasses
import math

from mmauv_jax.config.loading import ConfigError, load_config
from mmauv_jax.fit.baseline import run_baseline
from mmauv_jax.fit.figure import write_figure
from mmauv_jax.fit.logs import load_logs
from mmauv_jax.fit.optimise import run_fit
from mmauv_jax.fit.spec import parse_fit
from mmauv_jax.output import io

LOG_KEYS = {"vehicle.hd_a": "HD_A", "vehicle.hd_b": "HD_B", "vehicle.hd_c": "HD_C"}
ZERO_OF = {"vehicle.battery_zero_cm": "C_PITCH", "vehicle.vbd_neutral_cc": "C_VBD"}


def validate_study(study, source):
    """The [fit] table's logs exist (paths relative to the working folder or sweeps/)."""
    import tomllib
    from pathlib import Path

    del study
    path = Path("sweeps") / source
    if path.is_file():
        fit = tomllib.loads(path.read_text()).get("fit", {})
        for name in list(fit.get("logs", [])) + list(fit.get("held_out", [])):
            if not (Path(name).exists() or (path.parent / name).exists()):
                raise ConfigError(f"{source}: fit: log {name!r} not found")


def _config(ctx):
    cfg = load_config(str(ctx.path), allowed_tables=("study", "fit"))
    fit = dict(cfg.tables["fit"])
    if ctx.quick:  # the pipeline on 200 s of two fitted dives and one held out, one iteration
        fit.update(iterations=1, polish=1, window=[200.0, 400.0], logs=fit["logs"][:2],
                   held_out=fit["held_out"][:1])
    return dataclasses.replace(cfg, tables={**cfg.tables, "fit": fit})


def _fmt(v, digits=4):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}g}"


def _own(key, group, logs_meta):
    """The gliders' own value of a fitted key, as their logs give it."""
    metas = {n: m for n, m in logs_meta.items() if group is None or m.get("ID") == int(group[2:])}
    base = key.split("@")[0]
    if base in LOG_KEYS:
        vals = sorted({_fmt(m.get(LOG_KEYS[base])) for m in metas.values()})
        return ", ".join(vals)
    if base in ZERO_OF:
        vals = sorted({_fmt(m.get(ZERO_OF[base])) for m in metas.values()})
        return f"0 (at ${ZERO_OF[base]} = {', '.join(vals)})"
    if base == "vehicle.r_bg[2]":
        vals = sorted({_fmt(m.get("PITCH_GAIN")) for m in metas.values()})
        return f"the start, from $PITCH_GAIN = {', '.join(vals)} deg/cm"
    return "none (estimated in the preset)"


def _param_rows(summary, logs_meta):
    rows = []
    for key, p in summary["params"].items():
        groups = p.get("groups") or {None: p}
        for g, e in groups.items():
            name = key if g is None else f"{key} ({g})"
            rows.append([name, _fmt(e["start"]), _fmt(e["fitted"]), _fmt(e["sigma"], 2),
                         _own(key, g, logs_meta)])
    return rows


def _held_rows(summary):
    held_rows, criteria, sentences = [], [], []
    for name, e in summary["held_out"].items():
        b, a, bl = e["before"], e["after"], e["baseline"] or {}
        held_rows.append([name] + [_fmt(x.get(m)) for m in ("rms_pitch_deg", "rms_zdot", "rms_depth_m")
                                   for x in (b, a, bl)])
        pitch_ok = a["rms_pitch_deg"] < b["rms_pitch_deg"] and a["rms_pitch_deg"] < bl.get("rms_pitch_deg", math.inf)
        zdot_ok = a["rms_zdot"] < b["rms_zdot"] and a["rms_zdot"] <= 1.1 * bl.get("rms_zdot", math.inf)
        for what, ok, ours, ref in (
                ("pitch", pitch_ok, a["rms_pitch_deg"],
                 f"preset {_fmt(b['rms_pitch_deg'])}, baseline {_fmt(bl.get('rms_pitch_deg'))} deg"),
                ("vertical speed", zdot_ok, a["rms_zdot"],
                 f"preset {_fmt(b['rms_zdot'])}, steady flight model {_fmt(bl.get('rms_zdot'))} m/s "
                 "(must be within 10 %)")):
            # the study's own criterion, not a claim of the thesis: a table row, not a check
            criteria.append([name, what, "rms error below the preset's and the baseline's"
                             if what == "pitch" else "below the preset's, within 10 % of the flight model's",
                             ref, _fmt(ours), "holds" if ok else "fails"])
        sentences.append(f"Held-out {name}: rms pitch {_fmt(b['rms_pitch_deg'])} (preset) -> "
                         f"{_fmt(a['rms_pitch_deg'])} deg (fitted), baseline {_fmt(bl.get('rms_pitch_deg'))}; "
                         f"rms vertical speed {_fmt(b['rms_zdot'])} -> {_fmt(a['rms_zdot'])} m/s, "
                         f"flight model {_fmt(bl.get('rms_zdot'))}.")
    return held_rows, criteria, sentences


def _phase_rows(summary):
    rows = []
    parts = [(f"held out {name}", e) for name, e in summary["phases"]["held_out_by_log"].items()]
    for label, phases in parts + [("training dives (pooled)", summary["phases"]["train"])]:
        for ph, e in phases.items():
            rows.append([label, ph, str(e["samples"])]
                        + [_fmt(e[c][m]) for c in ("pitch_deg", "zdot") for m in ("before", "after", "baseline")])
    return rows


def analyse(ctx):
    cfg = _config(ctx)
    spec = parse_fit(cfg)
    train, held = load_logs(cfg, spec)
    result = run_fit(cfg, spec, train, held, log=lambda s: None)
    base = run_baseline(cfg, train, held, spec, {"train": result.train["grid"],
                                                  "held_out": result.held_out["grid"]})
    from mmauv_jax.cli.fit import summary_dict

    summary = summary_dict(result, base)
    io.write_json(summary, ctx.out_dir / "summary.json")
    fig = write_figure(result, ctx.out_dir / "fit.png")

    logs_meta = {lg.name: lg.replay.metadata["seaglider"]["log"] for lg in train + held}
    rows = _param_rows(summary, logs_meta)
    if base["model"].get("hd"):
        for key, v in base["model"]["hd"].items():
            rows.append([f"{key} (baseline: steady flight model on the training logs' steady "
                         f"segments, {base['model']['steady_samples']} samples)", "-", _fmt(v), "-",
                         _own(key, None, logs_meta)])
    tables = [("Fitted parameters (start: the preset, or for a per-glider key that glider's own "
               "log; sigma: Gauss-Newton at the optimum, which assumes independent residuals: "
               "optimistic for model error correlated in time) and the gliders' own log values",
               ["key", "start", "fitted", "sigma", "the gliders' logs"], rows)]
    held_rows, criteria, sentences = _held_rows(summary)
    tables.append(("Held-out dives: rms errors of the preset (before), the fitted model (after) "
                   "and the field's baseline",
                   ["dive", "pitch deg before", "after", "baseline", "zdot m/s before", "after",
                    "baseline", "depth m before", "after", "baseline"], held_rows))
    sentences.insert(0, f"Fit of {', '.join(result.keys)} on {', '.join(summary['train'])} "
                        f"({spec.iterations} Adam iterations, {spec.polish} Gauss-Newton steps, "
                        f"{result.search_wall_s:.0f} s); training loss {result.loss_before:.4g} -> "
                        f"{result.loss_after:.4g}.")
    tables.append(("The study's criteria on the held-out dives (ours: the fitted model's rms error)",
                   ["dive", "channel", "criterion", "reference", "ours", "verdict"], criteria))
    tables.append(("Where the fit gains: rms errors by phase of the flight (surface: shallower "
                   "than 20 m; apogee: within 300 s of the deepest sample; after a battery move: "
                   "within 120 s of it; steady: the rest)",
                   ["dives", "phase", "samples", "pitch deg before", "after", "baseline",
                    "zdot m/s before", "after", "baseline"], _phase_rows(summary)))
    return {"figures": [(fig, "Seaglider fit: loss, logged vs simulated (fitted and held-out dives)")],
            "tables": tables, "sentences": sentences}
