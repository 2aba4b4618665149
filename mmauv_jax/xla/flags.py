"""The XLA:CPU options the simulator needs, added to XLA_FLAGS before jax starts its backend.

XLA reads XLA_FLAGS once, when the backend starts, so `setup.configure_jax` sets them before the
first computation (importing mmauv_jax changes nothing). An option the user already set in
XLA_FLAGS is left as given; MMAUV_XLA_DEFAULTS=0 disables them. They apply to every XLA:CPU
compile of the process and change how loops are compiled, never results.

* `xla_cpu_small_while_loop_byte_threshold` (backend option): a while loop below this many
  bytes runs as ONE compiled kernel with native control flow instead of one call per fused
  kernel ("thunks"); the step is ~190 small kernels, so the thunk path is dispatch-bound.
* `-force-vector-interleave=2` and `-unroll-threshold=0` (LLVM options, passed on from the same
  map): each loop is vectorised 2 vectors at a time and not unrolled again, so the time-loop
  kernel stays small enough for the instruction cache and LLVM compiles it faster.

Not set, on purpose: `--xla_cpu_prefer_vector_width=512`, faster on AVX-512, makes XLA's
vectorised atan2 return wrong values in whole vectors (tests/sim/test_batch_lanes.py). The
measurements behind these choices, and the options measured and rejected: benchmarks/RESULTS.md.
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
    """Add the options to os.environ["XLA_FLAGS"] (`with_defaults`), unless MMAUV_XLA_DEFAULTS=0.
    Only `setup.configure_jax` calls it: XLA_FLAGS is read when jax's backend starts."""
    if os.environ.get("MMAUV_XLA_DEFAULTS", "1") == "0":
        return
    os.environ["XLA_FLAGS"] = with_defaults(os.environ.get("XLA_FLAGS", ""))
