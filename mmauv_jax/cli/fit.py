"""`mmauv fit CONFIG.toml --out DIR`: identify a vehicle's parameters from replay logs.

Writes
* DIR/fitted.toml: only the fitted keys (by table), so it drops into any config as a second file;
* DIR/history.parquet: one row per iteration and start: loss, per-channel mse, every parameter,
  gradient norm, dropped rows, wall time;
* DIR/summary.json: params[KEY] = {start, fitted, sigma, lo, hi, config}; held_out[LOG] (LOG the
  file's stem) = {before, after, baseline}, each with rms_pitch_deg, rms_depth_m, rms_zdot (and
  rms_roll_deg, rms_heading_deg); train[LOG] likewise; correlations; the residual sigmas;
* DIR/fit.png: loss history; logged vs simulated per channel for a few logs, fitted and held out.
An existing, non-empty DIR is refused (exit 2) unless --force.
"""
from __future__ import annotations

import math
import time

import numpy as np

from mmauv_jax.config.loading import load_config

RMS_NAMES = {"pitch_deg": "rms_pitch_deg", "depth_m": "rms_depth_m", "zdot": "rms_zdot",
             "roll_deg": "rms_roll_deg", "heading_deg": "rms_heading_deg"}


def _rms_dict(d: dict) -> dict:
    return {RMS_NAMES[c]: (None if not math.isfinite(v) else v) for c, v in d.items()}


def fitted_toml_dict(keys, values) -> dict:
    """{table: {name: value}} of fitted keys; a component "KEY[i]" is not a config key: the whole
    vec3 is written only by `fitted_files` (which knows the other components)."""
    out: dict = {}
    for k, v in zip(keys, values):
        section, name = k.split(".", 1)
        out.setdefault(section, {})[name] = float(v)
    return out


def fitted_files(result, base_values: dict) -> dict:
    """{file name: {table: {name: value}}}: fitted.toml (the shared keys, and the grouped ones of a
    fit with one group) and one fitted-GROUP.toml per vehicle of the per-glider keys (the shared
    keys and that vehicle's). Per-log values are not written (a dive's own offset does not carry
    to another dive). `base_values`: the config's resolved values (the other vec3 components)."""
    lay = result.layout
    spec = result.spec

    def table(pairs):
        vecs: dict = {}
        flat = {}
        for key, v in pairs:
            from mmauv_jax.fit.spec import component_of

            base, comp = component_of(key)
            if comp is None:
                flat[key] = float(v)
            else:
                vec = list(vecs.get(base, [float(c) for c in base_values[base]]))
                vec[comp] = float(v)
                vecs[base] = vec
        out: dict = {}
        for k, v in list(flat.items()) + list(vecs.items()):
            section, name = k.split(".", 1)
            out.setdefault(section, {})[name] = v
        return out

    shared, grouped = [], {}
    for f in range(lay.n_free):
        p = spec.params[lay.param[f]]
        if lay.group[f] is None:
            shared.append((p.key, result.fitted[f]))
        elif p.per == "glider":
            grouped.setdefault(lay.group[f], []).append((p.key, result.fitted[f]))
    files = {"fitted.toml": shared + (next(iter(grouped.values())) if len(grouped) == 1 else [])}
    if len(grouped) > 1:
        for name, pairs in grouped.items():
            files[f"fitted-{name}.toml"] = shared + pairs
    return {name: table(pairs) for name, pairs in files.items()}


def _param_entry(result, f: int) -> dict:
    return {"start": float(result.start[f]), "fitted": float(result.fitted[f]),
            "sigma": float(result.sigma[f])}


