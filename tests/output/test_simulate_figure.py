"""`mmauv simulate`'s figure: the panels a run's configuration calls for (steering, the REMUS),
read back from the figure's axes, and the REMUS's propeller thrust channel it draws."""
import numpy as np
import pandas as pd
import pytest

import mmauv_jax as mm
from mmauv_jax.cli.simulate import run_title
from mmauv_jax.output import plotting

THESIS = ["Depth", "Pitch", "Moving mass", "Dive-planes", "Thrust and plane drag"]


def _titles(sets):
    return [p[0] for p in plotting.simulate_panels(mm.load_config(None, sets).resolved())]


def test_the_thesis_run_keeps_its_five_panels():
    assert _titles([]) == THESIS
    assert plotting.simulate_panels(mm.load_config(None, []).resolved()) == plotting.SIMULATE_PANELS


@pytest.mark.parametrize("sets", [["vehicle.rudder=true"],
                                  ["vehicle.rudder=true", "control.heading_law=pid"],
                                  ["vehicle.rudder=true", "scenario.reference=zigzag"]])
def test_a_steering_run_adds_track_heading_and_rudder(sets):
    assert _titles(sets) == ["Track (north up)"] + THESIS + ["Heading", "Rudder"]
    heading = plotting.simulate_panels(mm.load_config(None, sets).resolved())[-2]
    drawn = [c for c, _, _ in heading[1]]  # the heading law's demand only where there is a law
    assert drawn == (["psi_deg", "psi_d_deg"] if "control.heading_law=pid" in sets else ["psi_deg"])


def test_the_remus_shows_rpm_and_propeller_thrust_and_hides_its_negligible_mass():
    base = ["vehicle.preset=remus100", "control.depth_law=pvs", "control.heading_law=pvs"]
    titles = _titles(base)
    assert "Moving mass" not in titles and "Dive-planes" not in titles
    assert titles[:3] == ["Track (north up)", "Depth", "Pitch"]
    assert {"Stern planes", "Propeller thrust and plane drag", "Propeller speed"} <= set(titles)
    assert "Moving mass" in _titles(["vehicle.preset=remus100", "vehicle.m_p=1.5"])  # a real mass
    title = run_title(mm.load_config(None, base))
    assert "rpm = 1525" in title and "u_ref" not in title
    assert "u_ref = 1 m/s" in run_title(mm.load_config(None, []))


def test_the_glider_shows_its_battery_buoyancy_and_heading_not_planes_or_thrust():
    sets = ["vehicle.preset=seaglider", "scenario.reference=glide", "scenario.glide_depth=80"]
    panels = plotting.simulate_panels(mm.load_config(None, sets).resolved())
    drawn = {c for p in panels for c, _, _ in p[1]}
    assert {"battery_x_cm", "battery_roll_deg", "vbd_cc", "psi_deg", "zdot"} <= drawn
    assert not drawn & {"delta_dp_deg", "thrust_N", "r_px", "theta_d_deg"}
    title = run_title(mm.load_config(None, sets))
    assert title.startswith("Seaglider, reference glide: dive to 80 m") and "u_ref" not in title


def _drawn(monkeypatch, trace, **kw):
    """The figure time_series_panels draws (captured before it is written)."""
    got = {}
    monkeypatch.setattr(plotting, "save_png", lambda fig, path, top=1.0: got.setdefault("fig", fig))
    plotting.time_series_panels({"run": trace}, "unused.png", **kw)
    return got["fig"]


def _fake_trace(n=11):
    t = np.linspace(0.0, 10.0, n)
    return pd.DataFrame({c: np.sin(t + i) for i, c in enumerate(mm.TRACE_CHANNELS)} | {"t": t})


def test_the_figure_draws_the_track_over_east_and_shares_time_elsewhere(monkeypatch):
    values = mm.load_config(None, ["vehicle.rudder=true", "control.heading_law=los"]).resolved()
    trace = _fake_trace()
    fig = _drawn(monkeypatch, trace, panels=plotting.simulate_panels(values),
                 waypoints=values["scenario.waypoints"])
    axes = fig.axes
    assert [a.get_title() for a in axes] == ["Track (north up)"] + THESIS + ["Heading", "Rudder"]
    track = axes[0]
    assert track.get_xlabel() == "east y [m]" and track.get_ylabel() == "north x [m]"
    line = track.get_lines()[0]  # north up: y_n across, x_n up
    np.testing.assert_array_equal(line.get_xdata(), trace["y_n"])
    np.testing.assert_array_equal(line.get_ydata(), trace["x_n"])
    assert [ln.get_label() for ln in track.get_lines()] == ["track", "waypoints"]
    assert axes[-1].get_xlabel() == "time t [s]"
    assert all(a.get_shared_x_axes().joined(a, axes[-1]) for a in axes[1:])
    assert not track.get_shared_x_axes().joined(track, axes[-1])
    assert [ln.get_label() for ln in axes[-1].get_lines()] == ["delta_r (> 0: tail to starboard)"]


def test_the_remus_trace_carries_its_propeller_thrust():
    """thrust_N of a REMUS is (1 - t) rho D^4 K_T(J_a) n^2, K_T linear in J_a = w_f U / (n D)
    (Fossen 2021 s9.1), from the trace's own rpm and speed; the thesis vehicle's is its F_u."""
    cfg = mm.load_config(None, ["vehicle.preset=remus100", "control.depth_law=pvs",
                                "control.heading_law=pvs", "scenario.t_end=8", "scenario.dt=0.02",
                                "scenario.depth_cmd=5"])
    trace, _ = mm.run_single(cfg)
    v = cfg.resolved()
    n = trace["rpm"].to_numpy() / 60.0
    U = np.sqrt(trace["u"] ** 2 + trace["v"] ** 2 + trace["w"] ** 2).to_numpy()
    d = v["vehicle.prop_diameter"]
    with np.errstate(divide="ignore", invalid="ignore"):
        ja = np.where(n > 0, v["vehicle.prop_wake_factor"] * U / (n * d), 0.0)
    kt = v["vehicle.prop_KT0"] + (v["vehicle.prop_KT_max"] - v["vehicle.prop_KT0"]) * ja / v["vehicle.prop_Ja_max"]
    want = (1 - v["vehicle.prop_thrust_deduction"]) * v["environment.rho_w"] * d**4 * kt * n * np.abs(n)
    assert trace["rpm"].iloc[-1] > 1000 and want[-1] > 10.0
    np.testing.assert_allclose(trace["thrust_N"], want, rtol=1e-9, atol=1e-12)
