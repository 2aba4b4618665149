"""The one place where runs are batched: `rollout.simulate_batch` (= `vmap` of `simulate`) over a
leading axis of Params, optionally sharded over local devices with `jax.sharding` (batch axis
split across a 1-D mesh).

    fn = batched_simulate(opts, n_devices=2)
    samples, metrics = fn(params_b)   # every leaf of params_b has a leading axis of size B
    trace = trace_dict(np.asarray(samples))   # sim.trace.trace_dict: channel -> (B, n_samples + 1)

Any B works: the batch is cut into blocks of at most `n_devices * chunk` runs (the last one
padded with copies of the last run, dropped from the outputs), each block is one call of the
compiled function (dispatched asynchronously, one after the other), and the outputs are
concatenated on the devices. The devices are this process's local devices
(`jax.local_devices()`), so under `jax.distributed` each process shards its own chunks over its
own devices. The compiled function is `fn.jitted` (e.g. `fn.jitted._cache_size()` counts the
compiled shapes); `fn.compile(params_b)` compiles it ahead of time for the blocks of params_b.

    fn = batched_simulate(opts, 2, varying=varying_leaves(all_params_of_the_sweep))

says which leaves vary (a static tuple: one compile per pattern); the others go into the
compiled call once, without the runs axis, and what depends only on them stays one scalar for
the batch in the time loop (`rollout.simulate_batch`; the "sweep2" row of
benchmarks/throughput.py measures the gain, benchmarks/RESULTS.md records it).
The sweep computes the pattern once per variant over all of its runs, so that every chunk uses
the same compiled program.

Devices and padding for every batched caller (sweeps, tuning, the report's sweeps) are made
here: `device_mesh(n)` (a 1-D mesh, axis "runs", over n local devices) and `pad_batch(params_b,
multiple)` / `pad_rows` (one rule: copies of the last run, which the caller drops).
"""
from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mmauv_jax.config.loading import ConfigError
from mmauv_jax.config.params import default_params
from mmauv_jax.sim.rollout import simulate_batch
from mmauv_jax.xla.setup import check_dtype


@functools.cache
def _params_layout() -> tuple:
    """Params' tree and the index of scenario.z0 in its leaves: z0 always varies in a compiled
    batch, so that the batch has a size even when no parameter varies (the state is batched from
    it). Made on first use, not on import (it makes arrays, which would start jax's backend)."""
    paths_leaves, tree = jax.tree_util.tree_flatten_with_path(default_params(jnp.float32))
    return tree, [jax.tree_util.keystr(k) for k, _ in paths_leaves].index(".scenario.z0")


def varying_flags(varying) -> tuple:
    """The leaves of Params that vary between runs, as the tuple of bools `simulate_batch` takes
    (None: all of them); scenario.z0 is always marked."""
    tree, z0 = _params_layout()
    n = tree.num_leaves
    flags = (True,) * n if varying is None else tuple(bool(v) for v in varying)
    if len(flags) != n:
        raise ValueError(f"varying: {len(flags)} flags for the {n} leaves of Params")
    return tuple(v or i == z0 for i, v in enumerate(flags))


def _same_rows(x, row) -> bool:
    """Every row of x (leading axis: runs) equals `row` (NaN equal to NaN)."""
    return np.array_equal(x, np.broadcast_to(row, x.shape), equal_nan=True)


def varying_leaves(*params_chunks) -> tuple:
    """Which leaves of Params are not the same in every run of the given batches (leading axis:
    runs; several batches, e.g. a sweep's chunks, are compared with the first run of the first,
    so the pattern of a large sweep is found one chunk at a time)."""
    flags, first = None, None
    for params_b in params_chunks:
        leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(params_b)]
        if first is None:
            first, flags = [x[:1] for x in leaves], [False] * len(leaves)
        flags = [f or not _same_rows(x, r) for f, x, r in zip(flags, leaves, first)]
    return varying_flags(flags)


def stack_params(params_list):
    """Stack a list of single-run Params into one batched Params."""
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *params_list)


def batch_size(params_b) -> int:
    return int(jax.tree_util.tree_leaves(params_b)[0].shape[0])


# Runs per device in one compiled call. The step's ~200 intermediate (B,) arrays live in memory
# between kernels; at 256-512 runs they stay in L2 (faster per run than one block of thousands).
# Larger batches are several calls (`BatchedSimulate.__call__`), NOT a `lax.map` over blocks inside
# the compiled function: that loop around the step's loops doubled XLA's compile time (figures in
# benchmarks/RESULTS.md).
CHUNK = 256


