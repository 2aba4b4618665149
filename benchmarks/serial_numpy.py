"""Serial NumPy port of the mmauv_jax step: the baseline that the JAX throughput is compared to.

One run at a time, one step at a time, like the thesis's MATLAB loop: NumPy arrays for vectors
and the 6x6 vehicle block, Python control flow for the options. It ports the same equations as
the jitted step (`mmauv_jax.sim.rollout.step`), so that "steps per second" measure the same work:

* plant (`mmauv_jax.model.dynamics`): momenta P = M(r) nu (eq 2.28), nu = M^-1 P by the constant 6x6
  block (eq 2.34, DESIGN.md "Numerics and speed"), Coriolis eq 2.42, restoring forces in
  component form, damping D = M(r) D* (eq 2.93-2.95), hull lift/drag eq 2.48-2.53, dive-plane
  force eq 2.101, thrust at CO, the rail constraint force (velocity-level stabilised) and
  inelastic end stops;
* controller (`mmauv_jax.control`): surge PI eq 3.4, the depth laws of ch. 4 (eq 4.3-4.64),
  theta_max eq 3.34, MMA eq 3.17/3.19, dive-plane laws eq 3.27 / pitch PD, the reference model
  eq 3.53 and the z_int integrators/limiters, sampled at dt with zero-order hold;
* forward Euler (or RK4) for the plant, divergence freezing, 27 trace channels sampled every
  `output_every_s` (no metrics: the comparison is on the traces).

It is NOT part of the package and shares no code with it: tests/sim/test_benchmark_port.py checks
that it agrees with the JAX step to ~1e-9 (float64). The smooth (gradient) variants are not
ported. Parameters are read from a `mmauv_jax.Params` of one run and an `Options`.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

# output labels only (the physics below is NumPy, independent of the package)
from mmauv_jax.sim.trace import TRACE_CHANNELS as CHANNELS

RAIL_RATE = 10.0
TINY = 1e-12
RAD2DEG = 180.0 / math.pi


def _ns(section):
    out = {}
    for k, v in vars(section).items():
        a = np.asarray(v, dtype=float)
        out[k] = a.copy() if a.ndim else float(a)
    return SimpleNamespace(**out)


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def rot_bn(phi, theta, psi):
    """R_b^n (eq 2.2, zyx)."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), \
        math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
        [-st, ct * sf, ct * cf],
    ])


