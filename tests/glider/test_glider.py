"""The Seaglider preset: the simulated steady glide against the flight model's steady solution
(Eriksen et al. 2001), the dive cycle's actuators, the preset's numbers and bad input."""
import math

import jax
import numpy as np
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config import presets
from mmauv_jax.config.loading import load_config
from mmauv_jax.model import glider, remus100
from mmauv_jax.sim.rollout import simulate

SIMULATE = jax.jit(simulate, static_argnums=1)  # one compile per Options across the tests
STEADY = ("scenario.dt=0.05", "scenario.t_end=1200", "scenario.output_every_s=100",
          "control.glide_roll_gain=0")


def steady_run(battery_cm, vbd_cc):
    """A glide with constant battery position and VBD (no apogee: the dive starts at the surface
    with the target at 10 km; the climb starts at 3 km below a 1 km target)."""
    dive = vbd_cc < 0
    sets = ["vehicle.preset=seaglider", *STEADY, f"control.battery_dive_cm={battery_cm}",
            f"control.battery_climb_cm={battery_cm}", f"control.vbd_dive_cc={vbd_cc}",
            f"control.vbd_climb_cc={vbd_cc}", f"scenario.glide_depth={1e4 if dive else 1e3}",
            f"scenario.z0={0 if dive else 3e3}"]
    cfg = load_config(None, sets)
    trace, met = SIMULATE(cfg.params(), cfg.options())
    return cfg, {k: np.asarray(v) for k, v in trace.items()}, met


def independent_steady(values, battery_x, vbd_cc):
    """The steady straight glide solved from the equations by Newton's method on (u, w, theta):
    Eriksen's lift and drag at CO + r_bl, the weights, the VBD's buoyancy, the Munk moment.
    Written here from the equations, apart from model/glider.py and the time integration."""
    g, rho = values["environment.g"], values["environment.rho_w"]
    m_v, m_p, e = values["vehicle.m_v"], values["vehicle.m_p"], values["vehicle.battery_offset"]
    zg, xl = values["vehicle.r_bg"][2], values["vehicle.r_bl"][0]
    l2 = values["vehicle.length"] ** 2
    a, b, c = values["vehicle.hd_a"], values["vehicle.hd_b"], values["vehicle.hd_c"]
    munk = values["vehicle.Z_wdot"] - values["vehicle.X_udot"]
    w_net = -rho * g * vbd_cc * 1e-6

    def residual(s):
        u, w, th = s
        U2 = u * u + w * w
        q = 0.5 * rho * U2
        al = math.atan2(w, u)
        ad = math.degrees(al)
        lift, drag = q * l2 * a * ad, q * l2 * (b * q**-0.25 + c * ad * ad)
        fx = -drag * math.cos(al) + lift * math.sin(al)
        fz = -drag * math.sin(al) - lift * math.cos(al)
        # net weight along the down axis (-sin th, 0, cos th)
        rx, rz = fx - w_net * math.sin(th), fz + w_net * math.cos(th)
        my = (-xl * fz + munk * u * w - g * (m_v * zg + m_p * e) * math.sin(th)
              - g * m_p * battery_x * math.cos(th))
        return np.array([rx, rz, my])

    s = np.array([0.3, 0.02 * np.sign(w_net), -np.sign(w_net) * 0.3])
    for _ in range(60):
        r = residual(s)
        jac = np.empty((3, 3))
        for i in range(3):
            h = 1e-7 * max(1.0, abs(s[i]))
            d = np.zeros(3)
            d[i] = h
            jac[:, i] = (residual(s + d) - residual(s - d)) / (2 * h)
        s = s - np.linalg.solve(jac, r)
    u, w, th = s
    U = math.hypot(u, w)
    alpha = math.degrees(math.atan2(w, u))
    return U, alpha, alpha - math.degrees(th), math.degrees(th)


@pytest.mark.parametrize("battery_cm, vbd_cc", [
    (0.9, -146.6), (0.5, -100.0), (1.5, -250.0),  # dives
    (-0.8, 146.6), (-1.5, 250.0),  # climbs
])
def test_steady_glide_equals_the_flight_models_steady_solution(battery_cm, vbd_cc):
    cfg, tr, met = steady_run(battery_cm, vbd_cc)
    assert not bool(met["diverged"])
    # steady: the last two samples (100 s apart) agree
    for ch in ("U_r", "zdot", "theta_deg", "u", "w"):
        assert abs(tr[ch][-1] - tr[ch][-2]) < 1e-9 * max(1.0, abs(tr[ch][-1])), ch
    U = float(tr["U_r"][-1])
    gamma = math.degrees(math.asin(float(tr["zdot"][-1]) / U))
    alpha = math.degrees(math.atan2(float(tr["w"][-1]), float(tr["u"][-1])))
    pitch = float(tr["theta_deg"][-1])
    assert float(tr["battery_x_cm"][-1]) == pytest.approx(battery_cm, abs=1e-9)
    assert float(tr["vbd_cc"][-1]) == vbd_cc
    # the full steady solution (pitch from the moment balance), independent of the plant code
    ref = independent_steady(cfg.values, 0.01 * battery_cm, vbd_cc)
    assert (U, alpha, gamma, pitch) == pytest.approx(ref, rel=1e-6, abs=1e-8)
    # Eriksen's flight-model iteration at the simulated pitch and the VBD's buoyancy
    v = cfg.values
    w_net = -v["environment.rho_w"] * v["environment.g"] * vbd_cc * 1e-6
    fm = glider.flight_model_solve(w_net, pitch, v["environment.rho_w"], v["vehicle.length"],
                                   v["vehicle.hd_a"], v["vehicle.hd_b"], v["vehicle.hd_c"])
    assert (U, alpha, gamma) == pytest.approx(fm, rel=1e-6)
    # and the study's solver agrees with the independent one
    assert glider.steady_glide(v, 0.01 * battery_cm, vbd_cc) == pytest.approx(ref, rel=1e-9)
    # a dive goes down nose-down, a climb up nose-up
    assert np.sign(gamma) == np.sign(-vbd_cc) == -np.sign(pitch)


