"""Make tests/data/pvs_autopilot_law.npz: test vectors of PythonVehicleSimulator's REMUS 100
depth-heading autopilot (its inputs, states before and after, output), recorded along its own
closed-loop run in a current, for tests/control/test_pvs_autopilot.py (no PVS, no network).

Usage (PVS unpacked from github.com/cybergalactic/PythonVehicleSimulator, commit
c717e073d7a839dcb5956cf20c595132f1fa249a):

    python tests/data/make_pvs_fixture_autopilot.py --pvs /work/pvs/src

It runs PVS's own `remus100('depthHeadingAutopilot', z, psi, rpm, V_c, beta_c)`, its
`depthHeadingAutopilot`, `dynamics` and `attitudeEuler` in the order of PVS's
`mainLoop.simulate` (control from the state at t_k, then nu, then eta with the new nu) and stores
`law` every `--law-every` steps: the autopilot's inputs (eta, nu), its states before and after
the call, and its output u_control (columns in `meta`). The whole trajectory is
tests/data/pvs_remus100_autopilot.npz (tests/data/make_pvs_fixture.py).
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

COMMIT = "c717e073d7a839dcb5956cf20c595132f1fa249a"
STATE_NAMES = ("z_d", "z_int", "theta_int", "psi_d", "r_d", "a_d", "e_psi_int")


def autopilot_state(v) -> list[float]:
    return [float(getattr(v, n)) for n in STATE_NAMES]


def run(pvs_src, z_cmd, psi_cmd_deg, rpm, v_c, beta_c_deg, dt, n_steps, law_every):
    sys.path.insert(0, pvs_src)
    from python_vehicle_simulator.lib.gnc import attitudeEuler
    from python_vehicle_simulator.vehicles.remus100 import remus100

    v = remus100("depthHeadingAutopilot", z_cmd, psi_cmd_deg, rpm, v_c, beta_c_deg)
    eta = np.zeros(6)
    nu = np.array(v.nu, float)
    u_actual = np.array(v.u_actual, float)
    law = []
    for i in range(n_steps + 1):
        eta_in, nu_in, before = eta.copy(), nu.copy(), autopilot_state(v)
        u_control = np.array(v.depthHeadingAutopilot(eta.copy(), nu.copy(), dt), float)
        if i % law_every == 0:
            law.append(np.concatenate([eta_in, nu_in, before, autopilot_state(v), u_control]))
        nu, u_actual = v.dynamics(eta.copy(), nu.copy(), u_actual.copy(), u_control, dt)
        nu, u_actual = np.array(nu, float), np.array(u_actual, float)
        eta = np.array(attitudeEuler(eta.copy(), nu, dt), float)
    return np.array(law)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pvs", required=True, help="PVS's src folder (holds python_vehicle_simulator)")
    ap.add_argument("--out", default="tests/data/pvs_autopilot_law.npz")
    ap.add_argument("--z", type=float, default=30.0, help="depth command, m")
    ap.add_argument("--psi", type=float, default=50.0, help="heading command, deg")
    ap.add_argument("--rpm", type=float, default=1525.0)
    ap.add_argument("--vc", type=float, default=0.5, help="current speed V_c, m/s")
    ap.add_argument("--beta", type=float, default=170.0, help="current direction beta_c, deg")
    ap.add_argument("--dt", type=float, default=0.02)
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--law-every", type=int, default=25)
    a = ap.parse_args(argv)
    law = run(a.pvs, a.z, a.psi, a.rpm, a.vc, a.beta, a.dt, a.steps, a.law_every)
    meta = dict(source="github.com/cybergalactic/PythonVehicleSimulator", commit=COMMIT,
                command="python tests/data/make_pvs_fixture_autopilot.py " + " ".join(
                    (argv if argv is not None else sys.argv[1:])),
                z_cmd=a.z, psi_cmd_deg=a.psi, rpm=a.rpm, V_c=a.vc, beta_c_deg=a.beta, dt=a.dt,
                steps=a.steps, law_every=a.law_every,
                law_columns=[f"eta{i}" for i in range(6)] + [f"nu{i}" for i in range(6)]
                + [n + "_before" for n in STATE_NAMES] + [n + "_after" for n in STATE_NAMES]
                + ["delta_r_c", "delta_s_c", "n_c"])
    np.savez_compressed(a.out, law=law, meta=json.dumps(meta))
    print(f"{a.out}: law {law.shape}")


if __name__ == "__main__":
    main()
