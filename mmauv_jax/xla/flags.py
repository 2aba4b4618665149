"""The XLA:CPU options the simulator needs, set in XLA_FLAGS before jax starts its backend.

XLA reads XLA_FLAGS once, when the backend starts, so this runs on import of mmauv_jax (from
`rollout`), before the first computation. An option the user already set in XLA_FLAGS is left as
given; MMAUV_XLA_DEFAULTS=0 disables them. Each was measured with
benchmarks/throughput.py on the 2-core AVX-512 machine of this project (4096 runs, 60 s):

* `xla_cpu_small_while_loop_byte_threshold` (backend option): XLA:CPU runs a while loop either
  as "thunks" (one call per fused kernel, ~50 ns to several us each) or, below this many bytes,
  as ONE compiled kernel with native control flow. Our step is ~190 small kernels, so the thunk
  path is dispatch-bound: one run ~10x faster (0.04 -> 0.5-1 M steps/s), batches 1.5x faster.
* Two LLVM options, which XLA passes on from the same map: `-force-vector-interleave=2` and
  `-unroll-threshold=0`. LLVM vectorised each of the step's ~200 fused loops over the runs 4
  vectors at a time and then unrolled it again, so the time-loop kernel (one function) was
  ~20 000 instructions: larger than the instruction cache, and 2.5-6 s of LLVM on one thread.
  With 2 vectors at a time and no extra unrolling (measured 2026-12-13, 2 devices, 512 runs,
  120 s, 3 A/B rounds in one fast phase of the VM): float64 12.98-16.48 M sim-steps/s against
  13.82-14.65 without them, float32 33.2-36.4 against 30.3-31.0; compile CPU 5.2-6.3 s against
  5.7-6.5 s (per round -20 %, +2 %, +2 %: within the VM's noise). One vector at a time
  (`-force-vector-interleave=1`) was slower (12.7-14.9 / 29.8-31.3).
  These options apply to every XLA:CPU compile of the process (they only change how loops are
  vectorised and unrolled, never results); MMAUV_XLA_DEFAULTS=0 leaves XLA_FLAGS alone.

Not set, on purpose (measured, then rejected):

* `xla_cpu_disable_loop_unrolling`: with 512-bit vectors (below) it cut compile time from
  ~17.6 to ~11 s; with the default 256-bit vectors it saves nothing measurable (9-12 s either
  way) and costs 25 % (float64) to 55 % (float32) of the batched throughput.
* `--xla_cpu_prefer_vector_width=512`: on this AVX-512 machine it made the batched step
  1.6-1.8x faster, but XLA's own vectorised atan2 (jnp.arctan, jnp.arctan2) then returns wrong
  values in whole 8- or 16-lane vectors (jax 0.10.2: jnp.arctan(linspace(0.1, 0.9, 16)) off by
  up to 0.73 rad), which broke theta_max in every 8th run of a sweep (tests/test_batch_lanes.py
  guards this). XLA_FLAGS is process-wide, so it would also break the user's own JAX code.
* Compile-time options (measured 2026-12-13, A/B in one session, 4096 runs on 2 devices): the
  batched compile is LLVM on ONE function (the time loops are one kernel, see above), so
  `xla_cpu_parallel_codegen_split_count` has nothing to split; `xla_llvm_disable_expensive_
  passes`, `xla_backend_optimization_level=1`, `xla_cpu_opt_preset=fast_compile`,
  `xla_cpu_use_fusion_emitters=false` and turning the alias metadata off moved the compile by
  less than the VM's run-to-run noise (5-8 s); `xla_backend_optimization_level=0` compiled in
  3.4 s but ran 8x slower. What did cut the compile was the program's structure (one copy of the
  step, no loop around it: `rollout.simulate`, `batch.BatchedSimulate`; the step traced once:
  `rollout.simulate_batch`, `stages.make_stage`; no copy of the carry after a cond and the
  samples written as one block: `rollout._time_loop`; the per-run constants computed in one loop
  over the runs instead of ~140 vmapped kernels: `rollout._consts_by_run`).
* More compile-time options (measured 2026-12-13, a later session; compile CPU-seconds, which vary
  less than wall time on this VM: 8.4-9.8 s for 512 runs on 2 devices): the backend options
  `xla_cpu_use_multi_output_fusion` (fusions in the step loop 204 -> 144, multiplies 732 -> 555,
  compile CPU -15 %, but 20-30 % slower runs: several multi-output loops keep a scalar path),
  `xla_cpu_optimize_for_size` (runs 3x slower), `xla_cpu_disable_slp_vectorizer`,
  `xla_cpu_flatten_after_fusion`, `xla_cpu_copy_insertion_use_region_analysis`; LLVM's own
  options, which XLA passes on from the same map (`-vectorize-slp=false`, `-fast-isel`,
  `-enable-misched=false`, `-interleave-loops=false`: the last one 35 % slower runs);
  `xla_backend_optimization_level` 1 and 2; jax's GSPMD partitioner instead of Shardy, and
  `jax.pmap` instead of `shard_map`: none cut the compile CPU by more than ~8 % without costing
  throughput. The alias metadata off (`xla_llvm_enable_alias_scope_metadata=false`,
  `xla_llvm_enable_noalias_metadata=false`) made it 40 % longer (LLVM then checks aliasing).
  Where the time goes (perf, 512 runs, 2 devices): HLO passes and kernel emission ~1.4 s, then
  ~4.5-5.5 s of LLVM on the ONE function of the time loops (the step's ~200 fusions, ~1 800
  elementwise ops after fusion for ~1 240 distinct ones: XLA copies cheap producers into each
  consumer), while the other core compiles the ~100 small kernels outside the loop (since
  `rollout._consts_by_run`: 29-33 LLVM modules in all, the loop over the runs' constants one).
"""
from __future__ import annotations

import os

SMALL_LOOP_FLAG = "xla_cpu_small_while_loop_byte_threshold"
SMALL_LOOP_BYTES = 10**15
# (option name, its setting) of the backend-options map
BACKEND_OPTIONS = ((SMALL_LOOP_FLAG, f"{SMALL_LOOP_FLAG}={SMALL_LOOP_BYTES}"),
                   ("-force-vector-interleave", "-force-vector-interleave=2"),
                   ("-unroll-threshold", "-unroll-threshold=0"))
EXTRA = "--xla_backend_extra_options="


def with_defaults(flags: str) -> str:
    """XLA_FLAGS `flags` with the simulator's options added, each unless the user set it."""
    opts = ",".join(setting for name, setting in BACKEND_OPTIONS if name not in flags)
    if not opts:
        return flags
    if EXTRA in flags:  # extend the user's map instead of replacing it
        return flags.replace(EXTRA, f"{EXTRA}{opts},", 1)
    return f"{flags} {EXTRA}{opts}".strip()


def set_xla_defaults() -> None:
    if os.environ.get("MMAUV_XLA_DEFAULTS", "1") == "0":
        return
    os.environ["XLA_FLAGS"] = with_defaults(os.environ.get("XLA_FLAGS", ""))
