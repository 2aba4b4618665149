"""`mmauv simulate`: one run, written as trace.parquet, summary.json and simulate.png."""
from __future__ import annotations

from pathlib import Path


def cmd_simulate(args) -> int:
    import time

    from mmauv_jax.config.loading import load_config
    from mmauv_jax.output import io, plotting
    from mmauv_jax.sim.single import run_single

    cfg = load_config(args.config, args.overrides)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    trace, metrics = run_single(cfg)
    wall = time.perf_counter() - t0
    io.write_parquet(trace, out / "trace.parquet", {"config": cfg.to_toml_dict(), **io.versions()})
    io.write_json({"metrics": metrics, "config": cfg.to_toml_dict(), "versions": io.versions(),
                   "wall_s": wall}, out / "summary.json")
    o = cfg.options()
    title = (f"{o.actuation} actuation, depth law {o.depth_law}, u_ref = "
             f"{cfg.resolved()['control.u_ref']:g} m/s")
    plotting.time_series_panels({"run": trace}, out / "simulate.png", title=title)
    flag = (f"DIVERGED at t = {metrics['t_diverged']:.2f} s" if metrics["diverged"] else "ok")
    print(f"simulated {o.t_end:g} s ({o.n_steps} steps, {o.integrator}) in {wall:.2f} s: {flag}")
    print(f"max |e_z| = {metrics['max_abs_e_z']:.3f} m, rms e_z = {metrics['rms_e_z']:.3f} m, "
          f"max |theta| = {metrics['max_abs_theta_deg']:.1f} deg, mean thrust = "
          f"{metrics['mean_thrust']:.2f} N")
    print(f"wrote {out / 'trace.parquet'}, {out / 'summary.json'}, {out / 'simulate.png'}")
    return 0
