"""Throughput of the mmauv_jax step against a serial NumPy loop, in ONE process.

    python benchmarks/throughput.py            # the full table (~10-15 min on 2 idle cores)
    python benchmarks/throughput.py --quick    # 60 s horizon everywhere, batches 64 and 1024

What is measured (medians of --reps runs, warm-up excluded, `block_until_ready` before a clock
stops; compile times are `lower().compile()` of the same function, ahead of the timed runs):

* serial NumPy steps/s: benchmarks/serial_numpy.py, the same step one run at a time (checked
  against the JAX step by tests/sim/test_benchmark_port.py);
* JAX single run: `jit(simulate)` over the full horizon (600 s, dt = 0.01, 1 s samples, online
  metrics), steps/s and compile time;
* batched sim-steps/s (runs x steps / wall) of `batch.batched_simulate(opts, n_devices)` at
  each batch size, float64 and float32, on one and two host devices (this script sets
  --xla_force_host_platform_device_count=2 before jax starts). The batch rows use
  --batch-t-end (default 60 s, 6000 steps, so that the table finishes in minutes); a row at the
  full horizon checks that throughput does not depend on it; these batches are B copies of the
  baseline with every parameter leaf a (B,) array (the general case);
* "sweep2": the layout `mmauv sweep` passes, at the largest batch on all devices: a grid of
  control.u_ref x vehicle.m_p, the other leaves the same in every run and passed once
  (`batch.varying_leaves`); it is printed apart from the headline;
* flops per step from XLA's cost analysis of one jitted step, the transcendental ops left in
  the compiled step loop (mmauv_jax/xla/hlo_ops.py; the step's sin/cos/atan2 are mmauv_jax.xla.vmath
  polynomials, so only square roots remain), and the fraction of the machine's flop peak,
  measured here as NumPy's BLAS matrix product (2048^2, both cores: the fastest flops this
  machine does); a chain of sin on both devices with jnp.sin (XLA's libm call) and with
  vmath.sin shows why the step does not use the former;
* peak RSS of this process; float32 vs float64 and Euler vs RK4 over the 600 s baseline;
* "remus": the REMUS 100 (`vehicle.preset = "remus100"`) under PVS's depth-heading autopilot in
  a current, semi-implicit Euler at dt = 0.02 s, --batch-t-end horizon, the largest batch on all
  devices, against its own serial NumPy port (benchmarks/serial_numpy_remus.py, checked by
  tests/sim/test_benchmark_port_remus.py): printed with its ratio to that port;
* "glider": the Seaglider (`vehicle.preset = "seaglider"`) flying its dive cycle
  (`scenario.reference = "glide"`, 30 m target depth, a heading command turned by battery roll),
  dt = 0.05 s, --batch-t-end horizon, the largest batch on all devices; it has no serial port:
  printed with its ratio to the thesis vehicle's "batched" row of the same batch and devices.

The LAST line is the headline: best float64 and float32 sim-steps/s and their ratio to serial.
Numbers depend on the load of the machine: check `uptime` (printed first).
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import serial_numpy  # noqa: E402
import serial_numpy_remus  # noqa: E402
from jax.sharding import Mesh, NamedSharding, PartitionSpec  # noqa: E402

import mmauv_jax as mm  # noqa: E402
from mmauv_jax.config import params as P  # noqa: E402
from mmauv_jax.config.options import SWITCHES  # noqa: E402
from mmauv_jax.sim import rollout  # noqa: E402
from mmauv_jax.sim.batch import batch_size, batched_simulate, varying_leaves  # noqa: E402
from mmauv_jax.xla import hlo_ops, vmath  # noqa: E402

# the "act_all" row: every actuator model and sensor on, with limits the baseline reaches
ACTUATORS_ON = {"vehicle.mma_force_max": 2.0, "vehicle.mma_speed_max": 0.05,
                "vehicle.dp_time_constant": 0.3, "vehicle.dp_rate_max_deg": 20.0,
                "vehicle.thrust_min": -20.0, "vehicle.thrust_max": 20.0,
                "vehicle.thrust_time_constant": 0.5, "sensors.depth_sigma": 0.1,
                "sensors.depth_bias": 0.05, "sensors.pitch_sigma_deg": 0.5, "sensors.pitch_bias_deg": 0.2,
                "sensors.q_sigma_deg": 0.2, "sensors.u_sigma": 0.02, "sensors.depth_drift_sigma": 0.05,
                "sensors.pitch_drift_sigma_deg": 0.2}

# the "remus" row: the REMUS 100 under PVS's depth-heading autopilot in a current (issue 20)
REMUS_SETS = ["vehicle.preset=remus100", "control.depth_law=pvs", "control.heading_law=pvs",
              "scenario.depth_cmd=30", "scenario.heading_cmd_deg=50", "control.rpm=1525",
              "environment.current_speed=0.5", "environment.current_dir_deg=170", "scenario.dt=0.02",
              "scenario.integrator=semi_implicit_euler"]

# the "glider" row: the Seaglider's dive cycle with a heading command (issue 27)
GLIDER_SETS = ["vehicle.preset=seaglider", "scenario.glide_depth=30", "scenario.heading_cmd_deg=60",
               "scenario.dt=0.05"]

CPU_TIMES = []  # process CPU seconds of the last median_time call, per rep


def median_time(fn, reps, warmup=True):
    """Median wall time of fn() over `reps` calls (after one untimed call if `warmup`).

    Also records the process CPU time of each call in CPU_TIMES: on a shared machine the CPU
    time per run (all threads) is a load-independent cost, where wall time is not.
    """
    if warmup:
        jax.block_until_ready(fn())
    ts, cs = [], []
    for _ in range(reps):
        c0, t0 = time.process_time(), time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    CPU_TIMES[:] = cs
    return float(np.median(ts))


def batch_of(params, b):
    return jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (b,) + x.shape), params)


def compile_batched(opts, n_dev, params_b, varying=None):
    """(run, compiled block, compile seconds or None): run() simulates params_b with
    batched_simulate(opts, n_dev, varying=varying), whose block was compiled ahead of time
    (blocks placed on the devices inside run, as in a sweep)."""
    fn = batched_simulate(opts, n_dev, varying=varying)
    key = (opts, n_dev, fn.block_rows(batch_size(params_b))[0], varying)
    t0 = time.perf_counter()
    compiled = fn.compile(params_b)
    # A batch larger than one block is several calls of the block's program, compiled once per
    # block shape (JAX's in-process cache serves the later rows): reported as None ("cached").
    c_s = None if key in _BLOCKS_COMPILED else time.perf_counter() - t0
    _BLOCKS_COMPILED.add(key)
    return (lambda: fn(params_b, call=compiled)), compiled, c_s


_BLOCKS_COMPILED: set = set()


def fmt_compile(seconds) -> str:
    return "cached" if seconds is None else f"{seconds:.2f}s"


def sweep_params(params, b):
    """b runs of a sweep's layout: a grid of control.u_ref (0.5-2 m/s) x vehicle.m_p (0.5-4 kg),
    every other leaf the same in every run (as `mmauv sweep` passes them: sim/batch.py)."""
    pb = batch_of(params, b)
    n_u = 2 ** int(np.ceil(np.log2(b) / 2))
    u = np.repeat(np.linspace(0.5, 2.0, n_u), -(-b // n_u))[:b]
    m = np.tile(np.linspace(0.5, 4.0, -(-b // n_u)), n_u)[:b]
    dt = np.asarray(params.control.u_ref).dtype
    return mm.replace(pb, **{"control.u_ref": u.astype(dt), "vehicle.m_p": m.astype(dt)})


def cpu_ticks():
    """(total, steal) jiffies of all CPUs from /proc/stat (Linux), or None."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return sum(v), v[7]
    except (OSError, ValueError, IndexError):
        return None


