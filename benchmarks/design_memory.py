"""Memory and time of one value-and-grad of the design objective over the scenario set against
its forward pass (reverse mode, the many-parameter case).

Each mode runs in a fresh subprocess (peak RSS is per process):

* ``forward``: the design loss (`design.objective.DesignProblem.evaluate`), no gradient;
* ``vg``:      its value and gradient w.r.t. every design parameter, reverse mode through the
               checkpointed two-level scan (`DesignProblem.value_and_grad`).

The problem is `sweeps/design_thesis.toml` (5 hardware keys + 2 gains = 7 parameters, 4 mission
+ 2 stuck-plane runs) with `--points` design points (cost weights x restarts, default 8: 48 runs
per call) and the horizon of `--t-end`. Times are the best of `--reps` calls after the first (medians printed too; process CPU time is the fair
ratio on a shared machine); memory is the process high-water mark and XLA's buffer plan.

    python benchmarks/design_memory.py                 # 150 s horizon (15,000 steps)
    python benchmarks/design_memory.py --t-end 60      # quicker
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from gradient_timing import (  # beside this script
    child_runs,
    print_header,
    print_ratios,
    round_label,
    time_calls,
)

CONFIG = Path(__file__).resolve().parent.parent / "sweeps" / "design_thesis.toml"


def _child(mode: str, t_end: float, points: int, segment: int, reps: int) -> dict:
    import dataclasses
    import resource

    import jax
    import jax.numpy as jnp
    import numpy as np

    import mmauv_jax

    mmauv_jax.configure_jax()
    from mmauv_jax.config.loading import load_config
    from mmauv_jax.design.front import Designer, tile
    from mmauv_jax.design.spec import parse_design

    cfg = load_config(str(CONFIG), [f"scenario.t_end={t_end}", f"scenario.t_rise={0.6 * t_end}",
                                    f"design.constraints.failsafe.from_s={0.3 * t_end}"]
                      + ([f"design.segment_steps={segment}"] if segment > 0 else []))
    spec = dataclasses.replace(parse_design(cfg), cost_weights=(1.0,) * points, restarts=1,
                               gradient="reverse")  # the many-parameter case (the study: "auto")
    d = Designer(cfg, spec)
    prob = d.tuning
    P, S = points, d.train.n
    params, is_fs, coef = tile(d.train, P)
    y = np.repeat(d.to_coords(spec.init_vector()), P * S, axis=0)  # the study's coordinates
    x = np.repeat(spec.init_vector()[None], P * S, axis=0)
    w = np.ones(P * S)
    if mode == "forward":
        fn, first = prob._eval, (x,)
    else:
        fn, first = prob._vg, d.coords.values_and_slopes(y)
    args = (*(jnp.asarray(a) for a in first), params, jnp.asarray(is_fs), jnp.asarray(coef),
            jnp.asarray(w), jnp.asarray(d.term_w), jnp.asarray(d.scales))
    buffers_mb = float("nan")
    ma = fn.lower(*args).compile().memory_analysis()
    if ma is not None:
        buffers_mb = (ma.temp_size_in_bytes + ma.argument_size_in_bytes + ma.output_size_in_bytes) / 2**20
    run = lambda: jax.block_until_ready(fn(*args))
    out, t_first, tm = time_calls(run, reps)
    finite = bool(np.all(np.isfinite(np.asarray(out[-1])))) if mode == "vg" else True
    return {"mode": mode, "t_end": t_end, "runs": P * S, "params": len(spec.params),
            "segment": segment or "auto", "first_s": t_first, **tm,
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "xla_buffers_MB": buffers_mb, "grad_finite": finite}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=150.0)
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--segment", type=int, default=0, help="steps per segment (0: auto)")
    ap.add_argument("--modes", nargs="+", default=["forward", "vg"])
    ap.add_argument("--reps", type=int, default=5, help="timed calls after the first (best and median printed)")
    ap.add_argument("--rounds", type=int, default=1, help="fresh processes per mode, the order rotated "
                    "(best and median of the rounds printed)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.t_end, args.points, args.segment, args.reps)))
        return 0
    print_header()

    def show(rnd, r):
        print(f"{round_label(rnd, args.rounds)}{r['mode']:8s} {r['runs']} runs x {r['t_end']:g} s, {r['params']} "
              f"parameters, segment {r['segment']}: {r['time_s']:.2f} s wall, {r['cpu_s']:.2f} s CPU (first "
              f"call {r['first_s']:.1f} s), peak RSS {r['peak_rss_MB']:.0f} MB, XLA buffers "
              f"{r['xla_buffers_MB']:.0f} MB" + ("" if r["grad_finite"] else "  GRADIENT NOT FINITE"),
              flush=True)

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(CONFIG.parent.parent)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    res = child_runs(__file__, args.modes, ["--t-end", args.t_end, "--points", args.points, "--segment",
                                            args.segment, "--reps", args.reps], args.rounds, env, show)
    if res is None:
        return 1
    if "vg" in res and "forward" in res:
        f, v = res["forward"], res["vg"]
        print_ratios(res, ("forward",), grads=("vg",))
        print(f"XLA buffers vg / forward: {v['xla_buffers_MB'] / f['xla_buffers_MB']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
