"""Sweep execution: fixed-size chunks of runs through one compiled batch (`sim/batch.py`) per variant,
optionally sharded over devices, each chunk written atomically as it finishes; resume; assembly;
loading.

    cfg = mmauv_jax.load_config("sweeps/baseline_speed.toml")
    run_sweep(cfg, "out/speed")                 # the `[sweep]` table says what to vary
    res = mmauv_jax.load_sweep("out/speed")     # res.summary, res.traces (pandas)
    summary, traces = res                       # also unpacks

Output folder::

    DIR/config.toml          the resolved config (load it to rerun the sweep)
    DIR/summary.parquet      one row per run: run_id, variant, every swept value, every metric
                             of `metrics.METRICS` (diverged, t_diverged included)
    DIR/traces.parquet       long format: run_id, t, one column per channel, decimated by
                             `[output] trace_every_s` (default scenario.output_every_s)
    DIR/sweep.json           wall time, runs/s, devices: the only file that differs on rerun
    DIR/chunks/              manifest.json + v<variant>-c<chunk>.{traces,summary}.parquet

The parquet metadata (key b"mmauv_jax", JSON) holds the resolved config, the sweep description,
the config fingerprint and the package / jax versions.

Chunks: a variant's runs are cut into chunks of a fixed size (`--chunk`, `[sweep] chunk`,
default min(1024, runs of the variant), rounded up to a multiple of the device count); the last
chunk is padded by repeating its last run and the padded rows are dropped, so each variant
compiles once. Results are computed asynchronously: chunk k+1 runs while chunk k is written.

Nothing lost: a chunk's traces file is written first, its summary file last (each atomically),
so a chunk with a summary file is complete. `resume=True` skips the complete chunks and
finishes the others; the final files are byte-identical to an uninterrupted run's. Resuming
into a folder made by another config (a different fingerprint of the resolved config, axes and
data-relevant output settings) raises `ConfigError` listing what differs. Ctrl-C (SIGINT) stops
the sweep once the chunk in flight is written (`SweepInterrupted`); resume finishes it.

Devices: `devices=K` (default: all local devices) shards the run axis of every chunk over K
local devices (`batch.batched_simulate`). Results equal the single-device ones.

Several hosts (`jax.distributed`): set `JAX_COORDINATOR_ADDRESS=host:port`,
`JAX_NUM_PROCESSES=P` and `JAX_PROCESS_ID=i` on every process (or `MMAUV_DISTRIBUTED=1` on a
cluster that jax auto-detects: SLURM, Open MPI, ...) and run the same `mmauv sweep` command
with the same `--out` on each. `jax.distributed.initialize()` is called before any compute;
process i takes the i-th contiguous slice of the global chunk list (`process_chunks`), runs it
on its local devices and writes its own chunk files. With a shared file system, process 0
waits at a barrier for the others and assembles the final files; otherwise copy every
process's DIR/chunks/* into one DIR/chunks and run `mmauv merge DIR` (`merge_sweep`), or just
`load_sweep(DIR)`, which combines complete chunk files when the final files are missing.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mmauv_jax.config.loading import Config, ConfigError
from mmauv_jax.output import io
from mmauv_jax.sim.metrics import METRICS
from mmauv_jax.sweep.grid import DEFAULT_CHUNK, SweepPlan, build_plan
from mmauv_jax.xla.setup import check_dtype

FORMAT = 1
CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"


# --- chunks ----------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Chunk:
    variant: int
    index: int  # within the variant
    start: int  # first run, as a position within the variant
    n: int  # real runs in the chunk (the rest of `size` is padding)
    size: int  # compiled batch size of the variant
    run_start: int  # global run id of the first run

    @property
    def name(self) -> str:
        return f"v{self.variant:03d}-c{self.index:05d}"


def chunk_sizes(plan: SweepPlan, chunk: int | None, n_devices: int) -> list[int]:
    """Compiled batch size per variant: min(chunk, runs of the variant), rounded up to a
    multiple of the device count."""
    c = chunk or plan.chunk or DEFAULT_CHUNK
    return [int(math.ceil(min(c, v.n_runs) / n_devices) * n_devices) for v in plan.variants]


def all_chunks(variants: Sequence[Mapping[str, Any]], sizes: Sequence[int]) -> list[Chunk]:
    """Every chunk of the sweep in run-id order (variants are contiguous blocks of run ids)."""
    out = []
    for v, size in zip(variants, sizes):
        n_runs = v["n_runs"]
        for i, start in enumerate(range(0, n_runs, size)):
            out.append(Chunk(v["index"], i, start, min(size, n_runs - start), size,
                             v["run_start"] + start))
    return out


def process_chunks(chunks: Sequence[Chunk], process_index: int, process_count: int) -> list[Chunk]:
    """The contiguous slice of the global chunk list that process `process_index` runs."""
    if not 0 <= process_index < process_count:
        raise ValueError(f"process index {process_index} not in [0, {process_count})")
    bounds = np.linspace(0, len(chunks), process_count + 1).round().astype(int)
    return list(chunks[bounds[process_index]:bounds[process_index + 1]])


def _chunk_positions(ch: Chunk) -> np.ndarray:
    """Positions (within the variant) of the chunk's runs, padded to `ch.size` by `batch.pad_rows`
    (repeating the last one)."""
    from mmauv_jax.sim.batch import pad_rows

    return pad_rows(np.arange(ch.start, ch.start + ch.n), ch.size)


# --- fingerprint and manifest ----------------------------------------------------------------

def _fingerprint_doc(plan: SweepPlan) -> dict[str, Any]:
    """Everything that decides the data of the sweep (not figures, not where chunks are kept),
    including the package and jax versions: resuming after an upgrade is refused."""
    cfg = plan.config.to_toml_dict()
    cfg.pop("sweep", None)
    cfg.pop("output", None)
    sweep = dict(plan.config.tables.get("sweep", {}))
    sweep.pop("axes", None)
    out = plan.output
    v = io.versions()
    return io.jsonable({
        "format": FORMAT,
        "versions": {"mmauv_jax": v["mmauv_jax"], "jax": v["jax"]},  # results may change with them
        "config": cfg,
        "sweep": sweep,
        "axes": [[a.key, a.values if a.static or a.values is None else np.asarray(a.values).tolist(),
                  dict(a.dist) if a.dist else None] for a in plan.axes],
        "output": {"traces": out.traces, "channels": list(out.channels),
                   "trace_every_s": out.trace_every_s},
    })


def fingerprint(plan: SweepPlan) -> str:
    doc = json.dumps(_fingerprint_doc(plan), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(doc.encode()).hexdigest()[:20]


def _differences(old: Any, new: Any, path: tuple = ()) -> list[str]:
    """Dotted paths where two JSON documents differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in dict.fromkeys(list(old) + list(new)):
            out += _differences(old.get(k), new.get(k), path + (str(k),))
        return out
    return [] if old == new else [".".join(path) or "(all)"]


