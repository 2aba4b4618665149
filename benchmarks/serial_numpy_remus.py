"""Serial NumPy port of the mmauv_jax REMUS 100 step under PVS's depth-heading autopilot: the
baseline of the "remus" row of benchmarks/throughput.py.

One run at a time, one step at a time, NumPy arrays and Python control flow, the same equations
as the jitted step with `vehicle.preset = "remus100"`, `control.depth_law = heading_law = "pvs"`:
* plant: the 9-DOF momentum form of benchmarks/serial_numpy.py (the moving mass, its rail force
  and end stops) with the REMUS hull in place of the thesis vehicle's (model/remus100.py's "pvs"
  form): spheroid inertia about CO, C_RB and C_A at the relative velocity with the eight Munk
  entries zeroed, M dnu_c/dt of the yaw-rotated current, linear damping with its exponential
  fade, hull lift and drag, cross-flow drag on 21 strips, fins, propeller from rpm;
* actuators: rudder, stern planes and propeller as first-order lags from their clipped states
  (control/remus_inputs.py);
* controller: the depth PI / pitch PID and the integral sliding-mode heading law of
  control/pvs_autopilot.py, the mass held at the centre by its PD;
* semi-implicit Euler (the momenta by Euler, then the pose from the new velocities).
It shares no physics code with the package (tests/sim/test_benchmark_port_remus.py checks it
against the JAX step, float64). Only this configuration is ported.
"""
from __future__ import annotations

import math

import numpy as np

try:  # run from benchmarks/ (throughput.py puts it on sys.path) or imported as benchmarks.*
    import serial_numpy as sn
except ModuleNotFoundError:
    from benchmarks import serial_numpy as sn

STRIPS = 20
GAIN_KEYS = ("wn_z", "kp_z", "t_z", "kp_theta", "kd_theta", "ki_theta", "k_w", "wn_psi", "zeta_psi",
             "r_max_deg", "lambda", "phi_b", "k_d", "k_sigma", "k_nomoto", "t_nomoto")


