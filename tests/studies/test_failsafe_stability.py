"""Studies beyond the thesis: the s5.5 analytic limits (eq 5.6-5.17, computed and compared with
the printed values; eq 5.16 against the governor) and the linearised stability map."""
import math

import pytest

from mmauv_jax import load_config
from mmauv_jax.control import governor
from mmauv_jax.studies import failsafe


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
