"""XLA:CPU options the simulator needs, set in XLA_FLAGS before jax starts its backend.

XLA reads XLA_FLAGS once, when the backend starts, so this runs on import of mmauv_jax (from
`rollout`), before the first computation. An option the user already set in XLA_FLAGS is left as
given; MMAUV_XLA_DEFAULTS=0 disables all of them. Each was measured with
benchmarks/throughput.py on the 2-core AVX-512 machine of this project (4096 runs, 60 s):

* `xla_cpu_small_while_loop_byte_threshold` (backend option): XLA:CPU runs a while loop either
  as "thunks" (one call per fused kernel, ~50 ns to several us each) or, below this many bytes,
  as ONE compiled kernel with native control flow. Our step is ~190 small kernels, so the thunk
  path is dispatch-bound: one run ~10x faster (0.04 -> 0.5-1 M steps/s), batches 1.5x faster.
* `xla_cpu_prefer_vector_width=512` (only where /proc/cpuinfo lists avx512f): LLVM's default
  for x86 is 256-bit vectors; the batch loops of the step vectorise over runs, and 512-bit
  vectors gave 1.6x (float64, 8.3 -> 13 M sim-steps/s on two devices) and 1.8x (float32).
  Results are bit-identical (elementwise code, no reassociation).
* `xla_cpu_disable_loop_unrolling` (backend option): LLVM unrolled each of the ~190 per-kernel
  loops; that was ~12 % of compile time (LLVM LoopUnrollPass in a perf profile) and the whole
  compile went from ~17.6 to ~11 s for ~10 % less run-time throughput. Compile time is paid by
  every new configuration of a sweep, report study and test, so it wins.
"""
from __future__ import annotations

import os

SMALL_LOOP_FLAG = "xla_cpu_small_while_loop_byte_threshold"
SMALL_LOOP_BYTES = 10**15
UNROLL_FLAG = "xla_cpu_disable_loop_unrolling"
VECTOR_FLAG = "--xla_cpu_prefer_vector_width"
EXTRA = "--xla_backend_extra_options="


def cpu_has_avx512() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return " avx512f" in line
    except OSError:
        pass
    return False


def with_defaults(flags: str, avx512: bool) -> str:
    """XLA_FLAGS `flags` with the simulator's options added where the user did not set them."""
    extra = [f"{k}={v}" for k, v in ((SMALL_LOOP_FLAG, SMALL_LOOP_BYTES), (UNROLL_FLAG, "true"))
             if k not in flags]
    if extra:
        if EXTRA in flags:  # extend the user's map instead of replacing it
            flags = flags.replace(EXTRA, EXTRA + ",".join(extra) + ",", 1)
        else:
            flags = f"{flags} {EXTRA}{','.join(extra)}"
    if avx512 and VECTOR_FLAG not in flags:
        flags = f"{flags} {VECTOR_FLAG}=512"
    return flags.strip()


def set_xla_defaults() -> None:
    if os.environ.get("MMAUV_XLA_DEFAULTS", "1") == "0":
        return
    os.environ["XLA_FLAGS"] = with_defaults(os.environ.get("XLA_FLAGS", ""), cpu_has_avx512())