# --- machine peak ----------------------------------------------------------------------------
def peak_rates(dtype, n=1 << 16, depth=32, reps=5):
    """Per-second sin evaluations (jnp.sin and vmath.sin) and flops on both host devices.

    One fused elementwise kernel per device evaluates a chain of `depth` sin(y) + 0.5 on n
    elements that stay in cache, so the rate is the arithmetic, not memory.
    Returns wall rates: sin and vsin (evaluations/s), flop (BLAS gemm flop/s).
    """
    n_dev = min(2, len(jax.local_devices()))
    mesh = Mesh(np.array(jax.local_devices()[:n_dev]), ("d",))
    spec = PartitionSpec("d")

    def sin_chain(y):
        for _ in range(depth):
            y = jnp.sin(y) + 0.5
        return y

    def vsin_chain(y):
        for _ in range(depth):
            y = vmath.sin(y) + 0.5
        return y

    out = {}
    x = jax.device_put(jnp.linspace(0.1, 1.0, n * n_dev, dtype=dtype), NamedSharding(mesh, spec))
    for name, f in (("sin", sin_chain), ("vsin", vsin_chain)):
        g = jax.jit(jax.shard_map(f, mesh=mesh, in_specs=spec, out_specs=spec))
        t = median_time(lambda: g(x), reps)
        out[name] = depth * n * n_dev / t
    # flop peak: BLAS gemm reaches the vector FMA units on all cores (XLA's elementwise loops,
    # compiled without unrolling, are latency-bound and would understate it)
    a = np.random.default_rng(0).standard_normal((2048, 2048)).astype(np.dtype(dtype))
    t = median_time(lambda: a @ a, reps)
    out["flop"] = 2.0 * 2048**3 / t
    return out


