"""`mmauv simulate`: one run, written as trace.parquet, summary.json and simulate.png."""
from __future__ import annotations

import sys
import textwrap
from pathlib import Path

SIMULATE_FILES = ("trace.parquet", "summary.json", "simulate.png", "replay.png")


def run_title(cfg, overrides=()) -> str:
    """The figure title of one run: actuation, depth law, u_ref and the --set overrides."""
    o, values = cfg.options(), cfg.resolved()
    speed = (f"rpm = {values['control.rpm']:g}" if str(values["vehicle.preset"]).startswith("remus100")
             else f"u_ref = {values['control.u_ref']:g} m/s")  # a REMUS's speed is its propeller's
    title = f"{o.actuation} actuation, depth law {o.depth_law}, {speed}"
    if values["vehicle.preset"] == "seaglider":  # no thruster, no depth law: its own actuators
        title = f"Seaglider, reference {o.reference.value}"
        if o.reference.value == "glide":
            title += (f": dive to {values['scenario.glide_depth']:g} m, heading "
                      f"{values['scenario.heading_cmd_deg']:g} deg")
    elif o.heading_law.value != "none" or o.reference.value != "depth_steps":
        title += f", heading law {o.heading_law.value}, reference {o.reference.value}"
    if cfg.source:
        title += f"  [{Path(cfg.source.split(' + ')[-1]).name}" + (
            " + ...]" if " + " in cfg.source else "]")
    if overrides:  # wrapped: a long list of overrides would run off the figure
        title += "\n" + "\n".join(textwrap.wrap("--set " + ", ".join(overrides), 120))
    return title


def cmd_simulate(args) -> int:
    import time

    from mmauv_jax.cli.effects import warn_idle_keys
    from mmauv_jax.config.loading import load_config
    from mmauv_jax.output import io, plotting
    from mmauv_jax.sim.single import run_single

    cfg = load_config(args.config, args.overrides)
    o = cfg.options()
    warn_idle_keys("simulate", cfg, args)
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
    from mmauv_jax.cli.outdir import prepare_out_dir

    out = prepare_out_dir(args.out, getattr(args, "force", False), command="simulate",
                          owned=SIMULATE_FILES)
    t0 = time.perf_counter()
    trace, metrics = run_single(cfg)
    wall = time.perf_counter() - t0
    title = run_title(cfg, args.overrides)
    flags = []
    if metrics["diverged"]:
        flags.append(f"DIVERGED at t = {metrics['t_diverged']:.2f} s (a state left the "
                     "scenario.max_speed / max_pitch_deg / max_rate bounds; the trace is frozen after)")
    if metrics.get("lost_depth"):
        flags.append(f"LOST DEPTH at t = {metrics['t_lost_depth']:.2f} s: max |e_z| = "
                     f"{metrics['max_abs_e_z']:.1f} m > "
                     f"scenario.max_depth_error = {cfg.resolved()['scenario.max_depth_error']:g} m")
    values = cfg.resolved()
    waypoints = values["scenario.waypoints"] if o.heading_law.value in ("los", "ilos") else None
    replay_note = ""
    if o.reference == "replay":  # logged vs simulated: errors as metrics, replay.png
        replay_note = _replay_outputs(cfg, o, trace, metrics, out, title)
    plotting.time_series_panels({"run": trace}, out / "simulate.png", title=title,
                                panels=plotting.simulate_panels(values),
                                t_diverged=metrics["t_diverged"] if metrics["diverged"] else None,
                                t_lost_depth=metrics.get("t_lost_depth"), waypoints=waypoints)
    io.write_parquet(trace, out / "trace.parquet", {"config": cfg.to_toml_dict(), **io.versions()})
    io.write_json({"metrics": metrics, "config": cfg.to_toml_dict(), "versions": io.versions(),
                   "wall_s": wall}, out / "summary.json")
    print(f"simulated {o.t_end:g} s ({o.n_steps} steps, {o.integrator}) in {wall:.2f} s: "
          + ("; ".join(flags) if flags else "ok"))
    print(f"max |e_z| = {metrics['max_abs_e_z']:.3f} m, rms e_z = {metrics['rms_e_z']:.3f} m, "
          f"max |theta| = {metrics['max_abs_theta_deg']:.1f} deg, mean thrust = "
          f"{metrics['mean_thrust']:.2f} N")
    if replay_note:
        print(replay_note)
    print(f"simulate: wrote {len(trace)} trace rows and {len(metrics)} metrics to {out}/ "
          "(trace.parquet, summary.json, simulate.png" + (", replay.png)" if replay_note else ")"))
    return 0


def _replay_outputs(cfg, o, trace, metrics, out, title) -> str:
    """A replay's replay.png (logged vs simulated); returns the line of its errors to print."""
    import numpy as np
    import pandas as pd

    from mmauv_jax.config import replay
    from mmauv_jax.output import plotting
    from mmauv_jax.sim.replay import REPLAY_METRICS

    log = replay.replay_log(cfg.replay_file(), o)  # run_single added the errors to `metrics`
    logged = pd.DataFrame({"t": trace["t"], **{c: getattr(log, c) for c in replay.LOGGED_COLUMNS}})
    logged = logged[np.asarray(log.valid) > 0]
    plotting.time_series_panels({"logged": logged, "simulated": trace}, out / "replay.png",
                                title=title + "\nreplay: logged vs simulated",
                                panels=plotting.REPLAY_PANELS)
    return "replay errors (rms, simulated - logged): " + ", ".join(
        f"{k} = {metrics[k]:.4g}" for k in REPLAY_METRICS)