def pad_rows(x, multiple: int) -> np.ndarray:
    """x (B, ...) -> (n, ...), n the smallest multiple of `multiple` >= B, rows B..n-1 copies of
    the last row (host NumPy; x itself when B is a multiple already)."""
    x = np.asarray(x)
    n = -(-x.shape[0] // multiple) * multiple
    if n == x.shape[0]:
        return x
    return np.concatenate([x, np.broadcast_to(x[-1:], (n - x.shape[0],) + x.shape[1:])])


def pad_batch(params_b, multiple: int):
    """(params_b with every leaf padded by `pad_rows` to a multiple of `multiple` runs, B): the
    padded runs are copies of the last one; keep the first B rows of the outputs."""
    return jax.tree_util.tree_map(lambda x: pad_rows(x, multiple), params_b), batch_size(params_b)


def device_mesh(n_devices: int, key: str = "n_devices") -> Mesh:
    """A 1-D mesh (axis "runs") over the first `n_devices` local devices of this process;
    ConfigError naming `key` when there are fewer."""
    local = jax.local_devices()
    if len(local) < n_devices:
        raise ConfigError(f"{key} = {n_devices}: only {len(local)} local device(s) available (on CPU, "
                          f"mmauv_jax.configure_jax(cpu_devices={n_devices}) before the first "
                          "computation makes more)")
    return Mesh(np.array(local[:n_devices]), ("runs",))


def block_rows(b: int, n_devices: int, block: int) -> tuple[int, int]:
    """(rows per compiled call, number of calls) for b runs in blocks of at most `block` rows:
    one call of b rounded up to a multiple of n_devices, or several calls of `block` rows."""
    if b < 1:
        raise ValueError("empty batch: at least one run is needed")
    n_calls = math.ceil(b / block)
    rows = block if n_calls > 1 else math.ceil(b / n_devices) * n_devices
    return rows, n_calls


@functools.partial(jax.jit, static_argnums=1)
def _concat_rows(outs, b: int):
    """The blocks' output pytrees concatenated along the runs axis, first b rows."""
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs)[:b], *outs)


class BatchedSimulate:
    """simulate_batch (vmap of simulate) for static `opts`, sharded over `n_devices` local
    devices; see the module."""

    def __init__(self, opts, n_devices: int = 1, chunk: int = CHUNK, varying: tuple | None = None):
        check_dtype(opts)
        if chunk < 1:
            raise ValueError(f"chunk = {chunk}: must be >= 1")
        self.opts, self.n_devices = opts, max(1, int(n_devices))
        self.block = self.n_devices * int(chunk)
        self.varying = varying_flags(varying)
        fn = functools.partial(simulate_batch, opts=opts, varying=self.varying)
        if self.n_devices == 1:
            self.sharding = None
            self.jitted = jax.jit(fn)
            return
        mesh = device_mesh(self.n_devices)
        spec = PartitionSpec("runs")
        # the leaves that vary are split over the devices, the others copied to each
        specs = jax.tree_util.tree_unflatten(
            _params_layout()[0], [spec if v else PartitionSpec() for v in self.varying])
        self.sharding = jax.tree_util.tree_map(lambda sp: NamedSharding(mesh, sp), specs)
        # shard_map: every device runs `fn` on its own rows (no collectives).
        # check_vma=False: the step routes values through `lax.cond` (stages.make_stage), whose
        # constant branch is not "varying" over the mesh axis; with the check on, tracing fails.
        self.jitted = jax.jit(
            jax.shard_map(fn, mesh=mesh, in_specs=(specs,), out_specs=spec, check_vma=False),
            in_shardings=(self.sharding,), out_shardings=NamedSharding(mesh, spec))

    def block_rows(self, b: int) -> tuple[int, int]:
        """(rows per compiled call, number of calls) for a batch of b runs."""
        return block_rows(b, self.n_devices, self.block)

    def blocks(self, params_b):
        """params_b cut into the padded blocks of the compiled calls, placed on the devices
        (a generator: each block is made when it is used). The leaves that do not vary are
        passed once (their first row), after a check that they are indeed the same in every run."""
        rows, n_calls = self.block_rows(batch_size(params_b))
        paths_leaves, treedef = jax.tree_util.tree_flatten_with_path(params_b)
        leaves = []
        for (path, x), v in zip(paths_leaves, self.varying):
            x = np.asarray(x)
            if v:
                leaves.append(pad_rows(x, rows))  # rows * n_calls
            elif not _same_rows(x, x[:1]):
                raise ValueError(f"params{jax.tree_util.keystr(path)} differs between runs but is "
                                 "marked as not varying")
            else:
                leaves.append(x[0])
        for k in range(n_calls):
            blk = jax.tree_util.tree_unflatten(treedef, [
                x[k * rows:(k + 1) * rows] if v else x for x, v in zip(leaves, self.varying)])
            yield jax.device_put(blk, self.sharding) if self.sharding else blk

    def compile(self, params_b):
        """The AOT-compiled call for the blocks of params_b (pass it as `call=`)."""
        return self.jitted.lower(next(self.blocks(params_b))).compile()

    def __call__(self, params_b, call=None):
        """(samples, metrics) of every run of params_b, leading axis B: samples is one array
        (B, len(TRACE_CHANNELS), n_samples + 1), `trace.trace_dict` names its channels."""
        call = call or self.jitted
        b = batch_size(params_b)
        outs = [call(blk) for blk in self.blocks(params_b)]
        if len(outs) == 1 and self.block_rows(b)[0] == b:  # one call, no padding
            return outs[0]
        return _concat_rows(outs, b)


@functools.cache
def batched_simulate(opts, n_devices: int = 1, chunk: int = CHUNK,
                     varying: tuple | None = None) -> BatchedSimulate:
    """The BatchedSimulate of static `opts` (one per (opts, n_devices, chunk, varying) in the
    process)."""
    return BatchedSimulate(opts, n_devices, chunk, varying)
