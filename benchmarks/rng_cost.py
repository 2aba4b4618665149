"""Cost of the per-step random draws of the sensor model, by part, in one process.

    taskset -c 1 chrt -f 10 python benchmarks/rng_cost.py [--batch 1024] [--steps 3000]

Each row is a `fori_loop` over steps of 6 draws per run of the sensors' stream (key(seed),
fold_in(key, k)), summed so nothing is dropped; ns per run-step. The first rows are
`jax.random` vmapped over the runs, as the sensors drew until 2026-12-25: threefry bits, the
uniform, `jax.random.normal` (float64: the uniform, then XLA's erf_inv, whose log is a scalar
libm call per element). "streams, XLA erf_inv" is `model.random_streams`' layout (the hash
elementwise over the runs: the same bits) with `jax.lax.erf_inv`: the same numbers; "streams"
is what the sensors use (`random_streams.normals`: that layout and `vmath.erf_inv`, within 2
ulp). "box_muller" is a candidate not used: 6 normals from the same 6 uniforms by Box-Muller
(jnp.log1p, vmath.sin_cos), other values of the same distribution.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import mmauv_jax as mm  # noqa: E402

mm.configure_jax(cpu_devices=1)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import throughput as tp  # noqa: E402

from mmauv_jax.model import random_streams as rs  # noqa: E402
from mmauv_jax.xla import vmath  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args(argv)
    b, n = args.batch, args.steps
    print(f"machine: {tp.machine()}; commit {tp.commit()}; batch {b}, {n} steps, 6 draws per run-step")
    seed = jnp.arange(b, dtype=jnp.uint32)

    def draws(kind):
        if kind.startswith("streams"):
            erf = jax.lax.erf_inv if "XLA" in kind else vmath.erf_inv
            return lambda k: jnp.stack([rs._normal(rs._hash(rs._raw_step_key(seed, k, rs.SENSORS), j),
                                                   jnp.float64, erf) for j in range(6)], axis=-1)

        def per_step(k):
            def one(s):
                key = jax.random.fold_in(jax.random.key(s), k)
                if kind == "bits":
                    return jax.random.bits(key, (6,), jnp.uint64).astype(jnp.float64)
                if kind == "uniform":
                    return jax.random.uniform(key, (6,), jnp.float64, -1.0, 1.0)
                if kind == "box_muller":  # a candidate: other values, the same distribution
                    u = jax.random.uniform(key, (6,), jnp.float64)
                    r = jnp.sqrt(-2.0 * jnp.log1p(-u[:3]))
                    sn, cs = vmath.sin_cos(2.0 * jnp.pi * u[3:])
                    return jnp.concatenate([r * cs, r * sn])
                return jax.random.normal(key, (6,), jnp.float64)
            return jax.vmap(one)(seed)
        return per_step

    for kind in ("bits", "uniform", "normal", "streams, XLA erf_inv", "streams", "box_muller"):
        f = draws(kind)
        g = jax.jit(lambda f=f: jax.lax.fori_loop(0, n, lambda k, a: a + f(k).sum(), 0.0))
        g().block_until_ready()
        c0 = time.process_time()
        g().block_until_ready()
        print(f"{kind:22s} {(time.process_time() - c0) / (b * n) * 1e9:7.1f} ns per run-step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
