"""Cost per step of the rudder, heading loop and manoeuvres against the thesis configuration.

    python benchmarks/rudder_cost.py [--batch 1024] [--t-end 60] [--rounds 4] [--devices 1]

B copies of the baseline (level: z_step = 0 so every variant does the same depth work), each
variant compiled ahead of time by `batched_simulate`, then timed in interleaved rounds (off, on,
off, on, ...: drift of the machine's load hits every variant alike). Prints M sim-steps/s per
variant and round, the medians and each variant's time per step relative to the rudderless one.
"""
from __future__ import annotations

import argparse
import time

import mmauv_jax as mm

mm.configure_jax()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from mmauv_jax.config.options import default_options  # noqa: E402
from mmauv_jax.config.params import default_params, replace  # noqa: E402
from mmauv_jax.sim.batch import batched_simulate  # noqa: E402

VARIANTS = {
    "rudder off (thesis)": {},
    "rudder, heading none": {"rudder": True},
    "rudder + pid": {"rudder": True, "heading_law": "pid"},
    "rudder + ilos": {"rudder": True, "heading_law": "ilos"},
    "turning_circle": {"rudder": True, "reference": "turning_circle"},
    "rudder + pid + servo": {"rudder": True, "heading_law": "pid", "rudder_servo": True},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--t-end", type=float, default=60.0)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--devices", type=int, default=1)
    a = ap.parse_args(argv)
    p = replace(default_params(), **{"scenario.z_step": 0.0, "scenario.t_manoeuvre": 10.0,
                                     "vehicle.rudder_time_constant": 0.5})
    pb = jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (a.batch,) + x.shape), p)
    runs = {}
    for name, o in VARIANTS.items():
        opts = default_options(t_end=a.t_end, **o)
        fn = batched_simulate(opts, a.devices)
        compiled = fn.compile(pb)
        runs[name] = (lambda fn=fn, c=compiled: jax.block_until_ready(fn(pb, call=c)), opts.n_steps)
        runs[name][0]()  # warm-up
    rates = {name: [] for name in runs}
    for r in range(a.rounds):
        for name, (run, n) in runs.items():
            t0 = time.perf_counter()
            run()
            rates[name].append(a.batch * n / (time.perf_counter() - t0) / 1e6)
    base = float(np.median(rates["rudder off (thesis)"]))
    print(f"batch {a.batch}, t_end {a.t_end:g} s, {a.devices} device(s), {a.rounds} interleaved rounds")
    print("| variant | M sim-steps/s per round | median | time per step vs rudder off |")
    print("|---|---|---|---|")
    for name, rs in rates.items():
        med = float(np.median(rs))
        print(f"| {name} | {' '.join(f'{x:.2f}' for x in rs)} | {med:.2f} | {base / med:.3f} |")


if __name__ == "__main__":
    main()
