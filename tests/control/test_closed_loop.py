"""The controllers of ch. 3-4 on the baseline manoeuvre (short horizons keep the suite fast)."""
import math

import numpy as np
import pytest

from mmauv_jax import TRACE_CHANNELS, load_config, run_single

SHORT = ["scenario.t_end=160", "scenario.t_dive=10", "scenario.t_rise=100", "scenario.output_every_s=2"]

LAW_CASES = [
    ("sat_p", ["control.K_pz=0.1"]),
    ("atan_p", ["control.K_pz=0.2"]),
    ("theta_max_atan", []),
    ("linear", ["control.K_pz=3"]),
    ("quadratic", ["control.K_pz=3"]),
    ("los", []),
    ("ilos", ["control.kappa=0.002", 'control.z_limiter="reference"', "control.preload=true"]),
    ("ilos", ["control.kappa=0.0001", "control.lookahead=10", 'control.z_integrator="course"']),
    ("pi_sat", ["control.kappa=0.002", 'control.z_limiter="dynamics"']),
]


@pytest.mark.parametrize("law,extra", LAW_CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(LAW_CASES)])
def test_every_depth_law_runs_finite_and_dives(law, extra):
    trace, m = run_single(load_config(None, SHORT + [f'control.depth_law="{law}"'] + extra))
    assert not m["diverged"]
    assert np.all(np.isfinite(trace[list(TRACE_CHANNELS)].to_numpy()))
    # it goes down to the 10 m step and comes back up
    at_depth = trace.loc[trace["t"] == 100, "z"].item()
    assert 7.0 < at_depth < 12.0
    assert abs(trace["z"].iloc[-1]) < 3.0


def test_actuation_modes_all_follow_the_manoeuvre():
    """Thesis Fig 5.1: dive-planes only, MMA only and combined all follow the depth reference."""
    results = {}
    for mode in ("dp", "mma", "combined"):
        trace, m = run_single(load_config(None, SHORT + [f'control.actuation="{mode}"']))
        assert not m["diverged"]
        results[mode] = (trace, m)
        assert trace.loc[trace["t"] == 100, "z"].item() == pytest.approx(10.0, abs=1.0)
    # MMA only never moves the planes; dive-planes only keeps the mass centred
    assert np.all(results["mma"][0]["delta_dp_deg"] == 0.0)
    assert results["dp"][1]["max_abs_r_px"] < 0.2
    # planes-only flying costs plane drag that the MMA avoids (thesis s5.6)
    assert results["dp"][1]["mean_dp_drag"] > 3 * results["combined"][1]["mean_dp_drag"]
    assert results["mma"][1]["mean_dp_drag"] == 0.0


def test_stuck_planes_hold_the_failure_angle_from_the_failure_time():
    trace, m = run_single(load_config(None, SHORT + ["failure.stuck_dp_deg=12", "failure.stuck_from_s=20"]))
    before = trace.loc[trace["t"] < 20, "delta_dp_deg"]
    after = trace.loc[trace["t"] >= 20, "delta_dp_deg"]
    assert np.allclose(after, 12.0)
    assert not np.allclose(before, 12.0)


def test_mass_stays_inside_the_stroke():
    trace, m = run_single(load_config(None, SHORT + ["vehicle.r_max=0.3"]))
    assert m["max_abs_r_px"] <= 0.3 + 1e-12
    assert m["mma_saturated_s"] > 0.0  # the small stroke saturates during the dive


def test_pitch_sine_reference_is_tracked():
    trace, m = run_single(load_config(None, [
        'scenario.reference="pitch_sine"', "scenario.pitch_amp_deg=10", "scenario.pitch_period_s=60",
        "scenario.t_end=120", "vehicle.neutral_buoyancy=true", "scenario.output_every_s=1"]))
    expected = 10 * np.sin(2 * math.pi * trace["t"] / 60)
    np.testing.assert_allclose(trace["theta_d_deg"], expected, atol=1e-9)
    late = trace["t"] > 30
    assert np.max(np.abs(trace.loc[late, "theta_deg"] - trace.loc[late, "theta_d_deg"])) < 3.0


def test_divergence_is_flagged_with_its_time_and_the_run_freezes():
    trace, m = run_single(load_config(None, SHORT + ["scenario.max_speed=0.5"]))
    assert m["diverged"] is True
    assert 0 < m["t_diverged"] < 20
    frozen = trace[trace["t"] > m["t_diverged"] + 1]
    assert np.all(frozen["z"] == frozen["z"].iloc[0])
    assert math.isnan(m["settling_dive_s"])


def test_metrics_are_consistent_with_the_trace():
    trace, m = run_single(load_config(None, SHORT + ["scenario.output_every_s=0.01"]))
    e = trace["e_z"].to_numpy()[:-1]
    assert m["max_abs_e_z"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
    assert m["rms_e_z"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
    assert m["mean_thrust"] == pytest.approx(trace["thrust_N"].to_numpy()[:-1].mean(), rel=1e-9)
    assert m["final_e_z"] == pytest.approx(trace["e_z"].iloc[-1])
    assert m["mma_work"] > 0
    assert 0 < m["settling_dive_s"] < 90
