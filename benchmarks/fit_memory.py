"""Memory and time of one value-and-grad of the fit's loss over 8 logs of 3 h each, against the
forward replay of the same logs.

Each measurement runs in a fresh subprocess (peak RSS from resource.getrusage is per process):

* ``replay``:     the forward replay of the logs (`rollout.simulate_batch`, the `mmauv simulate`
                  path of a batch of replays: traces at the comparison grid + metrics)
* ``forward``:    the fit's loss (`fit.objective.FitProblem.evaluate`), no gradient
* ``vg``:         value-and-grad of the loss, reverse mode through the checkpointed segments
* ``vg_forward``: the same in forward mode (`jacfwd`, one tangent per parameter)

The logs are synthetic Seaglider replay files (the `seaglider` preset, written to a temporary
folder): 3 h of dive cycles (battery +-1 cm and VBD -+150 cc every 25 min, a battery roll of
+-10 deg every 10 min), logged outputs from a replay of the preset itself. Parameters: hd_a, hd_b,
hd_c, zeta_pitch. Times are the best of `--reps` calls after the first (which compiles; medians printed too); wall and process CPU time.

    python benchmarks/fit_memory.py                       # 8 logs x 3 h at dt = 0.05 s (the largest dt allowed)
    python benchmarks/fit_memory.py --hours 0.5 --logs 4  # quicker
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from gradient_timing import (  # beside this script
    child_runs,
    print_header,
    print_ratios,
    round_label,
    time_calls,
)

PARAMS = {"vehicle.hd_a": (0.001, 0.02), "vehicle.hd_b": (0.001, 0.05),
          "vehicle.hd_c": (1e-6, 1e-4), "vehicle.zeta_pitch": (0.05, 5.0)}


def make_logs(folder: Path, n_logs: int, hours: float, every_s: float = 5.0):
    """Synthetic replay files (see the module docstring)."""
    import numpy as np
    import pandas as pd

    t = np.arange(0.0, hours * 3600.0 + 1e-9, every_s)
    paths = []
    for i in range(n_logs):
        phase = np.floor((t + 300.0 * i) / 1500.0) % 2  # 0: dive, 1: climb
        df = pd.DataFrame({"t": t, "battery_x_cm": np.where(phase == 0, 1.0, -1.0),
                           "vbd_cc": np.where(phase == 0, -150.0, 150.0),
                           "battery_roll_deg": 10.0 * np.sign(np.sin(2 * np.pi * t / 1200.0 + i)),
                           "z": 0.0 * t, "theta_deg": 0.0 * t, "zdot": 0.0 * t})
        paths.append(folder / f"log{i}.parquet")
        df.to_parquet(paths[-1])
    return paths


def _child(mode: str, n_logs: int, hours: float, dt: float, segment: int, reps: int) -> dict:
    import dataclasses
    import resource

    import jax
    import numpy as np

    import mmauv_jax

    mmauv_jax.configure_jax()
    from mmauv_jax.config.loading import config_from_dict
    from mmauv_jax.fit import optimise as fo
    from mmauv_jax.fit.logs import grid_targets, load_logs, window_list
    from mmauv_jax.fit.objective import FitProblem, segment_samples
    from mmauv_jax.fit.spec import parse_fit
    from mmauv_jax.sim.rollout import simulate_batch

    with tempfile.TemporaryDirectory() as tmp:
        paths = make_logs(Path(tmp), n_logs, hours)
        raw = {"vehicle": {"preset": "seaglider"},
               "scenario": {"dt": dt, "reference": "glide"},
               "fit": {"logs": [str(p) for p in paths], "sample_every_s": 5.0,
                       "segment_steps": segment, "gradient": "forward" if mode == "vg_forward"
                       else "reverse",
                       "params": {k: {"lo": lo, "hi": hi} for k, (lo, hi) in PARAMS.items()},
                       "channels": {"pitch_deg": 1.0, "zdot": 1e4}}}
        cfg = config_from_dict(raw)
        spec = parse_fit(cfg)
        train, _ = load_logs(cfg, spec)
    grid = grid_targets(train, spec.sample_every_s, dt, window_list(spec, train))
    opts = fo.fit_options(cfg, spec, train, grid.n_samples)
    seg = segment_samples(grid.n_samples, grid.steps_per_sample, spec.segment_steps)
    batch = fo.LogBatch(cfg, train, grid, opts)
    w_norm = spec.channel_weights() / np.maximum(grid.counts(), 1.0)
    x = np.tile(spec.start_vector(), (n_logs, 1))
    y = np.tile([g.to_unbounded(g.init) for g in spec.gains], (n_logs, 1))
    if mode == "replay":
        sim = jax.jit(lambda p: simulate_batch(p, opts))
        run = lambda: jax.block_until_ready(sim(batch.params))  # noqa: E731
    else:
        prob = FitProblem(opts, spec.gains, grid.steps_per_sample, grid.n_samples, seg,
                          "forward" if mode == "vg_forward" else "reverse")
        if mode == "forward":
            run = lambda: prob.evaluate(x, batch.params, grid.target, grid.mask, w_norm)  # noqa: E731
        else:
            run = lambda: prob.value_and_grad(y, batch.params, grid.target, grid.mask, w_norm)  # noqa: E731
    out, t_first, tm = time_calls(run, reps)
    finite = bool(np.all(np.isfinite(out[3]))) if mode.startswith("vg") else True
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    _ = dataclasses
    return {"mode": mode, "logs": n_logs, "hours": hours, "dt": dt, "steps": opts.n_steps,
            "segment_samples": seg, "first_s": t_first, **tm,
            "peak_rss_MB": rss_kb / 1024.0, "grad_finite": finite}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--hours", type=float, default=3.0)
    ap.add_argument("--dt", type=float, default=0.05)
    ap.add_argument("--segment", type=int, default=0, help="steps per segment (0: ~sqrt(steps))")
    ap.add_argument("--modes", nargs="+", default=["replay", "forward", "vg", "vg_forward"])
    ap.add_argument("--reps", type=int, default=3, help="timed calls after the first (best and median printed)")
    ap.add_argument("--rounds", type=int, default=1, help="fresh processes per mode, the order rotated "
                    "(best and median of the rounds printed)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.logs, args.hours, args.dt, args.segment, args.reps)))
        return 0
    print_header()

    def show(rnd, r):
        print(f"{round_label(rnd, args.rounds)}{r['mode']:10s} {r['logs']} logs x {r['hours']:g} h, dt {r['dt']:g} s "
              f"({r['steps']} steps, segments of {r['segment_samples']} samples): {r['time_s']:8.2f} s wall, "
              f"{r['cpu_s']:8.2f} s CPU (first call {r['first_s']:.1f} s), peak RSS "
              f"{r['peak_rss_MB']:7.0f} MB" + ("" if r["grad_finite"] else "  GRADIENT NOT FINITE"),
              flush=True)

    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1]) + os.pathsep + env.get("PYTHONPATH", "")
    results = child_runs(__file__, args.modes, ["--logs", args.logs, "--hours", args.hours, "--dt", args.dt,
                                                "--segment", args.segment, "--reps", args.reps],
                         args.rounds, env, show)
    if results is None:
        return 1
    print_ratios(results, ("replay", "forward"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