class Model:
    """Per-run constants (the counterpart of `dynamics.Plant` and `controller.Gains`)."""

    def __init__(self, params, opts):
        if getattr(opts, "pitch_law", "open_loop") != "open_loop" or opts.smooth:
            raise NotImplementedError("the port covers pitch_law = open_loop, smooth = False")
        if float(np.asarray(getattr(params.control, "governor", 0.0))) > 0.5:
            raise NotImplementedError("the port does not cover the failsafe governor")
        self.opts = opts
        self.end_stop_hits = 0  # steps at which the stroke limit clamped r_x (for the tests)
        v, e, c = _ns(params.vehicle), _ns(params.environment), _ns(params.control)
        self.v, self.e, self.c = v, e, c
        self.man, self.fail, self.sc = _ns(params.manual), _ns(params.failure), _ns(params.scenario)
        self.m_v, self.m_p, self.g = v.m_v, v.m_p, e.g
        self.inertia = np.array([v.m_v * (v.width**2 + v.length**2) / 12.0,
                                 v.m_v * (v.length**2 + v.height**2) / 12.0,
                                 v.m_v * (v.height**2 + v.width**2) / 12.0])
        self.added1 = np.array([v.X_udot, v.Y_vdot, v.Z_wdot])
        self.added2 = np.array([v.K_pdot, v.M_qdot, v.N_rdot])
        s = skew(v.r_bg)
        k = np.block([[v.m_v * np.eye(3) + np.diag(self.added1), -v.m_v * s],
                      [v.m_v * s, np.diag(self.inertia + self.added2)]])
        kinv = np.linalg.inv(k)
        self.kinv = 0.5 * (kinv + kinv.T)
        volume = (v.m_v + v.m_p) / e.rho_w if v.neutral_buoyancy > 0.5 else v.length * v.width * v.height
        self.buoy = e.rho_w * volume * e.g
        self.weight_net = (v.m_v + v.m_p) * e.g - self.buoy
        spring = v.r_bg[2] * v.m_v * e.g
        w_roll = math.sqrt(max(spring / (self.inertia[0] + v.K_pdot), 0.0))
        w_pitch = math.sqrt(max(spring / (self.inertia[1] + v.M_qdot), 0.0))
        self.d1 = np.array([1.0 / v.T_surge, 1.0 / v.T_sway, 1.0 / v.T_heave])
        self.d2 = np.array([2.0 * v.zeta_roll * w_roll, 2.0 * v.zeta_pitch * w_pitch, 1.0 / v.T_yaw])
        self.alpha_stall, self.alpha_max = math.radians(v.alpha_stall_deg), math.radians(v.alpha_max_deg)
        # controller gains (eq 3.2-3.3, box under eq 3.19, eq 3.14, eq 4.32)
        self.kp_u = v.m_v * c.omega_u**2
        self.ki_u = 0.1 * self.kp_u
        mass = v.m_p if opts.mma_gain_mass == "m_p" else v.m_v
        self.kp_mm, self.kd_mm = self.pole_placement(mass, c.omega_mma, c.zeta_mma)
        self.kp_th, self.kd_th = self.pole_placement(self.inertia[1] + v.M_qdot, c.omega_theta, c.zeta_theta)
        self.th_mma = math.atan((v.m_p / v.m_v) * v.r_max / v.r_bg[2])
        den = v.thrust_nominal * c.K_pz * c.kappa
        z0 = -self.weight_net / den if den > 0 else 0.0
        self.z_int0 = z0 if opts.preload else 0.0
        self.delta_max = math.radians(v.delta_max_deg)

    @staticmethod
    def pole_placement(mass, omega_b, zeta):
        wn = omega_b / math.sqrt(1.0 - 2.0 * zeta**2 + math.sqrt(4.0 * zeta**4 - 4.0 * zeta**2 + 2.0))
        return mass * wn**2, 2.0 * zeta * wn * mass

    # --- plant -------------------------------------------------------------------------------
    def velocities(self, P, r_x):
        r = np.array([r_x, 0.0, 0.0])
        pp, pv, h = P[0:3], P[3:6], P[6:9]
        nuv = self.kinv @ np.concatenate([pv - pp, h - cross(r, pp)])
        nu1, nu2 = nuv[:3], nuv[3:]
        return pp / self.m_p - nu1 + cross(r, nu2), nu1, nu2

    def compliance(self, r_x):
        """B(r) = d v_bp / d P_p."""
        q = self.kinv
        s = skew(np.array([r_x, 0.0, 0.0]))
        return np.eye(3) / self.m_p + q[:3, :3] + q[:3, 3:] @ s - s @ q[3:, :3] - s @ q[3:, 3:] @ s

    def flow(self, nu_r1):
        u, v, w = nu_r1
        uw2 = u * u + w * w
        U2 = uw2 + v * v
        uw_ok, U_ok = uw2 > TINY, U2 > TINY
        uw = math.sqrt(uw2) if uw_ok else 1.0
        U = math.sqrt(U2) if U_ok else 1.0
        ca, sa = (u / uw, w / uw) if uw_ok else (1.0, 0.0)
        cb, sb = (uw / U, v / U) if U_ok else (1.0, 0.0)
        alpha = math.atan2(w, u) if uw_ok else 0.0
        return SimpleNamespace(U2=U2, alpha=alpha, ca=ca, sa=sa, cb=cb, sb=sb)

    @staticmethod
    def flow_to_body(f, fx, fz):
        return np.array([f.cb * f.ca * fx - f.sa * fz, f.sb * fx, f.cb * f.sa * fx + f.ca * fz])

    def measure(self, x):
        phi, theta, psi = x[13], x[14], x[15]
        R = rot_bn(phi, theta, psi)
        v_bp, nu1, nu2 = self.velocities(x[0:9], x[9])
        nu_r1 = nu1 - R.T @ self.e.current_ned
        f = self.flow(nu_r1)
        a = abs(f.alpha)
        if a < self.alpha_stall:
            cl = self.v.Cl_max * a / self.alpha_stall
        else:
            cl = max(self.v.Cl_max * (self.alpha_max - a) / (self.alpha_max - self.alpha_stall), 0.0)
        cl = math.copysign(cl, f.alpha) if f.alpha != 0.0 else 0.0
        q = 0.5 * self.e.rho_w * f.U2
        drag = q * self.v.A_cd * self.v.Cd * a
        lift = q * self.v.A_cl * cl
        return SimpleNamespace(R=R, v_bp=v_bp, nu1=nu1, nu2=nu2, nu_r1=nu_r1, flow=f,
                               drag=drag, lift=lift, down=R[2].copy())

    def momenta(self, v_bp, nu1, nu2, r_x):
        r = np.array([r_x, 0.0, 0.0])
        pp = self.m_p * (v_bp + nu1 - cross(r, nu2))
        pv = pp + self.m_v * nu1 + self.added1 * nu1 - self.m_v * cross(self.v.r_bg, nu2)
        h = cross(r, pp) + self.m_v * cross(self.v.r_bg, nu1) + (self.inertia + self.added2) * nu2
        return np.concatenate([pp, pv, h])

    def rhs(self, x, u, m=None):
        """x' for the controls u = (tau_p, thrust, delta)."""
        tau_p, thrust, delta = u
        if m is None:
            m = self.measure(x)
        P, r_x = x[0:9], x[9]
        pp, pv, h = P[0:3], P[3:6], P[6:9]
        nu1, nu2, v_bp = m.nu1, m.nu2, m.v_bp
        r = np.array([r_x, 0.0, 0.0])
        cor = np.concatenate([-cross(nu2, pp), -cross(nu2, pv), -(cross(nu1, pv) + cross(nu2, h))])
        down = m.down
        f_p, f_g, f_b = self.m_p * self.g * down, self.m_v * self.g * down, -self.buoy * down
        rest = np.concatenate([f_p, f_p + f_g + f_b,
                               cross(r, f_p) + cross(self.v.r_bg, f_g) + cross(self.v.r_bb, f_b)])
        dmp = self.momenta(np.zeros(3), self.d1 * m.nu_r1, self.d2 * nu2, r_x)
        if self.opts.damping_rows == "vehicle":
            dmp[0:3] = 0.0
        env = self.flow_to_body(m.flow, -m.drag, -m.lift)
        qd = 0.5 * self.e.rho_w * m.flow.U2 * self.v.A_dp * self.v.C_dp
        dp = self.flow_to_body(m.flow, -qd * delta * delta, qd * delta)
        thr = np.array([thrust, 0.0, 0.0])
        ext = np.concatenate([np.asarray(tau_p), env + dp + thr,
                              cross(self.v.r_bl, env) + cross(self.v.r_bdp, dp)])
        pd = cor + rest - dmp + ext
        # rail constraint force: v_bp,y/z' = -RAIL_RATE v_bp,y/z
        ppd = pd[0:3]
        rd = np.array([v_bp[0], 0.0, 0.0])
        nuvd = self.kinv @ np.concatenate([pd[3:6] - ppd, pd[6:9] - (cross(rd, pp) + cross(r, ppd))])
        nu1d, nu2d = nuvd[:3], nuvd[3:]
        vd = ppd / self.m_p - nu1d + cross(rd, nu2) + cross(r, nu2d)
        b = self.compliance(r_x)
        ay = vd[1] + RAIL_RATE * v_bp[1]
        az = vd[2] + RAIL_RATE * v_bp[2]
        det = b[1, 1] * b[2, 2] - b[1, 2] * b[2, 1]
        pd[1] += -(b[2, 2] * ay - b[1, 2] * az) / det
        pd[2] += -(-b[2, 1] * ay + b[1, 1] * az) / det
        # kinematics eq 2.2 / 2.9
        pos_dot = m.R @ nu1
        sf, cf = math.sin(x[13]), math.cos(x[13])
        st, ct = math.sin(x[14]), math.cos(x[14])
        p_, q_, r_ = nu2
        ang_dot = np.array([p_ + (sf * q_ + cf * r_) * st / ct, cf * q_ - sf * r_, (sf * q_ + cf * r_) / ct])
        return np.concatenate([pd, [v_bp[0]], pos_dot, ang_dot])

    def end_stop(self, x):
        r_x = x[9]
        r_new = min(max(r_x, -self.v.r_max), self.v.r_max)
        if r_new == r_x:
            return x
        self.end_stop_hits += 1
        x = x.copy()
        v_bp, _, _ = self.velocities(x[0:9], r_new)
        vx = v_bp[0]
        if vx * (r_x - r_new) > 0.0:
            b = self.compliance(r_new)
            det = b[1, 1] * b[2, 2] - b[1, 2] * b[2, 1]
            sy = (b[2, 2] * b[1, 0] - b[1, 2] * b[2, 0]) / det
            sz = (-b[2, 1] * b[1, 0] + b[1, 1] * b[2, 0]) / det
            jx = -vx / (b[0, 0] - b[0, 1] * sy - b[0, 2] * sz)
            x[0] += jx
            x[1] -= sy * jx
            x[2] -= sz * jx
        x[9] = r_new
        return x

    # --- controller --------------------------------------------------------------------------
    def theta_max(self, m, q_dp):
        v, o = self.v, self.opts
        r_ext = v.r_max if o.theta_max_form == "literal" else -v.r_max
        f_dp = q_dp * self.delta_max * m.flow.ca
        if o.actuation == "mma":
            f_dp = 0.0
        if o.actuation == "dp":
            r_ext = 0.0
        amp = self.g * math.sqrt((v.m_v * v.r_bg[2]) ** 2 + (v.m_p * r_ext) ** 2)
        phase = math.atan2(-v.m_v * v.r_bg[2], -v.m_p * r_ext) + 0.5 * math.pi
        return math.asin(min(max(-f_dp * v.r_bdp[0] / amp, -1.0), 1.0)) + phase

    @staticmethod
    def _safe(x, eps=1e-6):
        return (-eps if x < 0 else eps) if abs(x) < eps else x

    def pitch_demand(self, e, zdot, z_int, th_max, thrust, drag, lift):
        law, c = self.opts.depth_law, self.c
        kp, ki = c.K_pz, c.kappa * c.K_pz
        b = thrust - drag
        if law == "sat_p":
            th = -kp * e - c.K_dz * zdot
        elif law == "atan_p":
            th = -math.atan(kp * e)
        elif law == "theta_max_atan":
            th = th_max * (2.0 / math.pi) * (-math.atan(kp * e))
        elif law == "linear":
            th = (self.weight_net - lift - kp * e) / self._safe(b)
        elif law == "quadratic":
            cc = self.weight_net - lift - kp * e
            disc = max(b * b - 2.0 * lift * cc, 0.0)
            th = 2.0 * cc / self._safe(b + (-1.0 if b < 0 else 1.0) * math.sqrt(disc))
        elif law == "los":
            th = -math.atan2(lift, b) - math.atan(kp * e)
        elif law == "ilos":
            th = -math.atan2(lift, b) - math.atan(kp * e + ki * z_int)
        elif law == "pi_sat":
            th = -th_max * (2.0 / math.pi) * math.atan(kp * e + ki * z_int)
        else:
            raise ValueError(law)
        return min(max(th, -0.5 * math.pi), 0.5 * math.pi)

    def z_int_rate(self, e, z_int, v_d, thrust, drag, lift):
        c, o = self.c, self.opts
        s = e + c.kappa * z_int
        if o.z_integrator == "heading":
            rate = c.lookahead * e / (c.lookahead**2 + s * s)
        elif o.z_integrator == "course":
            a_z = math.sqrt((thrust - drag) ** 2 + lift * lift)
            rate = a_z * e / math.sqrt(c.lookahead**2 + s * s)
        else:
            rate = e
        if o.z_limiter == "reference" and abs(v_d) > c.zdot_ref_tol:
            rate = 0.0
        elif o.z_limiter == "dynamics" and not abs(s) <= c.limiter_c * c.lookahead:
            rate = (self.z_int0 - z_int) * c.decay_rate
        return rate

    def control(self, t, x, m, cs):
        """(u, cs_next, sample extras) at t: cs = [u_int, z_int, x_d, v_d, a_d, delta_prev]."""
        o, v, c, sc = self.opts, self.v, self.c, self.sc
        dt = o.dt
        u_int, z_int, x_d, v_d, a_d, delta_prev = cs
        nu1, nu2, v_bp = m.nu1, m.nu2, m.v_bp
        theta, z, r_x = x[14], x[12], x[9]
        down = m.down
        zdot = down[0] * nu1[0] + down[1] * nu1[1] + down[2] * nu1[2]
        q_dp = 0.5 * self.e.rho_w * m.flow.U2 * v.A_dp * v.C_dp
        if o.actuation == "manual":
            thrust, e_u = self.man.thrust, 0.0
        else:
            e_u = c.u_ref - nu1[0]
            thrust = self.kp_u * e_u + self.ki_u * u_int
        z_ref = sc.z_step if sc.t_dive <= t < sc.t_rise else 0.0
        e_z = x_d - z
        # eq 3.34, capped at control.theta_cap_deg (the package caps it since the planes alone
        # drive eq 3.34 to 90 deg at speed)
        th_max = min(self.theta_max(m, q_dp), math.radians(c.theta_cap_deg))
        drag = m.drag + q_dp * delta_prev**2
        lift = m.lift - q_dp * delta_prev
        if o.reference == "pitch_sine":
            theta_d = math.radians(sc.pitch_amp_deg) * math.sin(2.0 * math.pi * t / sc.pitch_period_s)
        elif o.reference == "pitch_const":
            theta_d = math.radians(sc.pitch_cmd_deg)
        else:
            theta_d = self.pitch_demand(e_z, zdot, z_int, th_max, thrust, drag, lift)
        if o.actuation in ("mma", "combined"):
            tb = min(max(theta_d, -self.th_mma), self.th_mma)
            r_d = -(v.m_v / v.m_p) * v.r_bg[2] * math.tan(tb)
        elif o.actuation == "manual":
            r_d = min(max(self.man.r_px, -v.r_max), v.r_max)
        else:
            r_d = 0.0
        fx = self.kp_mm * (r_d - r_x) - self.kd_mm * v_bp[0]
        tau_p = np.array([-v.m_p * self.g * down[0] + fx, -v.m_p * self.g * down[1],
                          -v.m_p * self.g * down[2]])
        if o.actuation in ("dp", "combined"):
            k = -v.r_bdp[0] * q_dp
            authority = (-1e-9 if k < 0 else 1e-9) if abs(k) < 1e-9 else k
            moment = 0.0
            if o.dive_plane_law in ("explicit", "pd_ff"):
                moment += self.g * (v.m_p * r_x * math.cos(theta_d) + v.m_v * v.r_bg[2] * math.sin(theta_d))
            if o.dive_plane_law in ("pd", "pd_ff"):
                moment += self.kp_th * (theta_d - theta) - self.kd_th * nu2[1]
            delta = min(max(moment / authority, -self.delta_max), self.delta_max)
        elif o.actuation == "manual":
            delta = math.radians(self.man.delta_dp_deg)
        else:
            delta = 0.0
        if t >= self.fail.stuck_from_s:
            delta = math.radians(self.fail.stuck_dp_deg)
        z_int_n = z_int
        if o.reference == "depth_steps" and o.depth_law in ("ilos", "pi_sat"):
            z_int_n = z_int + dt * self.z_int_rate(e_z, z_int, v_d, thrust, drag, lift)
        w, zeta = c.omega_ref, c.zeta_ref
        jerk = w**3 * (z_ref - x_d) - (2.0 * zeta + 1.0) * w**2 * v_d - (2.0 * zeta + 1.0) * w * a_d
        cs_next = [u_int + dt * e_u, z_int_n, x_d + dt * v_d,
                   min(max(v_d + dt * a_d, -c.v_ref_max), c.v_ref_max), a_d + dt * jerk, delta]
        extras = dict(z_ref=z_ref, z_d=x_d, e_z=e_z, zdot=zdot, theta_d=theta_d, theta_max=th_max,
                      r_d=r_d, q_dp=q_dp)
        return (tau_p, thrust, delta), cs_next, extras

    # --- loop --------------------------------------------------------------------------------
    def initial(self):
        x = np.zeros(16)
        x[12] = self.sc.z0
        cs = [0.0, self.z_int0, self.sc.z0, 0.0, 0.0, 0.0]
        return x, cs

    def sample(self, t, x, m, cs, ex, u):
        nu1, nu2 = m.nu1, m.nu2
        tau_p, thrust, delta = u
        return (t, x[10], x[11], x[12], ex["z_ref"], ex["z_d"], ex["e_z"], ex["zdot"],
                x[14] * RAD2DEG, ex["theta_d"] * RAD2DEG, ex["theta_max"] * RAD2DEG,
                x[13] * RAD2DEG, x[15] * RAD2DEG, nu1[0], nu1[1], nu1[2], nu2[0], nu2[1], nu2[2],
                math.sqrt(m.flow.U2), x[9], m.v_bp[0], ex["r_d"], delta * RAD2DEG, thrust,
                ex["q_dp"] * delta**2, cs[1],
                0.0, 0.0, 0.0,  # delta_rudder_deg, psi_d_deg, e_y: the port has no rudder
                tau_p[0], x[12],  # ideal sensors: z_meas = z
                math.atan2(-self.m_p * x[9], self.m_v * self.v.r_bg[2]) * RAD2DEG,  # eq 3.24 phase
                0.0,  # rpm: the thesis vehicle has no propeller model
                0.0, 0.0, 0.0)  # vbd_cc, battery_x_cm, battery_roll_deg: no glider

    def step(self, k, x, cs):
        """One dt from step index k: returns (x, cs, m, u, extras) with the pre-step m/u/extras."""
        o = self.opts
        dt = o.dt
        t = k * dt
        m = self.measure(x)
        u, cs_next, ex = self.control(t, x, m, cs)
        k1 = self.rhs(x, u, m)
        if o.integrator == "euler":
            x_new = x + dt * k1
        else:
            k2 = self.rhs(x + 0.5 * dt * k1, u)
            k3 = self.rhs(x + 0.5 * dt * k2, u)
            k4 = self.rhs(x + dt * k3, u)
            x_new = x + dt * ((k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0)
        return self.end_stop(x_new), cs_next, m, u, ex

    def diverging(self, x, m):
        sc = self.sc
        ok = (np.all(np.isfinite(x)) and np.all(np.abs(m.nu1) < sc.max_speed)
              and np.all(np.abs(m.nu2) < sc.max_rate))
        return not ok


def simulate(params, opts, n_steps=None):
    """Serial run; returns (dict channel -> array over the samples, the `Model`).

    Samples at t = 0, output_every_s, ..., t_end (as `mmauv_jax.simulate`'s trace). A diverged
    run stops changing (as in the JAX rollout) and is not stepped further.
    """
    model = Model(params, opts)
    n = opts.n_steps if n_steps is None else n_steps
    every = opts.steps_per_sample
    x, cs = model.initial()
    rows = []
    diverged = False
    for k in range(n + 1):
        if k % every == 0 or k == n:
            m = model.measure(x)
            u, _, ex = model.control(k * opts.dt, x, m, cs)
            if k % every == 0:
                rows.append(model.sample(k * opts.dt, x, m, cs, ex, u))
        if k == n:
            break
        if diverged:
            continue
        x_new, cs_new, m, _, _ = model.step(k, x, cs)
        if model.diverging(x, m):
            diverged = True
            continue
        x, cs = x_new, cs_new
    cols = np.array(rows, dtype=float).T
    return dict(zip(CHANNELS, cols)), model


def time_steps(params, opts, n_steps):
    """Wall time of n_steps serial steps (no sampling), for the throughput table."""
    import time

    model = Model(params, opts)
    x, cs = model.initial()
    t0 = time.perf_counter()
    for k in range(n_steps):
        x, cs, _, _, _ = model.step(k, x, cs)
    return time.perf_counter() - t0
