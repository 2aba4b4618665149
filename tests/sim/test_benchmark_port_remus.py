"""The serial NumPy port of the REMUS step (benchmarks/serial_numpy_remus.py) does the same work
as the jitted step: the "remus" row of benchmarks/throughput.py divides by its steps per second.
Both run the pvs autopilot on the REMUS 100 in a current for 20 s (1000 steps, float64)."""
import jax
import numpy as np

import mmauv_jax as mm
from benchmarks import serial_numpy_remus

SETS = ["vehicle.preset=remus100", "control.depth_law=pvs", "control.heading_law=pvs",
        "scenario.depth_cmd=10", "scenario.heading_cmd_deg=-60", "environment.current_speed=0.3",
        "environment.current_dir_deg=40", "scenario.dt=0.02", "scenario.t_end=20",
        "scenario.output_every_s=0.02", "scenario.integrator=semi_implicit_euler", "vehicle.m_p=0.5"]
R = np.pi / 180.0


def test_remus_port_matches_jax_step():
    cfg = mm.load_config(None, SETS)
    params, opts = cfg.params(), cfg.options()
    tr = jax.device_get(mm.simulate_jit(opts)(params)[0])
    ref = serial_numpy_remus.simulate(params, opts)
    ours = {"x_n": tr["x_n"], "y_n": tr["y_n"], "z": tr["z"], "phi": tr["phi_deg"] * R,
            "theta": tr["theta_deg"] * R, "psi": tr["psi_deg"] * R, "u": tr["u"], "v": tr["v"],
            "w": tr["w"], "p": tr["p"], "q": tr["q"], "r": tr["r"],
            "delta_r": -tr["delta_rudder_deg"] * R, "delta_s": -tr["delta_dp_deg"] * R, "rpm": tr["rpm"]}
    assert np.ptp(ref["psi"]) > 0.1 and np.ptp(ref["z"]) > 0.5  # it turns and dives
    for k, v in ours.items():
        np.testing.assert_allclose(v, ref[k], rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(ref[k]))),
                                   err_msg=k)
