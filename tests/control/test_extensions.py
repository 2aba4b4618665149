"""Beyond the thesis, in the controller: weighted allocation (MMA pitch feedback) and the failsafe
governor (the s5.5 analytic limits and the stability map: tests/studies/test_failsafe_stability.py)."""
import math

import numpy as np
import pytest

from mmauv_jax import load_config, run_single
from mmauv_jax.control import allocation, governor

SHORT = ["scenario.t_end=160", "scenario.t_dive=10", "scenario.t_rise=100", "scenario.output_every_s=2"]


def test_allocation_respects_both_saturations_and_hands_back_the_rest():
    tau_mma, tau_dp = allocation.allocate(10.0, 0.5, 3.0, 100.0)
    assert (float(tau_mma), float(tau_dp)) == (3.0, 7.0)
    tau_mma, tau_dp = allocation.allocate(10.0, 0.1, 3.0, 4.0)  # planes saturate: mass takes more
    assert (float(tau_mma), float(tau_dp)) == (3.0, 4.0)
    tau_mma, tau_dp = allocation.allocate(-2.0, 0.25, 3.0, 4.0)
    assert float(tau_mma) == pytest.approx(-0.5) and float(tau_dp) == pytest.approx(-1.5)
    assert float(allocation.mma_weight(0.0, 1.5)) == 1.0
    assert float(allocation.mma_weight(1.5**2, 1.5)) == 0.5


@pytest.mark.parametrize("mode", ["combined", "mma"])
def test_allocation_pitch_law_follows_the_manoeuvre(mode):
    trace, m = run_single(load_config(None, SHORT + ['control.pitch_law="allocation"',
                                                     f'control.actuation="{mode}"']))
    assert not m["diverged"]
    assert trace.loc[trace["t"] == 100, "z"].item() == pytest.approx(10.0, abs=1.5)
    if mode == "mma":
        assert np.all(trace["delta_dp_deg"] == 0.0)


def test_governor_slows_down_only_after_the_failure():
    base = SHORT + ['control.actuation="mma"', "failure.stuck_dp_deg=30", "failure.stuck_from_s=40"]
    trace, m = run_single(load_config(None, base + ["control.governor=true"]))
    # eq 5.16 with half the stroke kept for manoeuvring (control.governor_reserve = 0.5)
    u_max = float(governor.governed_speed(1.0, math.radians(30), 1.1, 1.0, 9.81, 1.01, 997.0, 0.1,
                                          0.4, -1.01, reserve=0.5))
    assert u_max < 0.7
    free, m_free = run_single(load_config(None, base))
    before = trace["t"] < 40
    np.testing.assert_array_equal(trace.loc[before, "u"], free.loc[before, "u"])
    assert trace["u"].iloc[-1] == pytest.approx(u_max, abs=0.03)
    assert free["u"].iloc[-1] == pytest.approx(1.0, abs=0.03)
    assert m["rms_e_z"] < m_free["rms_e_z"]