def ssa(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class RemusModel(sn.Model):
    """Per-run constants of the REMUS plant and the PVS autopilot (one run)."""

    def __init__(self, params, opts):
        super().__init__(params, opts)
        v, e = self.v, self.e
        a, b = v.length / 2.0, v.width / 2.0
        zg2 = v.m_v * v.r_bg[2] ** 2
        self.inertia = np.array([0.4 * v.m_v * b * b + zg2, 0.2 * v.m_v * (a * a + b * b) + zg2,
                                 0.2 * v.m_v * (a * a + b * b)])
        s = sn.skew(v.r_bg)
        k = np.block([[v.m_v * np.eye(3) + np.diag(self.added1), -v.m_v * s],
                      [v.m_v * s, np.diag(self.inertia + self.added2)]])
        kinv = np.linalg.inv(k)
        self.kinv = 0.5 * (kinv + kinv.T)
        spring = v.r_bg[2] * v.m_v * e.g
        w_roll = math.sqrt(max(spring / (self.inertia[0] + v.K_pdot), 0.0))
        w_pitch = math.sqrt(max(spring / (self.inertia[1] + v.M_qdot), 0.0))
        self.d1 = np.array([1.0 / v.T_surge, 1.0 / v.T_sway, 1.0 / v.T_heave])
        self.d2 = np.array([2.0 * v.zeta_roll * w_roll, 2.0 * v.zeta_pitch * w_pitch, 1.0 / v.T_yaw])
        mdiag = np.concatenate([v.m_v + self.added1, self.inertia + self.added2])
        self.d_lin = mdiag * np.concatenate([self.d1, self.d2])
        area = v.hull_area_factor * v.length * v.width
        ar = v.width**2 / area
        self.q_hull = 0.5 * e.rho_w * area
        self.cd0 = v.Cd_axial * math.pi * b * b / area
        self.cl_alpha = math.pi * ar / (1.0 + math.sqrt(1.0 + (ar / 2.0) ** 2))
        self.k_induced = 1.0 / (math.pi * v.oswald * ar)
        self.q_cross = 0.5 * e.rho_w * v.width * v.Cd_crossflow * (v.length / STRIPS)
        self.strips = -0.5 * v.length + np.arange(STRIPS + 1) * (v.length / STRIPS)
        self.q_rudder = 0.5 * e.rho_w * v.A_rudder * v.C_rudder
        self.q_stern = 0.5 * e.rho_w * v.A_dp * v.C_dp
        dp = v.prop_diameter
        slope = v.prop_wake_factor / (v.prop_Ja_max * dp)
        self.kt0, self.kq0 = e.rho_w * dp**4 * v.prop_KT0, e.rho_w * dp**5 * v.prop_KQ0
        self.kt1 = e.rho_w * dp**4 * (v.prop_KT_max - v.prop_KT0) * slope
        self.kq1 = e.rho_w * dp**5 * (v.prop_KQ_max - v.prop_KQ0) * slope
        self.rudder_max = math.radians(v.rudder_max_deg)
        self.pvs = {k: getattr(self.c, "pvs_" + k) for k in GAIN_KEYS}
        self.pvs["r_max"] = math.radians(self.pvs["r_max_deg"])
        self.pvs["lam"] = self.pvs["lambda"]

    # --- plant -------------------------------------------------------------------------------
    def hull(self, nu1, nu2, nu_r, delta_r, delta_s, n_rpm):
        """REMUS hull forces and moments about CO (PVS signs for the fins), without Coriolis and
        restoring."""
        u, v_, w = nu_r
        speed = math.sqrt(nu1 @ nu1)
        n = n_rpm / 60.0
        thrust = self.kt0 * abs(n) * n + (self.kt1 * speed * abs(n) if n > 0 else 0.0)
        torque = self.kq0 * abs(n) * n + (self.kq1 * speed * abs(n) if n > 0 else 0.0)
        yr = -self.q_rudder * (u * u + v_ * v_) * delta_r
        zs = -self.q_stern * (u * u + w * w) * delta_s
        alpha = math.atan2(w, u)
        u2 = u * u + v_ * v_ + w * w
        cl = self.cl_alpha * alpha
        drag, lift = self.q_hull * u2 * (self.cd0 + cl * cl * self.k_induced), self.q_hull * u2 * cl
        ca, sa = math.cos(alpha), math.sin(alpha)
        vx = v_ + self.strips * nu2[2]
        fc = self.q_cross * np.abs(vx) * vx
        fade = math.exp(-self.v.damping_fade * math.sqrt(u2))
        d = self.d_lin
        f = np.array([(1.0 - self.v.prop_thrust_deduction) * thrust + yr * delta_r + zs * delta_s
                      - ca * drag + sa * lift - d[0] * fade * u,
                      yr - fc.sum() - d[1] * fade * v_,
                      zs - sa * drag - ca * lift - d[2] * w])
        x_fin = self.v.r_bdp[0]
        mom = np.array([torque * self.v.prop_roll_scale - d[3] * nu2[0],
                        -x_fin * zs - d[4] * nu2[1],
                        x_fin * yr - (self.strips * fc).sum() - d[5] * nu2[2]])
        return f, mom

    def coriolis_pvs(self, nu_r, nu2):
        """-C_RB(nu_r) nu_r - C_A(nu_r) nu_r with PVS's eight zeroed C_A entries."""
        m, rg = self.m_v, self.v.r_bg
        p1 = m * (nu_r + sn.cross(nu2, rg))
        p2 = m * sn.cross(rg, nu_r) + self.inertia * nu2
        pa, ha = self.added1 * nu_r, self.added2 * nu2
        f = -sn.cross(nu2, p1 + pa)
        mom = -(sn.cross(nu_r, p1 + pa) + sn.cross(nu2, p2 + ha))
        u, v_, w = nu_r
        q, r = nu2[1], nu2[2]
        a1, a2, a3 = self.added1
        f += np.array([a3 * w * q - a2 * v_ * r, a1 * u * r, -a1 * u * q])
        mom += np.array([0.0, (a1 - a3) * u * w, (a2 - a1) * u * v_])
        return f, mom

    def measure(self, x):
        phi, theta, psi = x[13], x[14], x[15]
        R = sn.rot_bn(phi, theta, psi)
        v_bp, nu1, nu2 = self.velocities(x[0:9], x[9])
        cn, ce = self.e.current_ned[0], self.e.current_ned[1]
        cp, sp = math.cos(psi), math.sin(psi)
        nu_c = np.array([cn * cp + ce * sp, -cn * sp + ce * cp, 0.0])
        return dict(R=R, v_bp=v_bp, nu1=nu1, nu2=nu2, nu_c=nu_c, down=R[2].copy())

    def rhs(self, x, u, m):
        """x' for u = (tau_p, delta_r, delta_s, rpm) (fin angles in PVS's signs, applied)."""
        tau_p, delta_r, delta_s, n_rpm = u
        P, r_x = x[0:9], x[9]
        pp = P[0:3]
        nu1, nu2, v_bp, nu_c = m["nu1"], m["nu2"], m["v_bp"], m["nu_c"]
        r = np.array([r_x, 0.0, 0.0])
        mass_f = -sn.cross(nu2, pp)
        mass_m = -(sn.cross(nu1, pp) + sn.cross(nu2, sn.cross(r, pp)))
        nu_r = nu1 - nu_c
        cor_f, cor_m = self.coriolis_pvs(nu_r, nu2)
        dnc = np.array([nu2[2] * nu_c[1], -nu2[2] * nu_c[0], 0.0])
        cor_f += (self.m_v + self.added1) * dnc
        cor_m += self.m_v * sn.cross(self.v.r_bg, dnc)
        down = m["down"]
        f_p = self.m_p * self.g * down
        f_v = self.weight_net * down
        r_weight = self.m_v * self.g * self.v.r_bg - self.buoy * self.v.r_bb
        hf, hm = self.hull(nu1, nu2, nu_r, delta_r, delta_s, n_rpm)
        pd = np.concatenate([mass_f + f_p + np.asarray(tau_p),
                             mass_f + cor_f + hf + f_v,
                             mass_m + cor_m + hm + sn.cross(r, f_p) + sn.cross(r_weight, down)])
        # rail constraint force (as benchmarks/serial_numpy.py)
        ppd = pd[0:3]
        rd = np.array([v_bp[0], 0.0, 0.0])
        nuvd = self.kinv @ np.concatenate([pd[3:6] - ppd, pd[6:9] - (sn.cross(rd, pp) + sn.cross(r, ppd))])
        vd = ppd / self.m_p - nuvd[:3] + sn.cross(rd, nu2) + sn.cross(r, nuvd[3:])
        b = self.compliance(r_x)
        ay = vd[1] + sn.RAIL_RATE * v_bp[1]
        az = vd[2] + sn.RAIL_RATE * v_bp[2]
        det = b[1, 1] * b[2, 2] - b[1, 2] * b[2, 1]
        pd[1] += -(b[2, 2] * ay - b[1, 2] * az) / det
        pd[2] += -(-b[2, 1] * ay + b[1, 1] * az) / det
        return pd, v_bp[0]

    def pose_rates(self, x, R, nu1, nu2):
        sf, cf = math.sin(x[13]), math.cos(x[13])
        st, ct = math.sin(x[14]), math.cos(x[14])
        p_, q_, r_ = nu2
        ang = np.array([p_ + (sf * q_ + cf * r_) * st / ct, cf * q_ - sf * r_, (sf * q_ + cf * r_) / ct])
        return np.concatenate([R @ nu1, ang])

    # --- controller --------------------------------------------------------------------------
    def control(self, x, m, cs):
        """(u, cs_next): cs = [z_d, z_int, theta_int, psi_d, r_d, a_d, e_int, act_r, act_s, act_n]."""
        g, dt = self.pvs, self.opts.dt
        z_d, z_int, th_int, psi_d, r_d, a_d, e_int, act_r, act_s, act_n = cs
        nu1, nu2 = m["nu1"], m["nu2"]
        z, theta, psi = x[12], x[14], x[15]
        a = math.exp(-dt * g["wn_z"])
        z_d = a * z_d + (1.0 - a) * self.sc.depth_cmd
        theta_d = g["kp_z"] * ((z - z_d) + z_int / g["t_z"])
        e_th = ssa(theta - theta_d)
        cmd_s = g["kp_theta"] * e_th + g["kd_theta"] * nu2[1] + g["ki_theta"] * th_int + g["k_w"] * nu1[2]
        lam = g["lam"]
        e_r = nu2[2] - r_d
        e_psi = ssa(psi - psi_d)
        sigma = e_r + 2.0 * lam * e_psi + lam**2 * e_int
        r_r_dot = a_d - 2.0 * lam * e_r - lam**2 * e_psi
        r_r = r_d - 2.0 * lam * e_psi - lam**2 * e_int
        sw = min(max(sigma / g["phi_b"], -1.0), 1.0)
        cmd_r = (g["t_nomoto"] * r_r_dot + r_r - g["k_d"] * sigma - g["k_sigma"] * sw) / g["k_nomoto"]
        w3, k2 = g["wn_psi"], 2.0 * g["zeta_psi"] + 1.0
        jerk = w3**3 * (math.radians(self.sc.heading_cmd_deg) - psi_d) - k2 * w3**2 * r_d - k2 * w3 * a_d
        # actuators: first-order lags from the clipped states (control/remus_inputs.py)
        dr = min(max(act_r, -self.rudder_max), self.rudder_max)
        ds = min(max(act_s, -self.delta_max), self.delta_max)
        n = min(max(act_n, -self.v.rpm_max), self.v.rpm_max)
        tf, tn = self.v.fin_time_constant, self.v.rpm_time_constant
        fx = -self.kp_mm * x[9] - self.kd_mm * m["v_bp"][0]
        down = m["down"]
        tau_p = np.array([-self.m_p * self.g * down[0] + fx, -self.m_p * self.g * down[1],
                          -self.m_p * self.g * down[2]])
        cs_next = [z_d, z_int + dt * (z - z_d), th_int + dt * e_th,
                   psi_d + dt * r_d, min(max(r_d + dt * a_d, -g["r_max"]), g["r_max"]), a_d + dt * jerk,
                   e_int + dt * e_psi,
                   dr + dt * (cmd_r - dr) / tf, ds + dt * (cmd_s - ds) / tf,
                   n + dt * (self.c.rpm - n) / tn]
        return (tau_p, dr, ds, n), cs_next

    # --- loop --------------------------------------------------------------------------------
    def initial(self):
        x = np.zeros(16)
        x[12] = self.sc.z0
        return x, [self.sc.z0] + [0.0] * 9

    def step(self, k, x, cs):
        dt = self.opts.dt
        m = self.measure(x)
        u, cs_next = self.control(x, m, cs)
        pd, rdot = self.rhs(x, u, m)
        P_new = x[0:9] + dt * pd
        _, nu1n, nu2n = self.velocities(P_new, x[9])
        eta = x[10:16] + dt * self.pose_rates(x, m["R"], nu1n, nu2n)
        x_new = np.concatenate([P_new, [x[9] + dt * rdot], eta])
        return self.end_stop(x_new), cs_next, m, u


def simulate(params, opts, n_steps=None):
    """Serial run: dict of eta (x_n, y_n, z, phi, theta, psi), nu (u, v, w, p, q, r) and the
    applied actuator states (delta_r, delta_s in PVS's signs, rpm) at every step (t = 0 ... )."""
    model = RemusModel(params, opts)
    n = opts.n_steps if n_steps is None else n_steps
    x, cs = model.initial()
    rows = []
    for k in range(n + 1):
        m = model.measure(x)
        rows.append(np.concatenate([x[10:16], m["nu1"], m["nu2"], cs[7:10]]))
        if k < n:
            x, cs, _, _ = model.step(k, x, cs)
    names = ("x_n", "y_n", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r",
             "delta_r", "delta_s", "rpm")
    return dict(zip(names, np.array(rows).T))


def time_steps(params, opts, n_steps):
    """Wall time of n_steps serial steps, for the throughput table."""
    import time

    model = RemusModel(params, opts)
    x, cs = model.initial()
    t0 = time.perf_counter()
    for k in range(n_steps):
        x, cs, _, _ = model.step(k, x, cs)
    return time.perf_counter() - t0
