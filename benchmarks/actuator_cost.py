"""What each actuator and sensor model costs per step: the batched rate with ONE model on, against the
ideal-actuator rate and the `act_all` row (every model on), in one process on one device.

    taskset -c 1 chrt -f 10 python benchmarks/actuator_cost.py [--batch 1024] [--t-end 30]
    taskset -c 1 chrt -f 10 python benchmarks/actuator_cost.py --rounds 3   # act_all / ideal only

Each row switches one `Options` switch on (with the limits of throughput.py's ACTUATORS_ON, the
values the `act_all` row uses, one sensor seed per run) and prints M sim-steps/s, its time per
step relative to the ideal row (1.00 = free) and the extra nanoseconds per run-step. ACTUATORS_ON
leaves the IMU drift's and the Gauss-Markov current's sigmas at 0 (inert models, as `act_all` has
them); their rows are repeated with the sigmas of DRAWING ("sigma > 0"), the cost of their draws.
The ideal and all-on rows are measured first and again last (interleaved), so a drift of the load
shows. `--rounds R`: only those two, alternately R times, and their ratio per round (CPU time),
best and median (the pinned interleaved method of benchmarks/RESULTS.md).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import mmauv_jax as mm  # noqa: E402

mm.configure_jax(cpu_devices=1)

import throughput as tp  # noqa: E402

from mmauv_jax.config import params as P  # noqa: E402
from mmauv_jax.config.errors import ConfigError  # noqa: E402
from mmauv_jax.config.options import SWITCHES  # noqa: E402

# switches that need another one on (Options' own check): the row is both, read it against the other's
NEEDS = {"imu_drift": ["sensor_noise"]}
# the ACTUATORS_ON keys each switch reads (the other keys stay at their defaults: model off)
KEYS = {name: [k for k, _ in pairs if k in tp.ACTUATORS_ON] for name, pairs in SWITCHES.items()}
# non-zero sigmas for the models ACTUATORS_ON leaves inert (a current of 0.2 m/s to vary)
DRAWING = {"imu_drift": {"sensors.q_drift_sigma_deg": 0.3, "sensors.u_drift_sigma": 0.01},
           "current_gm": {"environment.current_ned": np.array([0.2, 0.0, 0.0]),
                          "environment.current_speed_sigma": 0.05, "environment.current_dir_sigma_deg": 5.0}}


def run_row(o, p, batch, reps):
    pb = tp.batch_of(p, batch)
    pb = dataclasses.replace(pb, sensors=dataclasses.replace(
        pb.sensors, seed=np.arange(batch, dtype=pb.sensors.seed.dtype)))
    run, _, _ = tp.compile_batched(o, 1, pb)
    wall = tp.median_time(run, reps)
    return batch * o.n_steps / wall, batch * o.n_steps / float(np.median(tp.CPU_TIMES))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--only", nargs="*", default=None, help="switch names (default: all)")
    ap.add_argument("--rounds", type=int, default=0, help="only ideal vs all, alternately, R rounds")
    args = ap.parse_args(argv)
    print(f"machine: {tp.machine()}; commit {tp.commit()}; batch {args.batch}, {args.t_end:g} s, "
          f"{args.dtype}, 1 device", flush=True)
    o = mm.default_options(t_end=args.t_end, dtype=args.dtype)
    p = mm.default_params(o.jnp_dtype)
    names = args.only or list(SWITCHES)
    rows = [("ideal", o, p)]
    rows.append(("all", dataclasses.replace(o, **{n: True for n in SWITCHES}),
                 P.replace(p, **tp.ACTUATORS_ON)))
    if args.rounds:
        ratios = []
        for r in range(args.rounds):
            (_, ideal), (_, all_on) = (run_row(oo, pp, args.batch, args.reps) for _, oo, pp in rows)
            ratios.append(all_on / ideal)
            print(f"round {r + 1}: ideal {ideal / 1e6:.3f}, all {all_on / 1e6:.3f} M steps per CPU-s, "
                  f"all / ideal {ratios[-1]:.3f}", flush=True)
        print(f"all / ideal: best {max(ratios):.3f}, median {float(np.median(ratios)):.3f}")
        return 0
    for name in names:
        on = [name] + NEEDS.get(name, [])
        vals = {k: tp.ACTUATORS_ON[k] for n in on for k in KEYS[n]}
        try:
            oo = dataclasses.replace(o, **{n: True for n in on})
        except ConfigError as e:
            print(f"{name}: skipped ({e})")
            continue
        rows.append(("+".join(on), oo, P.replace(p, **vals) if vals else p))
        if name in DRAWING:
            rows.append(("+".join(on) + " (sigma > 0)", oo, P.replace(p, **vals, **DRAWING[name])))
    rows += [("ideal (again)", o, p), ("all (again)", rows[1][1], rows[1][2])]
    base = None
    print(f"{'model':32s} {'M steps/s':>10s} {'(per CPU-s)':>12s} {'time/ideal':>10s} {'+ns/run-step':>13s}")
    for label, oo, pp in rows:
        rate, cpu_rate = run_row(oo, pp, args.batch, args.reps)
        if base is None:
            base = cpu_rate
        extra = (1.0 / cpu_rate - 1.0 / base) * 1e9
        print(f"{label:32s} {rate / 1e6:10.3f} {cpu_rate / 1e6:12.3f} {base / cpu_rate:10.2f} "
              f"{extra:13.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