def summary_dict(result, baseline=None) -> dict:
    """summary.json's content (module docstring). A grouped key (per = "glider" / "log") has
    `groups` {GROUP: {start, fitted, sigma}}; its start / fitted are the groups' means and its
    sigma the standard error of that mean (from the covariance of the groups' values)."""
    spec = result.spec
    lay = result.layout
    s = {"params": {}, "held_out": {}, "train": {},
         "loss": {"before": result.loss_before, "after": result.loss_after},
         "best_start": result.best_start, "starts": spec.starts, "iterations": spec.iterations,
         "channels": dict(spec.channels), "sample_every_s": spec.sample_every_s,
         "residual_sigma": result.residual_sigma, "gradient": spec.gradient,
         "compile_s": result.compile_s, "search_wall_s": result.search_wall_s}
    for i, p in enumerate(spec.params):
        g = p.bounds
        slots = lay.slots_of(i)
        entry = {"lo": g.lo, "hi": g.hi, "config": g.config_value, "transform": g.transform,
                 "prior": p.prior if p.weight > 0 else None, "weight": p.weight, "per": p.per}
        if len(slots) == 1 and lay.group[slots[0]] is None:
            entry.update(_param_entry(result, slots[0]))
        else:
            cov = result.correlation[np.ix_(slots, slots)] * np.outer(result.sigma[slots],
                                                                      result.sigma[slots])
            entry.update(start=float(np.mean(result.start[slots])),
                         fitted=float(np.mean(result.fitted[slots])),
                         sigma=float(np.sqrt(max(np.nansum(cov), 0.0))) / len(slots),
                         groups={lay.group[f]: _param_entry(result, f) for f in slots})
        s["params"][p.key] = entry
    s["correlations"] = {a: {b: (float(result.correlation[i, j])
                                 if math.isfinite(result.correlation[i, j]) else None)
                             for j, b in enumerate(result.keys)} for i, a in enumerate(result.keys)}
    for part in ("train", "held_out"):
        d = getattr(result, part)
        for k, name in enumerate(d["logs"]):
            entry = {"before": _rms_dict(d["before"].rms[k]), "after": _rms_dict(d["after"].rms[k]),
                     "diverged_after": bool(d["after"].diverged[k])}
            if baseline is not None:
                entry["baseline"] = baseline.get(part, {}).get(name)
            s[part][name] = entry
    if baseline is not None:
        s["baseline_model"] = baseline.get("model")
    from mmauv_jax.fit.phases import phase_errors

    s["phases"] = {part: phase_errors(result, part, baseline) for part in ("held_out", "train")}
    s["phases"]["held_out_by_log"] = {name: phase_errors(result, "held_out", baseline, {name})
                                      for name in result.held_out["logs"]}
    return s


FIT_FILES = ("fitted.toml", "history.parquet", "summary.json", "fit.png", "fitted-*.toml")


def cmd_fit(args) -> int:
    from mmauv_jax.cli.effects import warn_idle_keys
    from mmauv_jax.cli.outdir import prepare_out_dir
    from mmauv_jax.fit.logs import load_logs
    from mmauv_jax.fit.spec import parse_fit
    from mmauv_jax.output import io

    cfg = load_config(args.config, args.overrides)
    spec = parse_fit(cfg)
    warn_idle_keys("fit", cfg, args)
    out = prepare_out_dir(args.out, args.force, command="fit", owned=FIT_FILES, create=not args.check)
    train, held = load_logs(cfg, spec)
    from mmauv_jax.fit.groups import build_layout

    build_layout(spec, train, held)  # a per-glider key's groups and starts: checked before compute
    if args.check:
        print(f"fit: config OK: {', '.join(spec.keys)} on {len(train)} log(s), {len(held)} held "
              "out; nothing written (--check)")
        return 0
    from mmauv_jax.fit.baseline import run_baseline
    from mmauv_jax.fit.figure import write_figure
    from mmauv_jax.fit.optimise import run_fit

    print(f"fitting {', '.join(spec.keys)} on {len(train)} log(s) ({len(held)} held out): "
          f"{spec.iterations} iterations x {spec.starts} start(s), gradient {spec.gradient}")
    t0 = time.perf_counter()
    result = run_fit(cfg, spec, train, held)
    baseline = run_baseline(cfg, train, held, spec, {"train": result.train["grid"],
                                                  "held_out": result.held_out["grid"]})
    wall = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    summary = summary_dict(result, baseline)
    summary.update({"wall_s": wall, "logs": [str(p) for p in spec.logs],
                    "held_out_files": [str(p) for p in spec.held_out],
                    "config": cfg.to_toml_dict(), "versions": io.versions()})
    meta = {"config": cfg.to_toml_dict(), **io.versions()}
    io.write_parquet(result.history, out / "history.parquet", meta)
    header = (f"# written by `mmauv fit` from {' '.join(args.config)}: only the fitted keys; use it "
              "after any config, e.g.\n#   mmauv simulate dive.toml " + str(out / "fitted.toml") + "\n")
    for name, body in fitted_files(result, cfg.resolved()).items():
        io.atomic_write_bytes(out / name, (header.replace("fitted.toml", name) + io.dumps_toml(
            body)).encode())
    io.write_json(summary, out / "summary.json")
    write_figure(result, out / "fit.png")

    for i, k in enumerate(result.keys):
        print(f"  {k:24s} {result.start[i]:11.5g} -> {result.fitted[i]:11.5g} +- "
              f"{result.sigma[i]:.3g}")
    for name, e in summary["held_out"].items():
        row = ", ".join(f"{m} {e['before'][m]:.4g} -> {e['after'][m]:.4g}"
                        for m in ("rms_pitch_deg", "rms_depth_m", "rms_zdot")
                        if e["before"].get(m) is not None)
        print(f"  held out {name}: {row}")
    print(f"fit: wrote fitted.toml, history.parquet ({len(result.history)} rows), summary.json, "
          f"fit.png to {out}/ in {wall:.1f} s")
    return 0

