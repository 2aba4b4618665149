"""Batched and sweep2 rates of the thesis configuration on ONE device, for A/B runs on a busy machine.

    taskset -c 1 chrt -f 10 python benchmarks/pinned_rates.py [REPS]   # from the tree's root

Prints one line: M sim-steps/s per CPU-second and per wall-second (median of REPS, default 3)
of 4096 runs x 60 s, float64 and float32, in the "batched" layout (every leaf a (B,) array) and
the "sweep2" layout (`throughput.py`'s rows of the same names, on one device). Pinned to one
core at a real-time priority (Linux, root), the run keeps its core while other work shares the
machine, so wall and CPU rates agree; compare trees by running them in turn, several rounds
(benchmarks/RESULTS.md, "The round-2 regression fixed").
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import mmauv_jax as mm  # noqa: E402

mm.configure_jax(cpu_devices=2)

import throughput as tp  # noqa: E402

from mmauv_jax.sim.batch import varying_leaves  # noqa: E402


def main(reps: int = 3, batch: int = 4096) -> str:
    out = [f"[{tp.machine()}; commit {tp.commit()}]"]
    for dt in ("float64", "float32"):
        o = mm.default_options(t_end=60.0, dtype=dt)
        p = mm.default_params(o.jnp_dtype)
        for kind in ("batched", "sweep2"):
            pb = tp.batch_of(p, batch) if kind == "batched" else tp.sweep_params(p, batch)
            run, _, c_s = tp.compile_batched(o, 1, pb, varying=None if kind == "batched" else varying_leaves(pb))
            wall = tp.median_time(run, reps)
            steps = batch * o.n_steps
            out.append(f"{kind}/{dt} cpu {steps / float(np.median(tp.CPU_TIMES)) / 1e6:7.3f} "
                       f"wall {steps / wall / 1e6:7.3f} compile {c_s or 0.0:.2f}")
    return " ; ".join(out)


if __name__ == "__main__":
    print(main(int(sys.argv[1]) if len(sys.argv) > 1 else 3))
