"""Shared by the gradient-cost benchmarks (tune_memory, fit_memory, design_memory): a compiled
call timed `reps` times after a first call (which compiles), each mode in a fresh process for
`--rounds` rounds with the modes' order rotated, and the value-and-grad / forward ratios they
print (of the best calls, then of the medians)."""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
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
    gradient mode and reference mode both measured (results[mode] as `time_calls`' or `pooled`'s
    timings: with several rounds, the medians are those of the rounds' best calls)."""
    for vg in grads:
        for ref in refs:
            if vg in results and ref in results:
                g, r = results[vg], results[ref]
                print(f"{vg} / {ref}: wall {g['time_s'] / r['time_s']:.2f}, "
                      f"CPU {g['cpu_s'] / r['cpu_s']:.2f}")
                if "cpu_med_s" in g and "cpu_med_s" in r:
                    print(f"{vg} / {ref}, medians: wall {g['time_med_s'] / r['time_med_s']:.2f}, "
                          f"CPU {g['cpu_med_s'] / r['cpu_med_s']:.2f}")


def child_runs(script: str, modes, child_args, rounds: int = 1, env=None, show=None):
    """Runs `python script --child MODE *child_args` once per mode and round, each in a fresh
    process (a fresh compilation: two compilations of the same program differ by up to ~10 % in
    speed, so one process per mode cannot resolve less), the modes' order rotated each round so
    that no mode always follows another. `show(round, result)` prints each child's result (its
    last stdout line, JSON). Returns {mode: `pooled` results}, or None when a child failed (its
    stderr printed)."""
    runs = {m: [] for m in modes}
    for rnd in range(max(1, int(rounds))):
        k = rnd % len(modes)
        for mode in list(modes[k:]) + list(modes[:k]):
            cmd = [sys.executable, script, "--child", mode, *map(str, child_args)]
            p = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env)
            if p.returncode:
                print(p.stderr, file=sys.stderr)
                return None
            r = json.loads(p.stdout.strip().splitlines()[-1])
            runs[mode].append(r)
            if show is not None:
                show(rnd, r)
    return {m: pooled(rs) for m, rs in runs.items()}


def pooled(results):
    """One result from a mode's rounds (each `time_calls` timings plus the child's fields): with
    one round that round's; with several, "time_s" / "cpu_s" the best of the rounds' best calls
    and "time_med_s" / "cpu_med_s" the median of them, the peak RSS the highest and the gradient
    finite only if it was in every round."""
    if len(results) == 1:
        return dict(results[0], rounds=1)
    out = dict(results[-1], rounds=len(results))
    for best, med in (("time_s", "time_med_s"), ("cpu_s", "cpu_med_s")):
        vals = [r[best] for r in results]
        out[best], out[med] = min(vals), statistics.median(vals)
    if "peak_rss_MB" in out:
        out["peak_rss_MB"] = max(r["peak_rss_MB"] for r in results)
    if "grad_finite" in out:
        out["grad_finite"] = all(r["grad_finite"] for r in results)
    return out


def print_header() -> None:
    """The first line of every gradient benchmark's output: machine and CPU flags, commit, load."""
    from throughput import commit, machine  # beside this script

    print(f"machine: {machine()}; commit {commit()}; load average {os.getloadavg()}", flush=True)


def round_label(rnd: int, rounds: int) -> str:
    """'round k/N  ' before a child's line when there are several rounds, else ''."""
    return f"round {rnd + 1}/{rounds}  " if rounds > 1 else ""
