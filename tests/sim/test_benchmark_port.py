"""The serial NumPy port in benchmarks/ does the same work as the jitted step.

benchmarks/throughput.py divides JAX throughput by the port's steps per second, which is only
a fair ratio if both compute the same thing. Here both run 20 s (2000 steps, float64) and all 27
trace channels must agree to ~1e-9: (1) the baseline manoeuvre with the dive moved to t = 2 s
and the rise to t = 12 s (so that both steps of the reference happen), combined actuation,
pi_sat, forward Euler; (2) moving mass only with a short stroke (the end stops act), ILOS with
kappa = 0.002 and the reference limiter, a current, RK4.
"""
import dataclasses

import jax
import numpy as np
import pytest

from benchmarks import serial_numpy
from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params, replace
from mmauv_jax.sim.single import simulate_jit
from mmauv_jax.sim.trace import TRACE_CHANNELS

BASE = {"scenario.t_dive": 2.0, "scenario.t_rise": 12.0}
CASES = {
    "baseline_euler": ({}, {}),
    "mma_endstop_ilos_rk4": (
        {"vehicle.r_max": 0.02, "control.kappa": 0.002,
         "environment.current_ned": (0.1, 0.05, 0.0)},
        {"actuation": "mma", "depth_law": "ilos", "z_limiter": "reference", "integrator": "rk4"}),
}


@pytest.mark.parametrize("name", list(CASES))
def test_port_matches_jax_step(name):
    changes, opt_changes = CASES[name]
    params = replace(default_params(), **BASE, **changes)
    opts = dataclasses.replace(default_options(t_end=20.0, output_every_s=0.5), **opt_changes)
    trace, _ = simulate_jit(opts)(params)
    trace = jax.device_get(trace)
    ref, model = serial_numpy.simulate(params, opts)
    assert tuple(serial_numpy.CHANNELS) == TRACE_CHANNELS
    for ch in TRACE_CHANNELS:
        a, b = np.asarray(trace[ch], float), ref[ch]
        assert a.shape == b.shape, ch
        scale = max(1.0, float(np.max(np.abs(b))))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * scale, err_msg=f"{name}: {ch}")
    if name.startswith("mma_endstop"):  # the case is meant to exercise the end stops
        assert model.end_stop_hits > 0