def _manifest(plan: SweepPlan, sizes: Sequence[int]) -> dict[str, Any]:
    desc = plan.describe()
    for v, size in zip(desc["variants"], sizes):
        v["chunk"] = size
        v["options"] = dataclasses.asdict(plan.variants[v["index"]].options)
    return io.jsonable({
        "format": FORMAT,
        "fingerprint": fingerprint(plan),
        "fingerprint_doc": _fingerprint_doc(plan),
        "config": plan.config_dict(),
        "sweep": desc,
        "columns": plan.column_names,
        "traces": plan.output.traces,
        "channels": list(plan.output.channels),
        "keep_chunks": plan.output.keep_chunks,
    })


def read_manifest(out_dir: str | Path) -> dict[str, Any] | None:
    p = Path(out_dir) / CHUNK_DIR / MANIFEST
    if not p.is_file():
        return None
    return json.loads(p.read_text())


def _check_resume(old: Mapping[str, Any], new: Mapping[str, Any], out_dir: Path) -> None:
    if old.get("fingerprint") == new["fingerprint"]:
        return
    diffs = _differences(old.get("fingerprint_doc", {}), new["fingerprint_doc"])
    shown = ", ".join(diffs[:6]) + (f" and {len(diffs) - 6} more" if len(diffs) > 6 else "")
    raise ConfigError(f"--resume: {out_dir} holds a sweep made by a different config "
                      f"(differs in: {shown or 'format'}); rerun with the original config and "
                      f"--set values, or choose another --out")


# --- writing ---------------------------------------------------------------------------------

def _with_meta(table: pa.Table, meta: Mapping[str, Any]) -> pa.Table:
    schema_meta = dict(table.schema.metadata or {})
    schema_meta[io.META_KEY] = json.dumps(io.jsonable(meta), sort_keys=True).encode()
    return table.replace_schema_metadata(schema_meta)


