"""Beyond the thesis: s5.5 analytic limits, weighted allocation, MMA pitch feedback, failsafe
governor, and the linearised stability map."""
import math

import numpy as np
import pytest

from mmauv_jax import load_config, run_single
from mmauv_jax.control import allocation, governor
from mmauv_jax.studies import failsafe

SHORT = ["scenario.t_end=160", "scenario.t_dive=10", "scenario.t_rise=100", "scenario.output_every_s=2"]


def test_section_5_5_numbers_are_computed_and_compared():
    rows = {(r["equation"], r["quantity"][:20]): r for r in failsafe.thesis_values(load_config(None).resolved())}
    by_eq = {}
    for (eq, _), r in rows.items():
        by_eq.setdefault(eq, []).append(r)
    assert by_eq["5.7"][0]["computed_unit_arm"] == pytest.approx(39.91, rel=1e-3)
    assert by_eq["5.8"][0]["computed_unit_arm"] == pytest.approx(2.033, rel=1e-3)
    assert all(r["reproduced"] for r in by_eq["5.12"])
    # the printed 0.6216 comes from eq 5.9 as printed (r delta / 2.033), not from eq 5.6
    assert not by_eq["5.10"][0]["reproduced"]
    assert by_eq["5.9 (as printed)"][0]["reproduced"]
    assert not by_eq["5.17"][0]["reproduced"]


def test_speed_limit_of_eq_5_16_and_the_governor_agree():
    d = math.radians(10.0)
    u = failsafe.speed_limit(d, 0.0, 1.1, rho=997.0, A_dp=0.1, C_dp=0.4, r_dp=-1.01, m_p=1.0,
                             m_v=80.0, r_max=1.01, r_bg_z=0.05, g=9.81)
    expected = math.sqrt(2 * 1.0 * 9.81 * 1.01 / (997 * 1.1**2 * 0.1 * 0.4 * d * 1.01))
    assert float(u) == pytest.approx(expected, rel=1e-12)
    gov = governor.governed_speed(5.0, d, 1.1, 1.0, 9.81, 1.01, 997.0, 0.1, 0.4, -1.01)
    assert float(gov) == pytest.approx(expected, rel=1e-12)
    assert float(governor.governed_speed(0.5, d, 1.1, 1.0, 9.81, 1.01, 997.0, 0.1, 0.4, -1.01)) == 0.5
    assert float(governor.governed_speed(5.0, 0.0, 1.1, 1.0, 9.81, 1.01, 997.0, 0.1, 0.4, -1.01)) == 5.0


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


def test_stability_map_finds_the_speed_boundary():
    from mmauv_jax.studies.stability import stability_map

    df = stability_map(load_config(None), [0.5, 2.0], ("combined",), settle_s=150.0)
    slow, fast = df.iloc[0], df.iloc[1]
    assert slow.trim_found and fast.trim_found
    assert slow.max_real < 0 < fast.max_real
    assert fast.frequency > 0.3  # an oscillatory pitch/heave mode
    assert "H_y" in fast["mode"]
    assert fast.trim_u == pytest.approx(2.0, abs=1e-6)
    # the fin-less hull's sway/yaw block diverges at any speed (not excited in symmetric runs)
    assert slow.lateral_max_real > 0