def test_dive_cycle_turns_at_apogee_and_surface_within_the_actuator_rates():
    cfg = load_config(None, ["vehicle.preset=seaglider", "scenario.dt=0.05", "scenario.t_end=1500",
                             "scenario.output_every_s=1", "scenario.glide_depth=40",
                             "scenario.heading_cmd_deg=60"])
    trace, met = SIMULATE(cfg.params(), cfg.options())
    tr = {k: np.asarray(v) for k, v in trace.items()}
    assert not bool(met["diverged"])
    z, vbd, bx, roll = tr["z"], tr["vbd_cc"], tr["battery_x_cm"], tr["battery_roll_deg"]
    i_apogee = int(np.argmax(z >= 40.0))
    i_surface = i_apogee + int(np.argmax(z[i_apogee:] <= 3.0))
    assert i_apogee > 0 and i_surface > i_apogee  # turned at the target depth, climbed to 3 m
    assert z.max() < 43.0  # overshoot while the VBD pumps and the battery moves aft
    assert z[i_surface:].max() >= 40.0  # and dived again
    assert np.all(tr["zdot"][i_surface + 200:i_surface + 300] > 0.05)
    assert vbd.min() == pytest.approx(-146.6) and vbd.max() == pytest.approx(146.6)
    # VBD rates: bleed 2.7 cc/s, pump 1.1 cc/s; battery 0.82 cm/s; roll 18 deg/s
    dv = np.diff(vbd)
    assert dv.min() >= -2.7 - 1e-9 and dv.max() <= 1.1 + 1e-9
    assert np.abs(np.diff(bx)).max() <= 0.82 + 1e-9
    assert np.abs(np.diff(roll)).max() <= 18.0 + 1e-9
    # heading by battery roll: from 0 towards 60 deg, the roll reversed in the climb
    psi = tr["psi_deg"]
    assert abs(psi[300] - 60.0) < 1.0 and abs(psi[-1] - 60.0) < 1.0
    assert roll[5] > 0.0 and tr["phi_deg"][5] > 0.0  # dive: roll to starboard to turn to starboard


def test_the_climb_turns_by_the_opposite_roll():
    """In the climb the wings' lift points down: rolling the battery to port turns to starboard."""
    cfg = load_config(None, ["vehicle.preset=seaglider", "scenario.dt=0.05", "scenario.t_end=1500",
                             "scenario.output_every_s=1", "scenario.glide_depth=1000", "scenario.z0=3000",
                             "scenario.heading_cmd_deg=60"])
    trace, met = SIMULATE(cfg.params(), cfg.options())
    psi, roll = np.asarray(trace["psi_deg"]), np.asarray(trace["battery_roll_deg"])
    assert np.asarray(trace["zdot"])[100] < 0.0 and roll[30] < -30.0  # climbing, rolled to port
    assert psi[60] > 15.0 and abs(psi[300] - 60.0) < 1.0 and abs(psi[-1] - 60.0) < 1e-3


def test_preset_numbers():
    t = presets.PRESETS["seaglider"]
    m = t["vehicle.m_v"] + t["vehicle.m_p"]
    assert m == pytest.approx(54.002)  # $MASS of sg195
    # the spheroid of the glider's volume and length, its Lamb added masses
    d = t["vehicle.width"]
    assert remus100.spheroid_mass(t["vehicle.length"], d, t["environment.rho_w"]) == pytest.approx(m, rel=1e-14)
    added = remus100.lamb_added_mass(m, t["vehicle.length"], d, 0.3)
    keys = ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot")
    assert [t["vehicle." + k] for k in keys] == pytest.approx(added, rel=1e-14)
    # the static pitch gain 24 deg per cm of battery ($PITCH_GAIN)
    arm = t["vehicle.m_v"] * t["vehicle.r_bg"][2] + t["vehicle.m_p"] * t["vehicle.battery_offset"]
    assert math.degrees(t["vehicle.m_p"] / arm) / 100.0 == pytest.approx(24.0, rel=1e-12)


@pytest.mark.parametrize("sets, key", [
    (["vehicle.preset=seagilder"], "vehicle.preset"),
    (["scenario.reference=glide"], "vehicle.preset"),
    (["vehicle.preset=seaglider", "scenario.reference=depth_steps"], "scenario.reference"),
    (["vehicle.preset=seaglider", "vehicle.rudder=true"], "vehicle.rudder"),
    (["vehicle.preset=seaglider", "vehicle.hd_a=-1"], "vehicle.hd_a"),
    (["vehicle.preset=seaglider", "vehicle.vbd_pump_rate=0"], "vehicle.vbd_pump_rate"),
    (["vehicle.preset=seaglider", "vehicle.seaglider_mass=50"], "vehicle.seaglider_mass"),
])
def test_bad_glider_input_exits_2(tmp_path, capsys, sets, key):
    args = ["simulate", "--check", "--out", str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err


def test_keys_preset_prints_a_config_that_loads_as_the_preset(tmp_path, capsys):
    assert main(["keys", "--preset", "seaglider"]) == 0
    path = tmp_path / "sg.toml"
    path.write_text(capsys.readouterr().out)
    assert load_config(path).values == load_config(None, ["vehicle.preset=seaglider"]).values
