"""Physical invariants and equilibria of the plant and the closed loop (DESIGN.md "Testing")."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax import load_config, run_single
from mmauv_jax.model import dynamics as dyn
from mmauv_jax.model import mass
from mmauv_jax.model import state as st
from mmauv_jax.model.kinematics import attitude, body_to_ned

CONSERVATIVE = [  # damping and hydrodynamics off, neutrally buoyant
    "vehicle.T_surge=inf", "vehicle.T_sway=inf", "vehicle.T_heave=inf", "vehicle.T_yaw=inf",
    "vehicle.zeta_roll=0", "vehicle.zeta_pitch=0", "vehicle.A_cd=0", "vehicle.A_cl=0",
    "vehicle.A_dp=0", "vehicle.neutral_buoyancy=true",
]
K_SPRING = 5.0  # N/m, an internal conservative spring holding the mass near the centre


def _plant(overrides):
    return dyn.plant_constants(load_config(None, overrides).params())


def _x0(c):
    x = dyn.state_from_velocities(c, (0.2, 0.0, 0.0), (1.0, 0.1, -0.2), (0.05, 0.1, -0.03), 0.1,
                                  (0.0, 0.0, 0.0, 0.1, -0.2, 0.3))
    return _float64(x)


def _float64(x):
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), x)


def _rk4_runs(c, x0, dts, t_end, controls):
    """Integrate the plant alone with RK4 to t_end, once per step dt in `dts` (one compiled loop:
    dt and the step count are its arguments); `controls(x)` gives the inputs at a stage."""

    def f(x):
        return dyn.plant_rhs(c, x, controls(x)).xdot

    def rk4(x, dt):
        k1 = f(x)
        k2 = f(st.tree_axpy(dt / 2, k1, x))
        k3 = f(st.tree_axpy(dt / 2, k2, x))
        k4 = f(st.tree_axpy(dt, k3, x))
        return jax.tree_util.tree_map(lambda xi, a, b, cc, d: xi + dt * (a + 2 * b + 2 * cc + d) / 6,
                                      x, k1, k2, k3, k4)

    run = jax.jit(lambda x, dt, n: jax.lax.fori_loop(0, n, lambda i, x: rk4(x, dt), x))
    return [run(x0, jnp.float64(dt), int(round(t_end / dt))) for dt in dts]


def _spring(x):
    r = x.r_px
    return dyn.Controls((-K_SPRING * r, 0.0 * r, 0.0 * r), 0.0 * r, 0.0 * r)


def _energy_and_momentum(c, x):
    """Kinetic (hull + fluid + mass, 1/2 nu^T M nu) plus potential energy; NED linear momentum."""
    vel = mass.velocities(c, st.momenta(x), x.r_px)
    nu = vel.v_bp + vel.nu1 + vel.nu2
    kinetic = 0.5 * sum(a * b for a, b in zip(nu, st.momenta(x)))
    a = attitude(x.phi, x.theta, x.psi)
    z = x.z
    z_g = z + body_to_ned(a, c.r_bg)[2]
    z_p = z + body_to_ned(a, (x.r_px, 0.0, 0.0))[2]
    z_b = z + body_to_ned(a, c.r_bb)[2]
    potential = -c.g * (c.m_v * z_g + c.m_p * z_p) + c.buoy * z_b + 0.5 * K_SPRING * x.r_px ** 2
    return float(kinetic + potential), np.array(body_to_ned(a, st.vehicle_momentum(x)), float)


def test_energy_and_ned_momentum_conserved_without_damping_and_hydrodynamics():
    c = _plant(CONSERVATIVE)
    x0 = _x0(c)
    e0, p0 = _energy_and_momentum(c, x0)
    errors = []
    for x in _rk4_runs(c, x0, (0.01, 0.005), 10.0, _spring):
        e, p = _energy_and_momentum(c, x)
        errors.append(abs(e - e0))
        # no external force on a neutrally buoyant hull: R_b^n P_v is constant
        np.testing.assert_allclose(p, p0, atol=1e-7)
        # the rail force is workless and keeps the mass on the rail
        vel = mass.velocities(c, st.momenta(x), x.r_px)
        assert abs(float(vel.v_bp[1])) < 1e-6 and abs(float(vel.v_bp[2])) < 1e-6
    assert errors[0] < 1e-5 * abs(e0) + 1e-6
    # fourth order: halving dt shrinks the energy error about 16 times
    assert errors[0] / errors[1] > 8.0


def _manual(extra, t_end=300):
    cfg = load_config(None, ['control.actuation="manual"', "vehicle.neutral_buoyancy=true",
                             f"scenario.t_end={t_end}"] + extra)
    return run_single(cfg)


def test_static_pitch_equilibrium_matches_eq_3_14():
    """Mass held at full stroke, no thrust, no planes, neutral buoyancy: theta = atan(sigma r / z_g)."""
    for r_max, m_p in ((1.01, 1.0), (0.5, 4.0)):
        trace, m = _manual([f"vehicle.r_max={r_max}", f"vehicle.m_p={m_p}", f"manual.r_px={-r_max}",
                            "manual.thrust=0", "manual.delta_dp_deg=0"])
        expected = math.degrees(math.atan((m_p / 80.0) * r_max / 0.05))
        assert not m["diverged"]
        assert m["final_theta_deg"] == pytest.approx(expected, abs=2e-3)
        # and the vehicle stays put: no thrust, no net weight
        assert abs(m["final_zdot"]) < 1e-4


VEHICLE_ROWS = 'scenario.damping_rows="vehicle"'


def test_level_trim_is_set_by_the_damping_coupling_of_eq_2_95():
    """D = M(r) D* puts surge damping at the CG (the m_v S(r_bg) block of M): a nose-down moment
    m_v r_bg,z u / T_surge against the restoring m_v g r_bg,z sin(theta), so the level-flight trim
    with delta = 0 and the mass centred is theta_0 = -asin(u / (g T_surge))."""
    trace, m = _manual(["manual.thrust=15", VEHICLE_ROWS])
    u = trace["u"].iloc[-1]
    assert m["final_theta_deg"] == pytest.approx(-math.degrees(math.asin(u / (9.81 * 5.0))), rel=1e-9)


def test_plane_deflection_mirrors_about_the_trim():
    """delta -> -delta mirrors the pitch change about the trim (to first order: sin(theta) is not
    linear) and the heave velocity exactly; delta > 0 pushes the tail down: nose up."""
    t0, m0 = _manual(["manual.thrust=15", VEHICLE_ROWS])
    up, m_up = _manual(["manual.delta_dp_deg=1", "manual.thrust=15", VEHICLE_ROWS])
    dn, m_dn = _manual(["manual.delta_dp_deg=-1", "manual.thrust=15", VEHICLE_ROWS])
    d_up = m_up["final_theta_deg"] - m0["final_theta_deg"]
    d_dn = m_dn["final_theta_deg"] - m0["final_theta_deg"]
    assert d_up > 0.3
    assert abs(d_up + d_dn) < 0.02 * d_up
    assert up["w"].iloc[-1] == pytest.approx(-dn["w"].iloc[-1], rel=1e-9)


def test_mass_position_mirrors_pitch_at_rest():
    """r_px -> -r_px mirrors the static pitch exactly (no flow, neutral buoyancy); mass aft: nose up."""
    aft, m_aft = _manual(["manual.r_px=-0.5", "manual.thrust=0"])
    fwd, m_fwd = _manual(["manual.r_px=0.5", "manual.thrust=0"])
    assert m_aft["final_theta_deg"] > 1.0
    assert m_aft["final_theta_deg"] == pytest.approx(-m_fwd["final_theta_deg"], rel=1e-9)


def test_all_rows_damping_drags_the_internal_mass_aft():
    """With D = M(r) D* on the point-mass rows too (the thesis's eq 2.41), the mass feels a drag
    m_p u / T_surge, sits aft of its reference and trims the nose up against the vehicle-rows case."""
    trace, m = _manual(["manual.thrust=15"])
    _, m_rows = _manual(["manual.thrust=15", VEHICLE_ROWS])
    assert trace["r_px"].iloc[-1] < -0.01
    assert m["final_theta_deg"] > m_rows["final_theta_deg"] + 0.5


def test_end_stop_removes_outward_velocity_by_an_internal_impulse():
    c = _plant(["vehicle.r_max=0.5"])
    x = dyn.state_from_velocities(c, (0.3, 0.0, 0.0), (1.0, 0.0, 0.1), (0.0, 0.02, 0.0), 0.52,
                                  (0.0, 0.0, 1.0, 0.0, 0.1, 0.0))
    x = _float64(x)
    y = dyn.end_stop(c, x)
    assert float(y.r_px) == pytest.approx(0.5)
    vel = mass.velocities(c, st.momenta(y), y.r_px)
    assert abs(float(vel.v_bp[0])) < 1e-12
    # moving r at fixed P shifts v_bp,y/z by O(overshoot); the rail force then damps it out
    assert abs(float(vel.v_bp[1])) < 1e-3 and abs(float(vel.v_bp[2])) < 1e-3
    # an internal impulse: the total momenta P_v and H are unchanged
    np.testing.assert_allclose(np.array(st.momenta(y)[3:]), np.array(st.momenta(x)[3:]), rtol=0, atol=0)
    # inward motion at the stop is left alone
    x_in = dyn.state_from_velocities(c, (-0.3, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5,
                                     (0.0,) * 6)
    y_in = dyn.end_stop(c, _float64(x_in))
    np.testing.assert_allclose(np.array(y_in), np.array(x_in))
