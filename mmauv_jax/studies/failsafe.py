"""MMA as failsafe for stuck dive-planes: the analytic limits of thesis s5.5 (eq 5.3-5.17).

With the planes stuck at delta_f, their moment -r_bdp,x q delta_f (q = 1/2 rho U_r^2 A_dp C_dp) must
be balanced by the mass and the restoring moment (eq 5.13-5.15):

    m_v g sin(theta_d) r_bg,z + m_p g cos(theta_d) r_max > q |r_bdp,x| |delta_f|.

Solved for the stroke (eq 5.6), the surge speed (eq 5.16, with U_r = C_u u_ref) and the stuck
angle (eq 5.11). `thesis_values` evaluates the printed numbers of s5.5 with these functions so
that the report can say which ones it reproduces.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np


def stroke_coefficient(rho, A_dp, C_dp, r_dp, m_p, g):
    """The '2.033' of eq 5.8: 1/2 rho A_dp C_dp |r_bdp,x| / (m_p g), s^2/m (stroke per U^2 delta)."""
    return 0.5 * rho * A_dp * C_dp * abs(r_dp) / (m_p * g)


def stroke_required(u, delta_f, theta_d, rho, A_dp, C_dp, r_dp, m_p, g):
    """Eq 5.6: stroke the mass needs to cancel the stuck planes at U_r = u (m), no restoring help."""
    return stroke_coefficient(rho, A_dp, C_dp, r_dp, m_p, g) * u**2 * abs(delta_f) / np.cos(theta_d)


def speed_limit(delta_f, theta_d, C_u, rho, A_dp, C_dp, r_dp, m_p, m_v, r_max, r_bg_z, g):
    """Eq 5.16: largest u_ref at which the mass (and the restoring moment) holds theta_d, m/s.

    The restoring term helps only when it acts against the planes; it enters with the sign of
    theta_d relative to the plane moment, as eq 5.15 is written for delta_f > 0 (nose-up planes,
    theta_d >= 0 reduces the demand). inf for delta_f = 0.
    """
    delta_f = np.asarray(delta_f, float)
    holding = m_v * g * np.sin(theta_d) * r_bg_z * np.sign(delta_f) + m_p * g * np.cos(theta_d) * r_max
    den = rho * C_u**2 * A_dp * C_dp * np.abs(delta_f) * abs(r_dp)
    with np.errstate(divide="ignore", invalid="ignore"):
        u2 = np.where(den > 0, 2.0 * holding / np.where(den > 0, den, 1.0), np.inf)
    return np.sqrt(np.maximum(u2, 0.0))


def stuck_angle_limit(u, r_max, rho, A_dp, C_dp, r_dp, m_p, g, theta_d=0.0):
    """Eq 5.11: largest |delta_f| the mass can cancel at U_r = u and theta_d (rad)."""
    k = stroke_coefficient(rho, A_dp, C_dp, r_dp, m_p, g)
    with np.errstate(divide="ignore"):
        return r_max * np.cos(theta_d) / (k * np.asarray(u, float) ** 2)


def failsafe_inputs(values: Mapping) -> dict:
    """Scalar parameters from resolved config values (see config.Config.resolved)."""
    return dict(rho=float(values["environment.rho_w"]), A_dp=float(values["vehicle.A_dp"]),
                C_dp=float(values["vehicle.C_dp"]), r_dp=float(np.asarray(values["vehicle.r_bdp"])[0]),
                m_p=float(values["vehicle.m_p"]), g=float(values["environment.g"]))


def thesis_values(values: Mapping) -> list[dict]:
    """The s5.5 numbers recomputed from `values` (resolved config values), beside the printed ones.

    Each row: equation, quantity, printed value, computed value (this vehicle, r_bdp,x = -l/2),
    computed with the unit dive-plane arm the thesis evidently used (|r_bdp,x| = 1 m, r_max = 1 m),
    and whether the printed value is reproduced (1 % tolerance) by either.
    """
    p = failsafe_inputs(values)
    m_v = float(values["vehicle.m_v"])
    r_max = float(values["vehicle.r_max"])
    r_bg_z = float(np.asarray(values["vehicle.r_bg"])[2])
    d45 = math.radians(45.0)
    d10 = math.radians(10.0)
    rows = []

    def both(fn):
        ours = fn(p, r_max)
        unit = fn(dict(p, r_dp=1.0), 1.0)
        return float(ours), float(unit)

    def add(eq, what, printed, fn, note=""):
        ours, unit = both(fn)
        ok = any(abs(v - printed) <= 0.01 * abs(printed) for v in (ours, unit))
        rows.append(dict(equation=eq, quantity=what, printed=printed, computed=ours,
                         computed_unit_arm=unit, reproduced=ok, note=note))

    add("5.7", "stroke needed at u_ref = 5 m/s, delta_f = 45 deg [m]", 39.91,
        lambda q, r: stroke_required(5.0, d45, 0.0, **q))
    add("5.8", "stroke coefficient 1/2 rho A C |r_dp| / (m_p g) [s^2/m]", 2.033,
        lambda q, r: stroke_coefficient(**q))
    add("5.10", "speed limit at delta_f = 45 deg, theta_d = 0 [m/s]", 0.6216,
        lambda q, r: speed_limit(d45, 0.0, 1.0, m_v=m_v, r_max=r, r_bg_z=r_bg_z, **q),
        "eq 5.9 as printed has r delta / 2.033 under the root (gives the printed 0.6216); "
        "eq 5.6 solved for u gives r / (2.033 delta)")
    add("5.12", "stuck-angle limit at u_ref = 1 m/s [rad]", 0.49,
        lambda q, r: stuck_angle_limit(1.0, r, **q))
    add("5.12", "stuck-angle limit at u_ref = 1 m/s [deg]", 28.2,
        lambda q, r: math.degrees(stuck_angle_limit(1.0, r, **q)))
    add("5.17", "speed limit at delta_f = 10 deg, C_u = 1.1, theta_d = 0 [m/s]", 0.9554,
        lambda q, r: speed_limit(d10, 0.0, 1.1, m_v=m_v, r_max=r, r_bg_z=r_bg_z, **q))
    # the printed eq 5.9 form, to show where 0.6216 comes from
    k_unit = stroke_coefficient(**dict(p, r_dp=1.0))
    rows.append(dict(equation="5.9 (as printed)", quantity="sqrt(r_max delta_f / 2.033) [m/s]",
                     printed=0.6216, computed=math.sqrt(r_max * d45 / stroke_coefficient(**p)),
                     computed_unit_arm=math.sqrt(1.0 * d45 / k_unit),
                     reproduced=abs(math.sqrt(d45 / k_unit) - 0.6216) < 0.01 * 0.6216,
                     note="dimensionally r/(2.033 delta) is meant; the printed form is inverted"))
    return rows
