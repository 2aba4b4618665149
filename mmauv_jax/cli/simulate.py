"""`mmauv simulate`: one run, written as trace.parquet, summary.json and simulate.png."""
from __future__ import annotations

import sys
from pathlib import Path


def run_title(cfg, overrides=()) -> str:
    """The figure title of one run: actuation, depth law, u_ref and the --set overrides."""
    o = cfg.options()
    title = (f"{o.actuation} actuation, depth law {o.depth_law}, u_ref = "
             f"{cfg.resolved()['control.u_ref']:g} m/s")
    if cfg.source:
        title += f"  [{Path(cfg.source.split(' + ')[-1]).name}" + (
            " + ...]" if " + " in cfg.source else "]")
    if overrides:
        title += "\n--set " + ", ".join(overrides)
    return title


def cmd_simulate(args) -> int:
    import time

    from mmauv_jax.config.loading import load_config
    from mmauv_jax.output import io, plotting
    from mmauv_jax.sim.single import run_single

    cfg = load_config(args.config, args.overrides)
    o = cfg.options()
    unused = [f"[{t}]" for t in ("sweep", "tune", "design") if t in cfg.tables]
    if unused:  # a study config is fine here, but say that only its base run is simulated
        print(f"simulate: note: {' and '.join(unused)} not used: this is one run of the config's "
              f"base values (mmauv {unused[0][1:-1]} runs the table)",
              file=sys.stderr)
    if getattr(args, "check", False):
        cfg.params()
        print(f"simulate: config OK ({o.t_end:g} s, {o.n_steps} steps, {o.actuation} actuation); "
              "nothing written (--check)")
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    trace, metrics = run_single(cfg)
    wall = time.perf_counter() - t0
    io.write_parquet(trace, out / "trace.parquet", {"config": cfg.to_toml_dict(), **io.versions()})
    io.write_json({"metrics": metrics, "config": cfg.to_toml_dict(), "versions": io.versions(),
                   "wall_s": wall}, out / "summary.json")
    title = run_title(cfg, args.overrides)
    flags = []
    if metrics["diverged"]:
        flags.append(f"DIVERGED at t = {metrics['t_diverged']:.2f} s (a state left the "
                     "scenario.max_speed / max_pitch_deg / max_rate bounds; the trace is frozen after)")
    if metrics.get("lost_depth"):
        flags.append(f"LOST DEPTH at t = {metrics['t_lost_depth']:.2f} s: max |e_z| = "
                     f"{metrics['max_abs_e_z']:.1f} m > "
                     f"scenario.max_depth_error = {cfg.resolved()['scenario.max_depth_error']:g} m")
    plotting.time_series_panels({"run": trace}, out / "simulate.png", title=title,
                                t_diverged=metrics["t_diverged"] if metrics["diverged"] else None,
                                t_lost_depth=metrics.get("t_lost_depth"))
    print(f"simulated {o.t_end:g} s ({o.n_steps} steps, {o.integrator}) in {wall:.2f} s: "
          + ("; ".join(flags) if flags else "ok"))
    print(f"max |e_z| = {metrics['max_abs_e_z']:.3f} m, rms e_z = {metrics['rms_e_z']:.3f} m, "
          f"max |theta| = {metrics['max_abs_theta_deg']:.1f} deg, mean thrust = "
          f"{metrics['mean_thrust']:.2f} N")
    print(f"simulate: wrote {len(trace)} trace rows and {len(metrics)} metrics to {out}/ "
          "(trace.parquet, summary.json, simulate.png)")
    return 0
