"""Memory and time of one value-and-grad of the tuning objective vs the forward pass.

Each measurement runs in a fresh subprocess (peak RSS from resource.getrusage is per process):

* ``simulate``: `rollout.simulate` vmapped over the batch (traces at 1 Hz + metrics)
* ``forward``:  the tuning objective (loss rollout, running loss in the carry), no gradient
* ``vg``:       value-and-grad of the same objective (reverse mode, two-level checkpointed scan)
* ``vg_forward``: the same value and gradient in forward mode (`jacfwd`, one tangent per gain)

Peak RSS is the process high-water mark (it includes the XLA compiler); the program's own
memory is XLA's buffer plan (`compiled.memory_analysis()`: temporaries + arguments + outputs).
Times are the best of `--reps` calls after the first (which compiles; medians printed too); wall and process CPU time are both printed
(CPU time is the fairer ratio on a machine shared with other jobs). Default: 64 scenarios (8 speeds x 8 north
currents), the full 600 s baseline manoeuvre at dt = 0.01 (60 000 steps), the segments of
`sim.checkpointed.segment_plan` (`--segment N` sets them), gains K_pz, kappa, omega_mma, smooth model.

    python benchmarks/tune_memory.py                    # the full benchmark (several minutes)
    python benchmarks/tune_memory.py --t-end 60         # quicker
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from gradient_timing import (  # beside this script
    child_runs,
    print_header,
    print_ratios,
    round_label,
    time_calls,
)


def _child(mode: str, t_end: float, batch: int, segment: int, devices: int, reps: int) -> dict:
    import resource

    import jax
    import numpy as np

    import mmauv_jax

    mmauv_jax.configure_jax(cpu_devices=devices if devices > 1 else None)
    from mmauv_jax.config.loading import config_from_dict
    from mmauv_jax.sim.rollout import simulate
    from mmauv_jax.tune import optimise as tune
    from mmauv_jax.tune import spec as tune_spec
    from mmauv_jax.tune.objective import Problem

    n_u = round(batch ** 0.5)
    n_c = batch // n_u
    raw = {"scenario": {"t_end": float(t_end)},
           "tune": {"gains": {"control.K_pz": {"lo": 0.05, "hi": 5.0},
                              "control.kappa": {"lo": 0.0, "hi": 1.0, "init": 0.05},
                              "control.omega_mma": {"lo": 0.1, "hi": 3.0}},
                    "objective": {"ise": 1.0, "overshoot": 1.0, "dp_drag": 0.1, "mma_work": 0.1,
                                  "saturation": 0.1},
                    "segment_steps": segment or "auto",
                    "train": {"control.u_ref": np.linspace(0.6, 2.0, n_u).tolist(),
                              "environment.current_ned": [[c, 0.0, 0.0] for c in
                                                          np.linspace(-0.2, 0.2, n_c)]}}}
    cfg = config_from_dict(raw)
    spec = tune_spec.parse_tune(cfg)
    opts = cfg.options()
    import dataclasses

    opts_s = dataclasses.replace(opts, smooth=True)
    b = tune.scenario_batch(cfg, spec.train)
    w, s = np.ones(5), np.ones(5)
    y = np.array([g.to_unbounded(g.init) for g in spec.gains])
    x = spec.init_vector()
    if mode == "simulate":
        from mmauv_jax.sim.batch import batched_simulate

        fn = batched_simulate(opts_s, devices)
        run = lambda: jax.block_until_ready(fn(b))
    else:
        prob = Problem(opts_s, spec.gains, spec.tie_lookahead, segment or None, devices,
                       "forward" if mode == "vg_forward" else "reverse")
        if mode == "forward":
            run = lambda: prob.evaluate(x, b, w, s)
        else:
            run = lambda: prob.value_and_grad(y, b, w, s)
    buffers_mb = float("nan")
    rss_compiled = float("nan")
    if mode != "simulate":
        # compile ahead of time: the compiler's own peak, and XLA's buffer plan of the program
        import jax.numpy as jnp

        fn, first = (prob._eval, x) if mode == "forward" else (prob._vg, y)
        args = (jnp.asarray(first), b, jnp.asarray(w), jnp.asarray(s))
        ma = fn.lower(*args).compile().memory_analysis()
        if ma is not None:
            buffers_mb = (ma.temp_size_in_bytes + ma.argument_size_in_bytes
                          + ma.output_size_in_bytes) / 2**20
        rss_compiled = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out, t_first, tm = time_calls(run, reps)
    finite = True
    if mode.startswith("vg"):
        finite = bool(np.all(np.isfinite(out[3])))
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    _ = simulate
    return {"mode": mode, "t_end": t_end, "batch": len(spec.train), "segment": segment,
            "devices": devices, "first_s": t_first, **tm,
            "peak_rss_MB": rss_kb / 1024.0, "grad_finite": finite,
            "peak_rss_after_compile_MB": rss_compiled, "xla_buffers_MB": buffers_mb,
            "steps_per_s": len(spec.train) * opts.n_steps / tm["time_s"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=600.0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--segment", type=int, default=0, help="steps per checkpointed segment (0: auto)")
    ap.add_argument("--devices", type=int, default=1)
    ap.add_argument("--modes", nargs="+", default=["simulate", "forward", "vg", "vg_forward"])
    ap.add_argument("--reps", type=int, default=3, help="timed calls after the first (best and median printed)")
    ap.add_argument("--rounds", type=int, default=1, help="fresh processes per mode, the order rotated "
                    "(best and median of the rounds printed)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.t_end, args.batch, args.segment, args.devices, args.reps)))
        return 0
    print_header()

    def show(rnd, r):
        print(f"{round_label(rnd, args.rounds)}{r['mode']:9s} batch {r['batch']:3d}  t_end {r['t_end']:g} s  "
              f"segment {r['segment'] or 'auto'}  "
              f"devices {r['devices']}: {r['time_s']:8.2f} s wall, {r['cpu_s']:8.2f} s CPU "
              f"(first call {r['first_s']:.2f} s), "
              f"peak RSS {r['peak_rss_MB']:7.0f} MB (after compiling: "
              f"{r['peak_rss_after_compile_MB']:.0f} MB; XLA buffers {r['xla_buffers_MB']:.0f} MB), "
              f"{r['steps_per_s'] / 1e6:.3f} M steps/s"
              + ("" if r["grad_finite"] else "  GRADIENT NOT FINITE"), flush=True)

    results = child_runs(__file__, args.modes, ["--t-end", args.t_end, "--batch", args.batch, "--segment",
                                                args.segment, "--devices", args.devices, "--reps", args.reps],
                         args.rounds, dict(os.environ), show)
    if results is None:
        return 1
    print_ratios(results, ("forward", "simulate"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