def write_table_atomic(table: pa.Table, path: Path, meta: Mapping[str, Any]) -> None:
    """Parquet straight into a temporary file next to `path`, fsync, rename (no copy in memory)."""
    w = _AtomicParquetWriter(path, _with_meta(table, meta).schema)
    try:
        w.write(table)
        w.commit()
    except BaseException:
        w.abort()
        raise


def _summary_table(plan: SweepPlan, ch: Chunk, metrics) -> pa.Table:
    ids = np.arange(ch.run_start, ch.run_start + ch.n, dtype=np.int64)
    cols: dict[str, Any] = {"run_id": ids, "variant": np.full(ch.n, ch.variant, np.int64)}
    cols.update(plan.axis_columns(ids))
    for name in METRICS:
        v = np.asarray(metrics[name])[:ch.n]
        cols[name] = v.astype(bool) if v.dtype == bool else v.astype(np.float64)
    return pa.table(cols)


def _trace_table(ch: Chunk, trace, channels: Sequence[str], stride: int) -> pa.Table:
    t = np.asarray(trace["t"])[:ch.n, ::stride].astype(np.float64)
    n_s = t.shape[1]
    cols: dict[str, Any] = {
        "run_id": np.repeat(np.arange(ch.run_start, ch.run_start + ch.n, dtype=np.int64), n_s),
        "t": t.ravel(),
    }
    for c in channels:
        cols[c] = np.ascontiguousarray(np.asarray(trace[c])[:ch.n, ::stride], np.float64).ravel()
    return pa.table(cols)


def _paths(out_dir: Path, name: str) -> tuple[Path, Path]:
    d = out_dir / CHUNK_DIR
    return d / f"{name}.summary.parquet", d / f"{name}.traces.parquet"


def _chunk_done(out_dir: Path, ch: Chunk, fp: str, traces: bool) -> bool:
    s, t = _paths(out_dir, ch.name)
    if not s.is_file() or (traces and not t.is_file()):
        return False
    meta = io.read_parquet_metadata(s)
    return meta.get("fingerprint") == fp and meta.get("n") == ch.n


def dictionary_columns(schema: pa.Schema) -> list[str]:
    """Columns worth parquet's dictionary encoding: ids, labels and the sample times.

    The simulated float channels almost never repeat a value, so a dictionary on them only costs
    write time and space (benchmarks/RESULTS.md)."""
    return [f.name for f in schema if not pa.types.is_floating(f.type) or f.name == "t"]


