"""Make a reference trajectory of PythonVehicleSimulator's REMUS 100 (a test fixture).

Runs PVS's own `remus100` class and its own `simulate` loop (Euler, dt = 0.02 s) from a
checkout given on the command line; nothing of PVS is copied into this project. Writes a
compressed .npz with t, eta (6), nu (6), u_control (3), u_actual (3) per sample (decimated),
the PVS commit and the exact command.

    python tests/data/make_pvs_fixture.py /path/to/PythonVehicleSimulator \
        --scenario step_input --t-end 200 --every 10 --out tests/data/pvs_remus100_step_input.npz
    python tests/data/make_pvs_fixture.py /path/to/PythonVehicleSimulator \
        --scenario autopilot --depth 30 --heading-deg 50 --rpm 1525 --current-speed 0.5 \
        --current-dir-deg 170 --out tests/data/pvs_remus100_autopilot.npz
    python tests/data/make_pvs_fixture.py /path/to/PythonVehicleSimulator --scenario step_input \
        --current-speed 0.5 --current-dir-deg 170 --out tests/data/pvs_remus100_step_current.npz

Units as PVS: eta = [x, y, z (m), phi, theta, psi (rad)], nu = [u, v, w (m/s), p, q, r (rad/s)],
u = [delta_r, delta_s (rad), n (rpm)]; row k is the state at t = k * dt before step k.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np


def pvs_commit(root: Path) -> str:
    """The git commit of the PVS checkout, or what the caller says it is."""
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run(root: Path, args: argparse.Namespace) -> dict:
    """Run PVS's remus100 through PVS's simulate; returns the fixture's arrays."""
    sys.path.insert(0, str(root / "src"))
    remus_mod = importlib.import_module("python_vehicle_simulator.vehicles.remus100")
    loop = importlib.import_module("python_vehicle_simulator.lib.mainLoop")
    if args.scenario == "step_input":  # PVS's default control; the current acts in dynamics
        vehicle = remus_mod.remus100("stepInput", 0, 0, 0, args.current_speed, args.current_dir_deg)
    else:
        vehicle = remus_mod.remus100("depthHeadingAutopilot", args.depth, args.heading_deg, args.rpm,
                                     args.current_speed, args.current_dir_deg)
    n_steps = int(round(args.t_end / args.dt))
    sim_time, sim_data = loop.simulate(n_steps, args.dt, vehicle)
    keep = slice(0, None, args.every)
    data = sim_data[keep]
    return dict(t=np.arange(n_steps + 1)[keep] * args.dt, eta=data[:, 0:6], nu=data[:, 6:12],
                u_control=data[:, 12:15], u_actual=data[:, 15:18])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pvs", type=Path, help="PythonVehicleSimulator checkout (has src/)")
    ap.add_argument("--scenario", choices=["step_input", "autopilot"], default="step_input")
    ap.add_argument("--dt", type=float, default=0.02)
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--every", type=int, default=10, help="keep every k-th sample")
    ap.add_argument("--depth", type=float, default=30.0, help="autopilot z_d (m)")
    ap.add_argument("--heading-deg", type=float, default=50.0, help="autopilot psi_d (deg)")
    ap.add_argument("--rpm", type=float, default=1525.0, help="autopilot n_d (rpm)")
    ap.add_argument("--current-speed", type=float, default=0.0, help="V_c (m/s)")
    ap.add_argument("--current-dir-deg", type=float, default=0.0, help="beta_c (deg)")
    ap.add_argument("--commit", default=None, help="PVS commit, if the checkout has no .git")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    arrays = run(args.pvs, args)
    command = "python tests/data/make_pvs_fixture.py " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    settings = {k: v for k, v in vars(args).items() if k not in ("pvs", "out", "commit")}
    np.savez_compressed(
        args.out, **arrays,
        pvs_commit=np.array(args.commit or pvs_commit(args.pvs)),
        command=np.array(command), settings=np.array(repr(settings)),
        numpy_version=np.array(np.__version__))
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes, {len(arrays['t'])} rows)")


if __name__ == "__main__":
    main()
