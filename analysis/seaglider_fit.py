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
from mmauv_jax.output import seaglider as sg

LOG_KEYS = {"vehicle.hd_a": "HD_A", "vehicle.hd_b": "HD_B", "vehicle.hd_c": "HD_C"}
ZERO_OF = {"vehicle.battery_zero_cm": "C_PITCH", "vehicle.vbd_neutral_cc": "C_VBD"}


def validate_study(study, source):
    import tomllib
    from pathlib import Path

    del study
    path = Path("sweeps") / source
    if path.is_file():
        fit = tomllib.loads(path.read_text()).get("fit", {})
        for name in list(fit.get("logs", [])) + list(fit.get("held_out", [])):
            if name not in sg.SAMPLE_DIVES:
                raise ConfigError(f"{source}: fit: {name!r} is not a sample dive (allowed "
                                  f"{', '.join(sg.SAMPLE_DIVES)})")


def _write_dives(folder, names):
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        df, meta, _assumed = sg.import_dive(*sg.sample_dive(name))
        paths.append(str(sg.write_dive(df, meta, folder / f"{name}.parquet")))
    return paths


def _config(ctx):
    cfg = load_config(str(ctx.path), allowed_tables=("study", "fit"))
    fit = dict(cfg.tables["fit"])
    fit["logs"] = _write_dives(ctx.out_dir / "dives", fit["logs"])
    fit["held_out"] = _write_dives(ctx.out_dir / "dives", fit["held_out"])
    if ctx.quick:  # the pipeline on the first 400 s: one iteration, one Gauss-Newton step
        fit.update(iterations=1, polish=1, window=[200.0, 400.0])
    return dataclasses.replace(cfg, tables={**cfg.tables, "fit": fit})


def _fmt(v, digits=4):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}g}"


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

    logs = {lg.name: lg.replay.metadata["seaglider"]["log"] for lg in train + held}
    rows = []
    for key, p in summary["params"].items():
        own = ", ".join(f"{n.split('_')[0]} {_fmt(v.get(LOG_KEYS[key]))}" for n, v in logs.items()
                        ) if key in LOG_KEYS else (f"0 (at ${ZERO_OF[key]})" if key in ZERO_OF else
                                                    "none (estimated in the preset)")
        rows.append([key, _fmt(p["start"]), _fmt(p["fitted"]), _fmt(p["sigma"], 2), own])
    if base["model"].get("hd"):
        for key, v in base["model"]["hd"].items():
            rows.append([f"{key} (baseline: steady flight model on the training logs' steady "
                         f"segments, {base['model']['steady_samples']} samples)", "-", _fmt(v), "-",
                         ", ".join(f"{n.split('_')[0]} {_fmt(lv.get(LOG_KEYS[key]))}"
                                   for n, lv in logs.items())])
    tables = [("Fitted parameters (start: the preset; sigma: Gauss-Newton at the optimum, which "
               "assumes independent residuals: optimistic for model error correlated in time) and "
               "the gliders' own log values",
               ["key", "start (preset)", "fitted", "sigma", "the gliders' logs"], rows)]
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
    return {"figures": [(fig, "Seaglider fit: loss, logged vs simulated (fitted and held-out dives)")],
            "tables": tables, "sentences": sentences}
