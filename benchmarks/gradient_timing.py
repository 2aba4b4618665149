"""Shared by the gradient-cost benchmarks (tune_memory, fit_memory, design_memory): a compiled
call timed twice (the first compiles) and the value-and-grad / forward ratios they print."""
from __future__ import annotations

import time


def time_two_calls(run):
    """Calls run() twice: (the second call's output, the first call's wall s (compile included),
    the second call's wall s and CPU s)."""
    t0 = time.perf_counter()
    run()
    t_first = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    out = run()
    return out, t_first, time.perf_counter() - t0, time.process_time() - c0


def print_ratios(results: dict, refs, grads=("vg", "vg_forward")) -> None:
    """`GRAD / REF: wall X, CPU Y` for each gradient mode and reference mode both measured
    (results[mode] holds time_s and cpu_s)."""
    for vg in grads:
        for ref in refs:
            if vg in results and ref in results:
                print(f"{vg} / {ref}: wall {results[vg]['time_s'] / results[ref]['time_s']:.2f}, "
                      f"CPU {results[vg]['cpu_s'] / results[ref]['cpu_s']:.2f}")
