"""The pitch PD dive-plane laws (`control.dive_plane_law` = pd, pd_ff), planes only: a constant
pitch command and the depth step of the baseline manoeuvre.

A PD alone holds a pitch only with the error that makes the moment the restoring forces need
(a steady offset); pd_ff adds that moment (eq 3.27) as feedforward and leaves the PD the rest.
"""
import numpy as np
import pytest

from mmauv_jax import load_config, run_single

PLANES = ['control.actuation="dp"']
PITCH_10 = ['scenario.reference="pitch_const"', "scenario.pitch_cmd_deg=10", "scenario.t_end=60"]
DIVE = ["scenario.t_end=100", "scenario.t_dive=10", "scenario.output_every_s=2"]


def _run(law, scenario):
    trace, m = run_single(load_config(None, PLANES + scenario + [f'control.dive_plane_law="{law}"']))
    assert not m["diverged"], law
    return trace, m


def test_pd_holds_a_constant_pitch_with_an_offset_that_the_feedforward_removes():
    held = {}
    for law in ("pd", "pd_ff"):
        trace, _ = _run(law, PITCH_10)
        settled = trace["t"] >= 50
        last = trace.loc[settled, "theta_deg"]
        assert np.ptp(last) < 0.05, f"{law}: pitch not settled: {last.tolist()}"
        # held by the law, not by the deflection limit (saturated while the speed builds up)
        assert np.all(np.abs(trace.loc[settled, "delta_dp_deg"]) < 40.0), law
        held[law] = last.iloc[-1]
    assert 5.0 < held["pd"] < 9.5  # below the command: the restoring moment needs the error
    assert abs(held["pd_ff"] - 10.0) < 0.5
    assert abs(held["pd_ff"] - 10.0) < 0.25 * abs(held["pd"] - 10.0)


@pytest.mark.parametrize("law,pitch_tol_deg", [("pd", 5.0), ("pd_ff", 1.5)])
def test_pd_laws_dive_to_the_depth_step(law, pitch_tol_deg):
    trace, m = _run(law, DIVE)
    assert trace["z"].iloc[-1] == pytest.approx(10.0, abs=1.0)  # 10 m step at t = 10 s
    late = trace["t"] > 60  # after the dive's transient
    assert np.max(np.abs(trace.loc[late, "theta_deg"] - trace.loc[late, "theta_d_deg"])) < pitch_tol_deg
    assert np.max(np.abs(trace["delta_dp_deg"])) > 5.0  # the planes do the work
