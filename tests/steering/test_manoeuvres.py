"""Standard manoeuvres (control/manoeuvres.py): turning circle, zig-zag, survey, and their figures."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params, replace
from mmauv_jax.model import dynamics as dyn
from mmauv_jax.sim.metrics import METRICS
from mmauv_jax.sim.single import simulate_jit

LEVEL = {"scenario.z_step": 0.0, "scenario.t_manoeuvre": 40.0}
NEW = ("advance_m", "transfer_m", "tactical_diameter_m", "overshoot1_deg", "overshoot2_deg",
       "track_error_rms_m", "track_error_max_m")


def _run(opts, **changes):
    p = replace(default_params(), **{**LEVEL, **changes})
    tr, m = simulate_jit(opts)(p)
    return p, {k: np.asarray(v) for k, v in tr.items()}, {k: np.asarray(v) for k, v in m.items()}


@pytest.fixture(scope="module")
def turn():
    return _run(default_options(t_end=130.0, rudder=True, reference="turning_circle"))


def _sway_yaw_rows(p, s, v, r):
    """P_v,y' and H_z' (eq 2.39-2.40, whole-body rows: no rail or mass force in them) of the
    state of sample s with sway v and yaw rate r, from the model's force functions."""
    c = dyn.plant_constants(p)
    d2r = np.pi / 180.0
    eta = (s["x_n"], s["y_n"], s["z"], s["phi_deg"] * d2r, s["theta_deg"] * d2r, s["psi_deg"] * d2r)
    x = dyn.state_from_velocities(c, (s["v_px"], 0.0, 0.0), (s["u"], v, s["w"]), (s["p"], s["q"], r),
                                  s["r_px"], eta)
    m = dyn.measure(c, x)
    u = dyn.Controls((0.0, 0.0, 0.0), s["thrust_N"], s["delta_dp_deg"] * d2r, s["delta_rudder_deg"] * d2r)
    pd = dyn.momentum_rates_free(c, x, dyn.forces(c, x, m, u))
    return jnp.stack([pd[4], pd[8]])


def test_turning_circle_steady_yaw_rate_against_its_force_balance(turn):
    """At the end of the turn r = the commanded 5 deg/s, and (v, r) solve the steady sway and yaw
    equations (P_v,y' = H_z' = 0) at the rudder angle, speed and attitude the run reached."""
    p, tr, m = turn
    s = {k: float(v[-1]) for k, v in tr.items()}
    assert s["r"] == pytest.approx(np.deg2rad(5.0), rel=1e-3)
    # Newton on the two rows from a straight-running guess, jacobian by jax
    f = lambda vr: _sway_yaw_rows(p, s, vr[0], vr[1])  # noqa: E731
    newton = jax.jit(lambda vr: vr - jnp.linalg.solve(jax.jacfwd(f)(vr), f(vr)))  # one compile, not 30 eager
    vr = jnp.array([0.0, 0.05])
    for _ in range(30):
        vr = newton(vr)
    assert float(jnp.max(jnp.abs(f(vr)))) < 1e-9
    assert float(vr[1]) == pytest.approx(s["r"], rel=2e-3)
    assert float(vr[0]) == pytest.approx(s["v"], rel=2e-2)
    assert s["v"] < 0.0 < s["delta_rudder_deg"]  # outward sideslip, counter-rudder (unstable hull)


def test_turning_circle_figures_from_the_track(turn):
    """advance, transfer at 90 deg and the tactical diameter at 180 deg of heading change, from the
    1 s samples (interpolated) agree with the per-step metrics; the other figures are NaN."""
    _, tr, m = turn
    go = tr["t"] >= LEVEL["scenario.t_manoeuvre"]
    i0 = np.argmax(go)
    x, y, dpsi = tr["x_n"] - tr["x_n"][i0], tr["y_n"] - tr["y_n"][i0], tr["psi_deg"] - tr["psi_deg"][i0]
    at = lambda a, ch: float(np.interp(a, dpsi[go], ch[go]))  # noqa: E731
    assert float(m["advance_m"]) == pytest.approx(at(90.0, x), abs=0.05)
    assert float(m["transfer_m"]) == pytest.approx(at(90.0, y), abs=0.05)
    assert float(m["tactical_diameter_m"]) == pytest.approx(at(180.0, y), abs=0.05)
    assert 10.0 < float(m["tactical_diameter_m"]) < 30.0
    for k in NEW[3:]:
        assert np.isnan(m[k])


def test_zigzag_overshoots_from_the_track():
    """The first overshoot is the heading beyond +10 deg after the first reversal, the second the
    heading beyond -10 deg after the second; both from 0.1 s samples."""
    _, tr, m = _run(default_options(t_end=100.0, rudder=True, reference="zigzag", output_every_s=0.1))
    psi = tr["psi_deg"]
    k1 = np.argmax(psi >= 10.0)  # first reversal
    k2 = k1 + np.argmax(psi[k1:] <= -10.0)  # second
    k3 = k2 + np.argmax(psi[k2:] >= 10.0)
    assert 0 < k1 < k2 < k3
    assert float(m["overshoot1_deg"]) == pytest.approx(psi[k1:k2].max() - 10.0, abs=0.03)
    assert float(m["overshoot2_deg"]) == pytest.approx(-psi[k2:k3].min() - 10.0, abs=0.03)
    assert 0.0 < float(m["overshoot1_deg"]) < 5.0 and not bool(m["diverged"])
    assert np.isnan(m["advance_m"]) and np.isnan(m["track_error_rms_m"])


def test_survey_follows_the_legs_in_depth():
    """A yo-yo survey: ilos along two legs, the depth reference from 0 to 4 m along the first and
    back to 0 along the second; the 3-D track error is small on the far part of each leg."""
    wps = ((0.0, 0.0, 0.0), (80.0, 0.0, 4.0), (80.0, 40.0, 0.0))
    _, tr, m = _run(default_options(t_end=140.0, rudder=True, heading_law="ilos", reference="survey",
                                    waypoints=wps))
    on_leg1 = (tr["x_n"] > 40.0) & (tr["x_n"] < 74.0)  # before the switch, wp_accept = 5 m ahead
    np.testing.assert_allclose(tr["z_ref"][on_leg1], 4.0 * tr["x_n"][on_leg1] / 80.0, atol=1e-6)
    assert float(m["track_error_max_m"]) < 6.0 and 0.0 < float(m["track_error_rms_m"]) < 2.0
    assert abs(tr["y_n"][-1] - 40.0) < 20.0 and abs(tr["x_n"][-1] - 80.0) < 1.0
    assert np.isnan(m["overshoot1_deg"])


def test_manoeuvre_metrics_are_nan_for_the_thesis_reference():
    _, _, m = _run(default_options(t_end=20.0))  # 20 s: the program of other default-config tests
    assert set(NEW) <= set(METRICS)
    for k in NEW:
        assert np.isnan(m[k])


@pytest.mark.parametrize("toml, key", [
    ("[scenario]\nreference = \"turning_circle\"\n", "vehicle.rudder"),
    ("[vehicle]\nrudder = true\n[control]\nheading_law = \"pid\"\n[scenario]\nreference = \"zigzag\"\n",
     "control.heading_law"),
    ("[vehicle]\nrudder = true\n[scenario]\nreference = \"survey\"\n", "control.heading_law"),
    ("[vehicle]\nrudder = true\n[scenario]\nreference = \"zigzag\"\nzigzag_heading_deg = 0.0\n",
     "scenario.zigzag_heading_deg"),
])
def test_bad_manoeuvre_input_exits_2(tmp_path, capsys, toml, key):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert key in capsys.readouterr().err
