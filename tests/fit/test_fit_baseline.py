"""The field's baseline of `mmauv fit` (`fit.baseline`) on synthetic glider logs whose pitch is a
known linear function of the battery position and VBD volume and whose vertical speed is the
steady flight model's at known hd_a, hd_b, hd_c: the regression recovers the pitch law, the
flight model fed the logged pitch predicts the held-out vertical speed and depth, a held-out
pitch offset shows as its rms, the steady samples are the ones the rules name, and a vehicle
without a battery and VBD is skipped with the reason."""
from types import SimpleNamespace

import numpy as np
import pytest

from mmauv_jax.config.loading import config_from_dict
from mmauv_jax.fit.baseline import HD_KEYS, STEADY_S, flight_model_zdot, run_baseline, steady_mask
from mmauv_jax.fit.logs import Log

C0, C1, C2 = 1.5, 20.0, 0.01  # pitch_deg = C0 + C1 battery_x_cm + C2 vbd_cc
PHASES = ((-1.0, -150.0), (-0.8, -130.0), (1.0, 150.0), (0.8, 120.0))  # (battery cm, VBD cc)
DT, PHASE_S = 20.0, 400.0
SPEC = SimpleNamespace(window=(0.0, 1e9))  # logs without a path: every log's window


@pytest.fixture(scope="module")
def glider():
    cfg = config_from_dict({"vehicle": {"preset": "seaglider"}, "scenario": {"reference": "glide"}})
    values = cfg.resolved()
    hd = tuple(values[k] * f for k, f in zip(HD_KEYS, (1.4, 0.7, 1.0)))  # not the preset's
    return cfg, values, hd


def glide_log(name, values, hd, phases=PHASES, pitch_offset=0.0, z0=10.0):
    t = np.arange(0.0, PHASE_S * len(phases), DT)
    k = np.minimum((t // PHASE_S).astype(int), len(phases) - 1)
    bat, vbd = np.array(phases)[k].T
    pitch = C0 + C1 * bat + C2 * vbd + pitch_offset
    zdot = flight_model_zdot(pitch, vbd, values, hd)
    depth = z0 + np.concatenate([[0.0], np.cumsum(0.5 * (zdot[1:] + zdot[:-1]) * DT)])
    return Log(name=name, t=t, channels={"pitch_deg": pitch, "zdot": zdot, "depth_m": depth},
               overrides={}, inputs={"battery_x_cm": bat, "vbd_cc": vbd})


def test_the_baseline_recovers_the_pitch_law_and_predicts_held_out_glides(glider):
    cfg, values, hd = glider
    train = [glide_log("a", values, hd), glide_log("b", values, hd, phases=PHASES[::-1][1:] + PHASES[:1])]
    held = [glide_log("same", values, hd, z0=30.0), glide_log("offset", values, hd, pitch_offset=2.0)]
    assert np.all(np.isfinite(train[0].channels["zdot"]))
    out = run_baseline(cfg, train, held, SPEC)
    coef = out["model"]["pitch_coef"]
    np.testing.assert_allclose([coef["c0_deg"], coef["c1_deg_per_cm"], coef["c2_deg_per_cc"]],
                               [C0, C1, C2], rtol=1e-9)
    same, off = out["held_out"]["same"], out["held_out"]["offset"]
    assert same["rms_pitch_deg"] < 1e-9 and abs(off["rms_pitch_deg"] - 2.0) < 1e-9
    assert same["rms_zdot"] < 2e-4, same  # fed the logged pitch at the regressed hd
    assert same["rms_depth_m"] < 0.5, same  # the integrated vertical speed over 27 min
    assert same["zdot_unsolved"] == 0
    assert out["model"]["steady_samples"] == sum(steady_mask(lg).sum() for lg in train) > 50
    # the regressed hd fit the steady glides far better than the preset's (which made them)
    lg = held[0]
    m = steady_mask(lg)
    err = {name: flight_model_zdot(lg.channels["pitch_deg"][m], lg.inputs["vbd_cc"][m], values, h)
           - lg.channels["zdot"][m] for name, h in
           (("preset", [values[k] for k in HD_KEYS]), ("fit", [out["model"]["hd"][k] for k in HD_KEYS]))}
    assert np.sqrt(np.mean(err["fit"] ** 2)) < 0.02 * np.sqrt(np.mean(err["preset"] ** 2))


def test_steady_samples_follow_the_rules():
    """Steady: at least STEADY_S after a battery or VBD move, deeper than 5 m, pitch still."""
    t = np.arange(0.0, 400.0, 10.0)
    bat = np.where(t < 200.0, -1.0, 1.0)
    depth = np.where(t < 50.0, 2.0, 20.0)
    pitch = np.where(t < 200.0, -20.0, 20.0)
    lg = Log("s", t, {"pitch_deg": pitch, "zdot": 0.1 + 0 * t, "depth_m": depth}, {},
             {"battery_x_cm": bat, "vbd_cc": 0 * t})
    m = steady_mask(lg)
    want = (depth > 5.0) & ((t < 190.0) | (t >= 200.0 + STEADY_S))  # 190: the rate at the jump
    np.testing.assert_array_equal(m, want)


def test_a_vehicle_without_battery_and_vbd_is_skipped_with_the_reason():
    cfg = config_from_dict({"vehicle": {"preset": "remus100"}})
    lg = Log("r", np.arange(3.0), {"pitch_deg": np.zeros(3)}, {})
    out = run_baseline(cfg, [lg], [], SPEC)
    assert "glider" in out["model"]["skipped"] and out["held_out"] == {}


def test_the_flight_models_vertical_speed_is_the_glides_sink_rate(glider):
    """flight_model_zdot's conventions against the solver: net weight -rho g 1e-6 vbd_cc (heavy
    below neutral: a dive sinks, zdot > 0 down) and zdot = U sin(gamma), gamma the glide angle
    below the horizontal (Eriksen et al. 2001)."""
    from mmauv_jax.model.glider import flight_model_solve

    _cfg, values, hd = glider
    rho, g, length = values["environment.rho_w"], values["environment.g"], values["vehicle.length"]
    for pitch, vbd in ((-20.0, -150.0), (25.0, 150.0), (-35.0, -300.0)):
        w_net = -rho * g * vbd * 1e-6
        U, _alpha, gamma = flight_model_solve(w_net, pitch, rho, length, *hd, tol=1e-12)
        zdot = flight_model_zdot(np.array([pitch]), np.array([vbd]), values, hd)[0]
        assert np.sign(zdot) == np.sign(w_net)  # heavy sinks, light rises
        assert abs(zdot - U * np.sin(np.radians(gamma))) < 1e-9
