"""Shared by the gradient-cost benchmarks (tune_memory, fit_memory, design_memory): a compiled
call timed `reps` times after a first call (which compiles), and the value-and-grad / forward
ratios they print (of the best calls, then of the medians)."""
from __future__ import annotations

import statistics
import time


def time_calls(run, reps: int = 3):
    """Calls run() 1 + reps times: (the last output, the first call's wall s (compile included),
    timings) with timings = {"time_s", "cpu_s": the best of the reps' wall and CPU s;
    "time_med_s", "cpu_med_s": their medians}."""
    t0 = time.perf_counter()
    out = run()
    t_first = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(max(1, int(reps))):
        t0, c0 = time.perf_counter(), time.process_time()
        out = run()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return out, t_first, {"time_s": min(walls), "cpu_s": min(cpus),
                          "time_med_s": statistics.median(walls), "cpu_med_s": statistics.median(cpus)}


def print_ratios(results: dict, refs, grads=("vg", "vg_forward")) -> None:
    """`GRAD / REF: wall X, CPU Y` (best calls) and `GRAD / REF, medians: wall X, CPU Y` for each
    gradient mode and reference mode both measured (results[mode] as `time_calls`' timings)."""
    for vg in grads:
        for ref in refs:
            if vg in results and ref in results:
                g, r = results[vg], results[ref]
                print(f"{vg} / {ref}: wall {g['time_s'] / r['time_s']:.2f}, "
                      f"CPU {g['cpu_s'] / r['cpu_s']:.2f}")
                if "cpu_med_s" in g and "cpu_med_s" in r:
                    print(f"{vg} / {ref}, medians: wall {g['time_med_s'] / r['time_med_s']:.2f}, "
                          f"CPU {g['cpu_med_s'] / r['cpu_med_s']:.2f}")