# --- per-step cost ---------------------------------------------------------------------------
def step_cost(params, opts):
    consts = rollout.prepare(params, opts)
    carry = rollout.initial_carry(params, consts, opts)
    f = jax.jit(lambda cr: rollout.step(cr, params, consts, opts)[0])
    ca = f.lower(carry).compile().cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    return float(ca.get("flops", np.nan)), float(ca.get("transcendentals", np.nan))


def main(argv=None):
    mm.configure_jax(cpu_devices=2)  # first: the CLI's XLA:CPU options, float64, 2 CPU devices
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="60 s horizon, batches 64 and 1024, 1 rep")
    ap.add_argument("--t-end", type=float, default=600.0, help="horizon of the single-run rows, s")
    ap.add_argument("--batch-t-end", type=float, default=60.0, help="horizon of the batch rows, s")
    ap.add_argument("--batches", default="64,1024,4096,16384")
    ap.add_argument("--devices", default="1,2")
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--serial-steps", type=int, default=3000)
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument("--no-remus", action="store_true", help="skip the REMUS 100 row")
    ap.add_argument("--no-glider", action="store_true", help="skip the Seaglider row")
    args = ap.parse_args(argv)
    if args.quick:
        args.t_end, args.batch_t_end, args.batches, args.serial_steps = 60.0, 60.0, "64,1024", 500
    batches = [int(b) for b in args.batches.split(",")]
    devices = [int(d) for d in args.devices.split(",") if int(d) <= len(jax.local_devices())]
    dtypes = args.dtypes.split(",")
    reps = max(1, args.reps)

    print(f"load average: {os.getloadavg()}; jax {jax.__version__}; devices {jax.local_devices()}")
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS')}", flush=True)
    ticks0 = cpu_ticks()
    rows = []

    def row(kind, dtype, ndev, batch, t_end, compile_s, wall, steps):
        rate = steps / wall
        cpu_rate = steps / float(np.median(CPU_TIMES))  # per CPU-second of this process
        rows.append(dict(kind=kind, dtype=dtype, dev=ndev, batch=batch, t_end=t_end,
                         compile_s=compile_s, wall=wall, rate=rate, cpu_rate=cpu_rate))
        print(f"  {kind:8s} {dtype:8s} dev={ndev} B={batch:6d} T={t_end:5.0f}s compile "
              f"{fmt_compile(compile_s):>7s} run {wall:8.3f}s -> {rate / 1e6:8.3f} M steps/s "
              f"({cpu_rate / 1e6:.3f} M per CPU-s)", flush=True)
        return rate

    # serial NumPy
    p64 = mm.default_params()
    o64 = mm.default_options(t_end=args.t_end)
    ts, cs = [], []
    for _ in range(reps):
        c0 = time.process_time()
        ts.append(serial_numpy.time_steps(p64, o64, args.serial_steps))
        cs.append(time.process_time() - c0)
    serial = args.serial_steps / float(np.median(ts))
    serial_cpu = args.serial_steps / float(np.median(cs))
    print(f"serial NumPy: {serial:,.0f} steps/s ({serial_cpu:,.0f} per CPU-s; "
          f"{args.serial_steps} steps, median of {reps})")

    # peak rates
    peaks = {dt: peak_rates(jnp.float64 if dt == "float64" else jnp.float32) for dt in dtypes}
    for dt, pk in peaks.items():
        print(f"peak ({dt}, both cores): {pk['flop'] / 1e9:.2f} G flop/s (BLAS gemm); sin: jnp.sin "
              f"{pk['sin'] / 1e9:.3f} G/s, vmath.sin {pk['vsin'] / 1e9:.3f} G/s "
              f"({pk['vsin'] / pk['sin']:.1f}x)")

    # per-step cost and compiled op counts
    cost = {}
    for dt in dtypes:
        o = mm.default_options(t_end=args.t_end, dtype=dt)
        cost[dt] = step_cost(mm.default_params(o.jnp_dtype), o)
        print(f"cost analysis ({dt}): {cost[dt][0]:.0f} flops, {cost[dt][1]:.0f} transcendentals "
              "(square roots) per step")

    # single run, full horizon
    single = {}
    for dt in dtypes:
        o = mm.default_options(t_end=args.t_end, dtype=dt)
        p = mm.default_params(o.jnp_dtype)
        t0 = time.perf_counter()
        co = jax.jit(functools.partial(rollout.simulate, opts=o)).lower(p).compile()
        c_s = time.perf_counter() - t0
        txt = co.as_text()
        print(f"single ({dt}): step loop transcendentals "
              f"{hlo_ops.transcendentals(hlo_ops.step_loop_counts(txt))}, one kernel: "
              f"{'xla_cpu_small_call' in txt}")
        single[dt] = row("single", dt, 1, 1, args.t_end, c_s, median_time(lambda: co(p), reps),
                         o.n_steps)

    # batches
    for dt in dtypes:
        o = mm.default_options(t_end=args.batch_t_end, dtype=dt)
        p = mm.default_params(o.jnp_dtype)
        for nd in devices:
            for b in batches:
                run, co, c_s = compile_batched(o, nd, batch_of(p, b))
                if b == batches[0] and nd == devices[0]:
                    print(f"batched ({dt}): step loop transcendentals "
                          f"{hlo_ops.transcendentals(hlo_ops.step_loop_counts(co.as_text()))}")
                wall = median_time(run, reps, warmup=b <= 4096)
                row("batched", dt, nd, b, args.batch_t_end, c_s, wall, b * o.n_steps)
        # the full horizon, one batch size: the per-step rate must not depend on the horizon
        if args.batch_t_end != args.t_end and not args.quick:
            o = mm.default_options(t_end=args.t_end, dtype=dt)
            nd, b = max(devices), 1024
            run, _, c_s = compile_batched(o, nd, batch_of(p, b))
            row("batch600", dt, nd, b, args.t_end, c_s, median_time(run, reps),
                b * o.n_steps)
        # a sweep's layout (two parameters vary; the other leaves enter the call once and what
        # depends only on them is one scalar for the batch): what `mmauv sweep` runs
        o = mm.default_options(t_end=args.batch_t_end, dtype=dt)
        nd, b = max(devices), max(batches)
        ps = sweep_params(p, b)
        run, _, c_s = compile_batched(o, nd, ps, varying=varying_leaves(ps))
        row("sweep2", dt, nd, b, args.batch_t_end, c_s, median_time(run, reps, warmup=b <= 4096),
            b * o.n_steps)
        # every actuator limit and all sensor noise on (issue 18), one seed per run: the
        # models' cost per step against the "batched" row of the same batch and devices
        oa = dataclasses.replace(o, **{name: True for name in SWITCHES})
        pa = batch_of(P.replace(p, **ACTUATORS_ON), b)
        pa = dataclasses.replace(pa, sensors=dataclasses.replace(
            pa.sensors, seed=np.arange(b, dtype=pa.sensors.seed.dtype)))
        run, _, c_s = compile_batched(oa, nd, pa)
        row("act_all", dt, nd, b, args.batch_t_end, c_s, median_time(run, reps, warmup=b <= 4096),
            b * o.n_steps)

    # the REMUS 100 under the pvs autopilot against its own serial NumPy port
    remus = None
    if not args.no_remus:
        cfg = mm.load_config(None, REMUS_SETS + [f"scenario.t_end={args.batch_t_end:g}"])
        pr, orr = cfg.params(), cfg.options()
        ts = [serial_numpy_remus.time_steps(pr, orr, args.serial_steps) for _ in range(reps)]
        remus_serial = args.serial_steps / float(np.median(ts))
        nd, b = max(devices), max(batches)
        run, _, c_s = compile_batched(orr, nd, batch_of(pr, b))
        rate = row("remus", "float64", nd, b, args.batch_t_end, c_s,
                   median_time(run, reps, warmup=b <= 4096), b * orr.n_steps)
        remus = (rate, remus_serial)
        print(f"remus: serial NumPy port {remus_serial:,.0f} steps/s; batched {rate / 1e6:.3f} M "
              f"sim-steps/s = {rate / remus_serial:,.0f}x")

    # the Seaglider's dive cycle (no serial port: against the thesis vehicle's batched row)
    if not args.no_glider:
        cfg = mm.load_config(None, GLIDER_SETS + [f"scenario.t_end={args.batch_t_end:g}"])
        pg, og = cfg.params(), cfg.options()
        nd, b = max(devices), max(batches)
        run, _, c_s = compile_batched(og, nd, batch_of(pg, b))
        rate = row("glider", "float64", nd, b, args.batch_t_end, c_s,
                   median_time(run, reps, warmup=b <= 4096), b * og.n_steps)
        thesis = [r["rate"] for r in rows if r["kind"] == "batched" and r["dtype"] == "float64"
                  and r["dev"] == nd and r["batch"] == b]
        if thesis:
            print(f"glider: {rate / 1e6:.3f} M sim-steps/s = {rate / thesis[0]:.2f}x the thesis "
                  "vehicle's batched row")

    # accuracy (600 s baseline): float32 vs float64, Euler vs RK4
    acc = {}
    if not args.no_accuracy:
        def trace(**kw):
            o = mm.default_options(**kw)
            tr, _ = jax.jit(functools.partial(rollout.simulate, opts=o))(mm.default_params(o.jnp_dtype))
            tr = jax.device_get(tr)
            return np.asarray(tr["z"], float), np.asarray(tr["theta_deg"], float)

        z64, th64 = trace()
        z32, th32 = trace(dtype="float32")
        zrk, thrk = trace(integrator="rk4")
        acc = dict(f32=(np.max(np.abs(z32 - z64)), np.max(np.abs(th32 - th64))),
                   rk4=(np.max(np.abs(zrk - z64)), np.max(np.abs(thrk - th64))))

    # table
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print()
    print("| kind | dtype | devices | batch | horizon s | compile s | run s | M sim-steps/s | x serial"
          " | M per CPU-s | flops % peak |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["kind"] == "glider":  # its own model, no serial port: flops not analysed
            print(f"| glider | {r['dtype']} | {r['dev']} | {r['batch']} | {r['t_end']:.0f} | "
                  f"{fmt_compile(r['compile_s'])} | {r['wall']:.3f} | {r['rate'] / 1e6:.3f} | - | "
                  f"{r['cpu_rate'] / 1e6:.3f} | - |")
            continue
        if r["kind"] == "remus":  # its own model: its own serial port, flops not analysed
            print(f"| remus | {r['dtype']} | {r['dev']} | {r['batch']} | {r['t_end']:.0f} | "
                  f"{fmt_compile(r['compile_s'])} | {r['wall']:.3f} | {r['rate'] / 1e6:.3f} | "
                  f"{r['rate'] / remus[1]:,.0f} (vs its port) | {r['cpu_rate'] / 1e6:.3f} | - |")
            continue
        fl, _ = cost[r["dtype"]]
        pk = peaks[r["dtype"]]
        print(f"| {r['kind']} | {r['dtype']} | {r['dev']} | {r['batch']} | {r['t_end']:.0f} | "
              f"{fmt_compile(r['compile_s'])} | {r['wall']:.3f} | {r['rate'] / 1e6:.3f} | "
              f"{r['rate'] / serial:,.0f} | {r['cpu_rate'] / 1e6:.3f} | "
              f"{100 * fl * r['rate'] / pk['flop']:.1f} |")
    print(f"\nserial NumPy: {serial:,.0f} steps/s ({serial_cpu:,.0f} per CPU-s); peak RSS {rss:.0f} MB")
    print("(flops % peak: wall rate x XLA cost-analysis flops per step / BLAS gemm flop rate; the "
          "cost analysis counts every elementwise op, selects and compares included, as a flop)")
    ticks1 = cpu_ticks()
    if ticks0 and ticks1 and ticks1[0] > ticks0[0]:
        # a virtual machine's CPUs can be taken by the host ("steal"): then every rate is low
        print(f"CPU steal by the hypervisor during this run: "
              f"{100 * (ticks1[1] - ticks0[1]) / (ticks1[0] - ticks0[0]):.1f} % of CPU time")
    if acc:
        print(f"float32 vs float64 (600 s baseline, 1 Hz samples): max |dz| = {acc['f32'][0]:.3e} m, "
              f"max |dtheta| = {acc['f32'][1]:.3e} deg")
        print(f"Euler vs RK4 (600 s baseline, float64): max |dz| = {acc['rk4'][0]:.3e} m, "
              f"max |dtheta| = {acc['rk4'][1]:.3e} deg")
    for kind in ("single", "batched"):
        cs_ = [r["compile_s"] for r in rows if r["compile_s"] is not None
               and (r["kind"] == kind or (kind == "batched" and r["kind"] == "batch600"))]
        if cs_:
            print(f"compile ({kind}; trace + lowering + XLA, once per block shape): "
                  f"{min(cs_):.2f}-{max(cs_):.2f} s over {len(cs_)} compiles")
    best = {}
    for dt in dtypes:
        rates = [r["rate"] for r in rows if r["dtype"] == dt and r["batch"] >= 1024
                 and r["kind"] in ("batched", "batch600")]
        best[dt] = max(rates) if rates else float("nan")
    parts = [f"{dt} {best[dt] / 1e6:.2f} M sim-steps/s ({best[dt] / serial:,.0f}x serial NumPy)"
             for dt in dtypes]
    sw = {r["dtype"]: r["rate"] for r in rows if r["kind"] == "sweep2"}
    if sw:
        print("sweep layout (u_ref x m_p vary, the other leaves once per call): " + "; ".join(
            f"{dt} {v / 1e6:.2f} M sim-steps/s ({v / best[dt]:.2f}x the best batch above)"
            for dt, v in sw.items()))
    print("HEADLINE: best " + "; ".join(parts) + f"; serial NumPy {serial:,.0f} steps/s")


if __name__ == "__main__":
    main()