class _AtomicParquetWriter:
    """A streaming ParquetWriter to a temporary file, renamed into place on close."""

    def __init__(self, path: Path, schema: pa.Schema):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, self.tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        os.close(fd)
        try:
            os.chmod(self.tmp, io.file_mode())
            self.writer = pq.ParquetWriter(self.tmp, schema,
                                           use_dictionary=dictionary_columns(schema))
        except BaseException:
            os.unlink(self.tmp)
            raise

    def write(self, table: pa.Table) -> None:
        self.writer.write_table(table)

    def commit(self) -> None:
        self.writer.close()
        with open(self.tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self.writer.close()
        finally:
            if os.path.exists(self.tmp):
                os.unlink(self.tmp)


def _final_meta(manifest: Mapping[str, Any]) -> dict[str, Any]:
    return {"config": manifest["config"], "sweep": manifest["sweep"],
            "fingerprint": manifest["fingerprint"], "versions": io.versions()}


def missing_chunks(out_dir: str | Path, manifest: Mapping[str, Any] | None = None) -> list[str]:
    out_dir = Path(out_dir)
    manifest = manifest or read_manifest(out_dir)
    chunks = all_chunks(manifest["sweep"]["variants"], [v["chunk"] for v in manifest["sweep"]["variants"]])
    return [c.name for c in chunks
            if not _chunk_done(out_dir, c, manifest["fingerprint"], manifest["traces"])]


def final_done(out_dir: str | Path, fp: str, traces: bool) -> bool:
    """The final files are there and belong to the sweep with fingerprint `fp`."""
    out_dir = Path(out_dir)
    s = out_dir / "summary.parquet"
    if not s.is_file() or (traces and not (out_dir / "traces.parquet").is_file()):
        return False
    return io.read_parquet_metadata(s).get("fingerprint") == fp


def merge_sweep(out_dir: str | Path) -> Path:
    """Assemble DIR/summary.parquet and DIR/traces.parquet from the chunk files (streaming:
    memory is one chunk). Raises ConfigError when chunks are missing."""
    out_dir = Path(out_dir)
    manifest = read_manifest(out_dir)
    if manifest is None:
        raise ConfigError(f"{out_dir} holds no sweep ({CHUNK_DIR}/{MANIFEST} not found)")
    variants = manifest["sweep"]["variants"]
    chunks = all_chunks(variants, [v["chunk"] for v in variants])
    missing = missing_chunks(out_dir, manifest)
    if missing:
        raise ConfigError(f"{out_dir}: {len(missing)} of {len(chunks)} chunks are missing (first: "
                          f"{missing[0]}); finish them with `mmauv sweep ... --resume` or copy every "
                          f"process's {CHUNK_DIR}/ files here")
    meta = _final_meta(manifest)
    if manifest["traces"]:
        writer = None
        try:
            for ch in chunks:
                table = pq.read_table(_paths(out_dir, ch.name)[1])
                if writer is None:
                    schema = table.schema.with_metadata(
                        {io.META_KEY: json.dumps(io.jsonable(meta), sort_keys=True).encode()})
                    writer = _AtomicParquetWriter(out_dir / "traces.parquet", schema)
                writer.write(table)
                del table
            writer.commit()
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
    summary = pa.concat_tables(
        [pq.read_table(_paths(out_dir, ch.name)[0]).replace_schema_metadata(None) for ch in chunks])
    write_table_atomic(summary, out_dir / "summary.parquet", meta)
    if not manifest.get("keep_chunks", True):
        for ch in chunks:
            for p in _paths(out_dir, ch.name):
                if p.exists():
                    p.unlink()
    return out_dir / "summary.parquet"


# --- running ---------------------------------------------------------------------------------

@dataclasses.dataclass
class SweepReport:
    """What `run_sweep` did (the wall-clock figures are also in DIR/sweep.json)."""

    out_dir: Path
    n_runs: int
    n_variants: int
    n_chunks: int
    chunks_run: int
    runs_run: int
    devices: int
    chunk_sizes: list[int]
    wall_s: float
    runs_per_s: float
    sim_steps_per_s: float
    diverged: int | None  # over the whole sweep, when assembled
    complete: bool  # final files written
    process_index: int = 0
    process_count: int = 1
    steady_runs_per_s: float | None = None  # chunks after the first of each variant (no compile)
    steady_steps_per_s: float | None = None


def _barrier(name: str) -> None:
    """Wait until every process has written its chunks. Uses the jax.distributed coordinator's
    barrier (no device computation) with a long timeout (MMAUV_BARRIER_TIMEOUT_S, default one
    day: processes may finish their slices hours apart)."""
    timeout_s = float(os.environ.get("MMAUV_BARRIER_TIMEOUT_S", "86400"))
    try:
        from jax._src import distributed

        client = distributed.global_state.client
    except (ImportError, AttributeError):
        client = None
    if client is not None:
        client.wait_at_barrier(name, timeout_in_ms=int(min(timeout_s * 1000, 2**31 - 1)))
    else:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def peak_rss_mb() -> float | None:
    """Peak resident set size of this process so far, MB (Linux/macOS)."""
    try:
        import resource
    except ImportError:
        return None
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024 if sys.platform != "darwin" else kb / 2**20


def distributed_requested() -> bool:
    """The environment asks for several processes (what `init_distributed` acts on)."""
    env = os.environ
    return bool(env.get("JAX_COORDINATOR_ADDRESS")) or env.get("MMAUV_DISTRIBUTED", "") not in ("", "0")


def init_distributed() -> tuple[int, int]:
    """Call `jax.distributed.initialize()` when the environment asks for several processes
    (JAX_COORDINATOR_ADDRESS with JAX_NUM_PROCESSES and JAX_PROCESS_ID, or MMAUV_DISTRIBUTED=1
    for jax's cluster auto-detection). Returns (process_index, process_count)."""
    import jax

    env = os.environ
    if not jax.distributed.is_initialized():
        if env.get("JAX_COORDINATOR_ADDRESS"):
            kw = {}
            if env.get("JAX_NUM_PROCESSES"):
                kw["num_processes"] = int(env["JAX_NUM_PROCESSES"])
            if env.get("JAX_PROCESS_ID"):
                kw["process_id"] = int(env["JAX_PROCESS_ID"])
            jax.distributed.initialize(env["JAX_COORDINATOR_ADDRESS"], **kw)
        elif env.get("MMAUV_DISTRIBUTED", "") not in ("", "0"):
            jax.distributed.initialize()
    return jax.process_index(), jax.process_count()


def run_sweep(cfg: Config, out_dir: str | Path, chunk: int | None = None, resume: bool = False,
              devices: int | None = None, yes: bool = False, progress: bool = True,
              process: tuple[int, int] | None = None,
              after_chunk: Callable[[Chunk], None] | None = None) -> SweepReport:
    """Run the sweep of `cfg` into `out_dir` (see the module docstring for the files).

    Everything is validated before any compute (ConfigError names the axis). `process` =
    (index, count) overrides the jax.distributed process slice (for tests); `after_chunk` is
    called after each chunk is written.
    """
    plan = build_plan(cfg, yes=yes)  # no compute before this has passed
    for v in plan.variants:  # float64 needs JAX's 64-bit mode: say so before writing anything
        check_dtype(v.options)
    if chunk is not None and (isinstance(chunk, bool) or chunk < 1):
        raise ConfigError(f"--chunk {chunk}: must be a whole number >= 1")
    simulated = process is not None
    p_index, p_count = process if simulated else init_distributed()
    n_local, n_dev = _local_devices(devices)
    out_dir = Path(out_dir)
    old = read_manifest(out_dir)
    n_dev = _resumed_devices(old, resume, p_count, devices, n_dev, n_local, out_dir)
    sizes = chunk_sizes(plan, chunk, n_dev)
    manifest = _manifest(plan, sizes)
    manifest["devices"] = n_dev
    # another process of a multi-host sweep may have written the same manifest first
    joining = old is not None and p_count > 1 and old.get("fingerprint") == manifest["fingerprint"]
    sizes = _open_out_dir(plan, out_dir, old, manifest, sizes, chunk, n_dev, resume, joining)

    if resume and p_count == 1:
        _remove_stale_temporaries(out_dir)
    fp = manifest["fingerprint"]
    chunks = all_chunks(manifest["sweep"]["variants"], sizes)
    mine = process_chunks(chunks, p_index, p_count)
    already = resume and final_done(out_dir, fp, plan.output.traces)
    todo = [] if already else [
        c for c in mine if not ((resume or joining) and _chunk_done(out_dir, c, fp, plan.output.traces))]
    t0 = time.perf_counter()
    stats = _execute(plan, out_dir, todo, n_dev, fp, progress,
                     runs_total=sum(c.n for c in mine), after_chunk=after_chunk)
    wall = time.perf_counter() - t0

    complete = _merged(out_dir, manifest, fp, already, p_index, p_count, simulated)
    report = _report(plan, out_dir, chunks, todo, n_dev, sizes, wall, stats, complete, p_index, p_count)
    name = "sweep.json" if p_count == 1 else f"sweep-{p_index}.json"
    io.write_json({k: (str(v) if isinstance(v, Path) else v)
                   for k, v in dataclasses.asdict(report).items()}
                  | {"versions": io.versions(), "peak_rss_mb": peak_rss_mb()}, out_dir / name)
    return report


def _merged(out_dir: Path, manifest, fp: str, already: bool, p_index: int, p_count: int,
            simulated: bool) -> bool:
    """Whether the sweep in `out_dir` is complete: done before, or merged now (process 0, once
    no chunk is missing; a real multi-process sweep waits for every process first)."""
    complete = already
    if p_count > 1 and not simulated and not already:
        _barrier(f"mmauv_jax-sweep-{fp}")
    if not already and p_index == 0 and (p_count == 1 or not simulated) and \
            not missing_chunks(out_dir, manifest):
        merge_sweep(out_dir)
        complete = True
    return complete


def _local_devices(devices: int | None) -> tuple[int, int]:
    """(local device count, devices to use: `devices`, or all local ones); ConfigError for a
    count outside 1 .. local."""
    import jax

    n_local = jax.local_device_count()
    n_dev = n_local if devices is None else devices
    if not 1 <= n_dev <= n_local:
        raise ConfigError(f"--devices {devices}: this process has {n_local} local device(s) "
                          "(on CPU, XLA_FLAGS=--xla_force_host_platform_device_count=K makes K)")
    return n_local, n_dev


def _resumed_devices(old, resume: bool, p_count: int, devices, n_dev: int, n_local: int,
                     out_dir: Path) -> int:
    """The device count of a single-process resume: the one the sweep in `out_dir` started on
    (the per-device batch size can change the last bits, vectorisation, so the final files stay
    identical); ConfigError if --devices asks for another or this process has fewer. Else n_dev."""
    if old is not None and resume and p_count == 1 and old.get("devices"):
        if devices is not None and devices != old["devices"]:
            raise ConfigError(f"--resume --devices {devices}: the sweep in {out_dir} started on "
                              f"{old['devices']} device(s); resume with --devices {old['devices']} "
                              "(another per-device batch size may round differently)")
        if old["devices"] > n_local:
            raise ConfigError(f"--resume: the sweep in {out_dir} started on {old['devices']} "
                              f"devices, this process has {n_local}")
        n_dev = old["devices"]
    return n_dev


def _open_out_dir(plan: SweepPlan, out_dir: Path, old, manifest: dict, sizes: list[int],
                  chunk: int | None, n_dev: int, resume: bool, joining: bool) -> list[int]:
    """Start the sweep in `out_dir` (config.toml and the manifest), or check that the sweep
    there is this one, resumed (or joined by another process); returns the chunk sizes (a
    resumed sweep keeps its own, written into `manifest`). ConfigError for an existing sweep
    without --resume, another config, another --chunk, or chunks the devices do not divide."""
    if old is not None:
        if not resume and not joining:
            n_all = len(all_chunks(old["sweep"]["variants"], [v["chunk"] for v in old["sweep"]["variants"]]))
            state = ("complete" if final_done(out_dir, old["fingerprint"], old["traces"]) else
                     f"{n_all - len(missing_chunks(out_dir, old))} of {n_all} chunks done")
            raise ConfigError(f"{out_dir} already holds a sweep ({state}): pass --resume to finish "
                              "it, --force to start it over, or choose another --out")
        _check_resume(old, manifest, out_dir)
        old_sizes = [v["chunk"] for v in old["sweep"]["variants"]]
        if chunk is not None and old_sizes != sizes:
            raise ConfigError(f"--resume --chunk {chunk}: the sweep in {out_dir} was started with "
                              f"chunks of {old_sizes} runs; resume without --chunk")
        bad = [s for s in old_sizes if s % n_dev]
        if bad:
            raise ConfigError(f"--resume: the chunks in {out_dir} hold {bad[0]} runs, not a multiple "
                              f"of {n_dev} devices; resume with --devices dividing {bad[0]}")
        sizes = old_sizes
        for v, s in zip(manifest["sweep"]["variants"], sizes):
            v["chunk"] = s
    else:
        (out_dir / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
        io.write_toml(plan.config_dict(), out_dir / "config.toml")
        io.write_json(manifest, out_dir / CHUNK_DIR / MANIFEST)
    return sizes


def _report(plan: SweepPlan, out_dir: Path, chunks, todo, n_dev: int, sizes, wall: float, stats,
            complete: bool, p_index: int, p_count: int) -> SweepReport:
    """The `SweepReport` of this process's part: runs and steps per second of wall time (s), the
    steady rates of `_execute`'s stats, and (complete sweeps) the diverged runs' count."""
    steps = stats["steps"]
    runs_run = sum(c.n for c in todo)
    diverged = None
    if complete:
        diverged = int(pq.read_table(out_dir / "summary.parquet", columns=["diverged"])
                       .column("diverged").to_numpy().sum())
    return SweepReport(out_dir, plan.n_runs, len(plan.variants), len(chunks), len(todo), runs_run,
                       n_dev, sizes, wall, runs_run / wall if wall > 0 else math.nan,
                       steps / wall if wall > 0 else math.nan, diverged, complete, p_index, p_count,
                       stats["steady_runs"] / stats["steady_s"] if stats["steady_s"] else None,
                       stats["steady_steps"] / stats["steady_s"] if stats["steady_s"] else None)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) stopped a sweep between two chunks; every chunk written so far is complete,
    so `run_sweep(..., resume=True)` (`mmauv sweep ... --resume`) finishes it."""

    def __init__(self, out_dir: Path, chunks_done: int, chunks_todo: int):
        super().__init__(f"sweep in {out_dir} interrupted: {chunks_done} of {chunks_todo} chunks "
                         "written this time")
        self.out_dir, self.chunks_done, self.chunks_todo = out_dir, chunks_done, chunks_todo


class _InterruptFlag:
    """SIGINT sets a flag for the duration of a `with` block (the previous handler is restored
    after); a second SIGINT raises KeyboardInterrupt at once. The sweep checks the flag between
    chunks: a KeyboardInterrupt raised inside XLA's callbacks (the default handler) can be
    swallowed there ("Exception ignored in ..."), and the sweep would run on to its end."""

    def __init__(self):
        self.set, self.previous = False, None

    def _handler(self, signum, frame):
        if self.set:
            raise KeyboardInterrupt
        self.set = True
        try:  # a raw write: print() here could re-enter a write to stderr it interrupted
            os.write(2, b"\nsweep: interrupted: stopping after the chunk being computed "
                        b"(Ctrl-C again to stop at once)\n")
        except OSError:
            pass

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():  # signals reach that one only
            self.previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        import signal

        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        return False


def _remove_stale_temporaries(out_dir: Path) -> None:
    """Temporary files of writes cut short by kill -9 (never renamed into place)."""
    finals = ("summary.parquet", "traces.parquet", "config.toml", "sweep.json")
    for p in out_dir.glob(".*"):
        if p.is_file() and any(p.name.startswith(f".{n}.") for n in finals):
            p.unlink()
    for p in (out_dir / CHUNK_DIR).glob(".*"):  # only our temporaries start with "." there
        if p.is_file():
            p.unlink()


def _execute(plan: SweepPlan, out_dir: Path, todo: Sequence[Chunk], n_dev: int, fp: str,
             progress: bool, runs_total: int, after_chunk=None) -> dict[str, float]:
    """Run the chunks in order, dispatching chunk k+1 before writing chunk k.

    Returns the simulated steps of the real (unpadded) runs, and the runs, steps and seconds
    of the chunks that were not the first of their variant (steady state, compile excluded).
    Ctrl-C (SIGINT) stops it after the chunk in flight is written: SweepInterrupted."""
    from mmauv_jax.config.params import params_from_values
    from mmauv_jax.sim.batch import varying_leaves

    # which parameters vary, over ALL runs of each variant (not per chunk: one compiled program
    # per variant); the others enter the compiled call once (sim/batch.py)
    varying = {}
    for vi in sorted({c.variant for c in todo}):
        v = plan.variants[vi]
        step = 4096  # runs per slice: one slice of parameters in memory at a time
        varying[vi] = varying_leaves(*(
            params_from_values(plan.chunk_values(v, np.arange(s, min(s + step, plan.n_cont))),
                               v.options.jnp_dtype)
            for s in range(0, plan.n_cont, step)))
    bar = _progress_bar(runs_total, runs_total - sum(c.n for c in todo), progress)
    stats = {"steps": 0, "steady_runs": 0, "steady_steps": 0, "steady_s": 0.0}
    with _InterruptFlag() as interrupt:
        try:
            written = _run_chunks(plan, out_dir, todo, n_dev, fp, varying, bar, stats, interrupt,
                                  after_chunk)
        finally:
            bar.close()
    if interrupt.set:
        raise SweepInterrupted(out_dir, written, len(todo))
    return stats


def _run_chunks(plan, out_dir, todo, n_dev, fp, varying, bar, stats, interrupt, after_chunk) -> int:
    """The chunk loop of `_execute` (adds to `stats`); returns the number of chunks written.
    Chunk k+1 is dispatched before chunk k is written; once `interrupt` is set nothing more is
    dispatched and the chunk in flight is written."""
    import jax

    from mmauv_jax.config.params import params_from_values
    from mmauv_jax.sim.batch import batched_simulate
    from mmauv_jax.sim.trace import trace_dict
    from mmauv_jax.sweep.grid import trace_stride

    queue = iter(todo)
    pending = None
    seen_variants: set[int] = set()
    t_last = time.perf_counter()
    written = 0
    while True:
        ch = None if interrupt.set else next(queue, None)
        launched = None
        if ch is not None:
            v = plan.variants[ch.variant]
            params = params_from_values(plan.chunk_values(v, _chunk_positions(ch)),
                                        v.options.jnp_dtype)
            first = ch.variant not in seen_variants
            seen_variants.add(ch.variant)
            launched = (ch, first, batched_simulate(v.options, n_dev,
                                                     varying=varying[ch.variant])(params))
            stats["steps"] += ch.n * v.options.n_steps
        if pending is not None:
            pch, pfirst, out = pending
            samples, metrics = jax.device_get(out)
            del out
            trace = trace_dict(samples)
            now = time.perf_counter()
            if not pfirst:
                stats["steady_runs"] += pch.n
                stats["steady_steps"] += pch.n * plan.variants[pch.variant].options.n_steps
                stats["steady_s"] += now - t_last
            t_last = now
            _write_chunk(plan, out_dir, pch, trace, metrics, fp,
                         trace_stride(plan, plan.variants[pch.variant]))
            del trace, samples, metrics
            if len(plan.variants) > 1:
                bar.set_postfix_str(plan.variants[pch.variant].label, refresh=False)
            bar.update(pch.n)
            written += 1
            if after_chunk is not None:
                after_chunk(pch)
        pending = launched
        if pending is None:
            return written


def _write_chunk(plan, out_dir, ch, trace, metrics, fp, stride) -> None:
    meta = {"fingerprint": fp, "chunk": ch.name, "variant": ch.variant, "n": ch.n,
            "run_start": ch.run_start}
    s_path, t_path = _paths(out_dir, ch.name)
    if plan.output.traces:
        table = _trace_table(ch, trace, plan.output.channels, stride)
        write_table_atomic(table, t_path, meta)
        del table
    write_table_atomic(_summary_table(plan, ch, metrics), s_path, meta)


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="run", desc="sweep", dynamic_ncols=True,
                disable=not (enabled and sys.stderr.isatty()), smoothing=0.1)


# --- loading ---------------------------------------------------------------------------------

@dataclasses.dataclass
class SweepResult:
    """A finished sweep: `summary` (one row per run), `traces` (long format, or None when not
    loaded / not written), `meta` (config, sweep description, versions). Unpacks as
    `summary, traces = result`."""

    summary: Any
    traces: Any
    meta: dict
    out_dir: Path

    def __iter__(self) -> Iterator:
        return iter((self.summary, self.traces))

    @property
    def axes(self) -> dict[str, Any]:
        return self.meta["sweep"]["axes"]

    def to_xarray(self):
        """The summary as an xarray.Dataset on the grid (mode = "grid", no whole-vector axes):
        one dimension per axis, one variable per metric. Needs xarray (not a dependency)."""
        try:
            import xarray  # noqa: F401
        except ImportError:
            raise ImportError("to_xarray needs xarray: pip install xarray") from None
        if self.meta["sweep"]["mode"] != "grid" or self.meta["sweep"].get("cases"):
            raise ValueError("to_xarray needs a grid sweep (mode = \"grid\", no [[sweep.cases]])")
        dims = []
        for key, a in self.axes.items():
            if len(a["columns"]) != 1:
                raise ValueError(f"axis {key!r} is a whole vector: no grid view")
            dims.append(key)
        metrics = [m for m in METRICS if m in self.summary]
        return self.summary.set_index(dims)[metrics].to_xarray()


def load_sweep(out_dir: str | Path, traces: bool = True, channels: Sequence[str] | None = None,
               run_ids: Sequence[int] | None = None) -> SweepResult:
    """Read a sweep folder. `traces=False` skips the traces; `channels` and `run_ids` select
    columns and runs of them (memory!). If the final files are missing but every chunk file is
    there (a multi-host sweep before `mmauv merge`), the chunks are combined in memory."""
    import pandas as pd

    out_dir = Path(out_dir)
    s_path = out_dir / "summary.parquet"
    if s_path.is_file():
        meta = io.read_parquet_metadata(s_path)
        summary = pd.read_parquet(s_path)
        t_files = [out_dir / "traces.parquet"]
    else:
        manifest = read_manifest(out_dir)
        if manifest is None:
            raise FileNotFoundError(f"{out_dir} holds no sweep (no summary.parquet, no chunks)")
        missing = missing_chunks(out_dir, manifest)
        if missing:
            raise ConfigError(f"{out_dir}: sweep incomplete, {len(missing)} chunks missing "
                              f"(first: {missing[0]}): finish it with --resume")
        meta = _final_meta(manifest)
        variants = manifest["sweep"]["variants"]
        chunks = all_chunks(variants, [v["chunk"] for v in variants])
        summary = pd.concat([pd.read_parquet(_paths(out_dir, c.name)[0]) for c in chunks],
                            ignore_index=True)
        t_files = [_paths(out_dir, c.name)[1] for c in chunks]
    tr = None
    if traces and all(p.is_file() for p in t_files):
        cols = None if channels is None else ["run_id", "t"] + [c for c in channels if c != "t"]
        filters = None if run_ids is None else [("run_id", "in", [int(i) for i in run_ids])]
        tr = pd.concat([pd.read_parquet(p, columns=cols, filters=filters) for p in t_files],
                       ignore_index=True)
    return SweepResult(summary, tr, meta, out_dir)
