"""The plant integrators of the real step (`scenario.integrator`): their order of convergence.

The controls are held over each step (zero-order hold), so a closed loop converges at first
order in dt whatever the integrator. This case makes them constant, so that the order measured
is the integrator's: manual thrust and plane angle, and gravity and the mass PD made negligible
(environment.g and control.omega_mma = 1e-12: the mass force of eq 3.19 is ~0). 3 s from rest:
the free mass reaches no end stop.
"""
import math

import numpy as np
import pytest

from mmauv_jax import load_config, run_single

OPEN_LOOP = ['control.actuation="manual"', "manual.thrust=15", "manual.delta_dp_deg=5",
             "manual.r_px=0.3", "environment.g=1e-12", "control.omega_mma=1e-12",
             "scenario.t_end=3", "scenario.output_every_s=1"]
STATE = ["x_n", "z", "theta_deg", "u", "w", "q", "r_px", "v_px"]
DT = 0.05


def _trace(integrator, dt):
    trace, m = run_single(load_config(None, OPEN_LOOP + [f'scenario.integrator="{integrator}"',
                                                         f"scenario.dt={dt}"]))
    assert not m["diverged"]
    return trace[STATE].to_numpy()


@pytest.fixture(scope="module")
def reference():
    return _trace("rk4", DT / 16)


@pytest.mark.parametrize("integrator,order", [("rk4", 4), ("euler", 1)])
def test_halving_dt_shows_the_integrators_order(reference, integrator, order):
    scale = np.maximum(np.max(np.abs(reference), axis=0), 1e-3)
    err = [np.max(np.abs(_trace(integrator, dt) - reference) / scale) for dt in (DT, DT / 2)]
    observed = math.log2(err[0] / err[1])
    assert abs(observed - order) < (0.7 if order == 4 else 0.1), (
        f"{integrator}: errors {err[0]:.3g} -> {err[1]:.3g} when dt is halved: order {observed:.2f}, "
        f"expected {order}")
    if integrator == "rk4":
        assert err[1] < 1e-6  # Euler: ~1e-2
