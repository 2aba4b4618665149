"""Plant: the 9-DOF momentum model of the hull with a moving point mass on a rail.

Equations (thesis numbering):
* mass matrix M(r_bp) eq 2.16-2.22, box inertia eq 2.24-2.27, momenta P = M nu eq 2.28-2.29;
* momentum rates eq 2.38-2.40 (Coriolis eq 2.42, restoring in component form, damping
  D = M(r_bp) D* eq 2.93-2.95), nu = M^-1 P eq 2.34, r_bp' = v_bp eq 2.35, eta' = J nu eq 2.36;
* lift/drag in the flow frame eq 2.48-2.53 (R_f^b eq 2.4), dive-plane force eq 2.101 at r_bdp,
  thrust along x_b through CO (eq 2.98, 3.1).

Modelling choices (DESIGN.md): the mass rides a rail along x_b: it is locked in body y/z by
constraint forces on the point-mass rows (internal forces, so P_v and H do not see them), and
held in [-r_max, r_max] by inelastic end stops (`end_stop`). The state therefore carries only
r_bp,x. Velocities come from the constant 6x6 vehicle system (factored once per parameter set)
instead of a 9x9 solve:
    [[m_v I + A11, -m_v S(r_bg)], [m_v S(r_bg), I_b + A22]] [nu1; nu2] = [P_v - P_p; H - r x P_p],
    v_bp = P_p / m_p - nu1 + r x nu2.

State `x` (a tuple of 16 scalars): P (9: P_p, P_v, H), r_bp,x, eta (6: x, y, z, phi, theta, psi).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.model.kinematics import (
    Attitude,
    Stage,
    add,
    attitude,
    body_to_ned,
    cross,
    cross_x,
    direct,
    euler_rates,
    gravity_direction_body,
    ned_to_body,
    scale,
    sub,
)
from mmauv_jax.xla import vmath as vm

# Velocity-level (Baumgarte) stabilisation of the rail constraint, 1/s. The constraint force
# makes d/dt v_bp,y = d/dt v_bp,z = -RAIL_RATE * v_bp,y/z, so round-off and integrator drift
# decay instead of accumulating. It is zero on the constraint manifold (the test vectors).
RAIL_RATE = 10.0
_TINY = 1e-12


class Plant(NamedTuple):
    """Per-run constants of the plant, computed once outside the time loop (all scalars)."""

    m_v: object
    m_p: object
    g: object
    rho: object
    buoy: object  # rho_w V g, N
    weight_net: object  # (m_v + m_p) g - rho V g, N (tau_g of eq 4.33)
    r_weight: tuple  # m_v g r_bg - buoy r_bb, N m: arm of the hull's weight and buoyancy
    r_bg: object  # (3,) vectors, m
    r_bb: object
    r_bl: object
    r_bdp: object
    r_max: object
    added1: tuple  # (X_udot, Y_vdot, Z_wdot)
    added2: tuple  # (K_pdot, M_qdot, N_rdot)
    inertia: tuple  # (I_xx, I_yy, I_zz), eq 2.25-2.27
    dstar1: tuple  # base damping D* on (u, v, w), eq 2.93
    dstar2: tuple  # base damping D* on (p, q, r)
    kinv: tuple  # 6x6 nested tuple: inverse of the constant vehicle block
    bpoly: tuple  # (B0, B1, B2), 3x3 nested tuples, of B(r_x) = B0 + r_x B1 + r_x^2 B2
    current_ned: object  # (3,), m/s
    A_cd: object
    A_cl: object
    Cd: object
    Cl_max: object
    alpha_stall: object
    alpha_max: object
    A_dp: object
    C_dp: object
    damping_vehicle_rows_only: bool
    # derived per-run constants, so that the step multiplies instead of dividing or re-forming
    # products of parameters (computed once in `plant_constants`, outside the time loop)
    inv_m_p: object = None  # 1 / m_p
    q_drag: object = None  # 1/2 rho A_cd Cd: hull drag per U_r^2 |alpha|, eq 2.49-2.51
    q_lift: object = None  # 1/2 rho A_cl: hull lift per U_r^2 C_L, eq 2.49
    q_dp: object = None  # 1/2 rho A_dp C_dp: plane force per U_r^2 and rad, eq 2.101
    cl_pre: object = None  # Cl_max / alpha_stall: lift slope before stall, eq 2.53
    cl_post: object = None  # Cl_max / (alpha_max - alpha_stall): slope after stall


def box_inertia(m_v, length, width, height):
    """(I_xx, I_yy, I_zz) of eq 2.25-2.27 as printed (I_xx uses b^2 + l^2)."""
    return (
        m_v * (width**2 + length**2) / 12.0,
        m_v * (length**2 + height**2) / 12.0,
        m_v * (height**2 + width**2) / 12.0,
    )


def base_damping(vp, ep, inertia):
    """D* of eq 2.93: 1/T for surge, sway, heave, yaw; 2 zeta omega for roll and pitch.

    omega = sqrt(-G*/M_i) with G* = -r_bg,z m_v g (eq 2.90, 2.92) and M_i = I_ii + added
    inertia (the decoupled inertias listed under eq 2.87).
    """
    spring = vp.r_bg[2] * vp.m_v * ep.g
    w_roll = jnp.sqrt(jnp.maximum(spring / (inertia[0] + vp.K_pdot), 0.0))
    w_pitch = jnp.sqrt(jnp.maximum(spring / (inertia[1] + vp.M_qdot), 0.0))
    d1 = (1.0 / vp.T_surge, 1.0 / vp.T_sway, 1.0 / vp.T_heave)
    d2 = (2.0 * vp.zeta_roll * w_roll, 2.0 * vp.zeta_pitch * w_pitch, 1.0 / vp.T_yaw)
    return d1, d2


def skew(v):
    """S(v) as a 3x3 array (only used outside the time loop)."""
    return jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]], dtype=v.dtype)


def vehicle_block(m_v, r_bg, added1, added2, inertia):
    """The constant 6x6 matrix K of the structured solve (module docstring)."""
    dtype = r_bg.dtype
    eye = jnp.eye(3, dtype=dtype)
    s = skew(r_bg)
    a11 = m_v * eye + jnp.diag(jnp.stack(added1))
    a22 = jnp.diag(jnp.stack(inertia)) + jnp.diag(jnp.stack(added2))
    return jnp.block([[a11, -m_v * s], [m_v * s, a22]])


def mass_matrix(m_v, m_p, r_bp, r_bg, added1, added2, inertia):
    """Full 9x9 M(r_bp) of eq 2.17 (for tests and analysis, never in the time loop)."""
    dtype = r_bg.dtype
    eye = jnp.eye(3, dtype=dtype)
    sp, sg = skew(r_bp), skew(r_bg)
    a11 = jnp.diag(jnp.stack(added1))
    a22 = jnp.diag(jnp.stack(added2))
    ib = jnp.diag(jnp.stack(inertia))
    return jnp.block([
        [m_p * eye, m_p * eye, -m_p * sp],
        [m_p * eye, (m_v + m_p) * eye + a11, -m_p * sp - m_v * sg],
        [m_p * sp, m_p * sp + m_v * sg, ib - m_p * sp @ sp + a22],
    ])


def _split(a):
    """An (n,) array as a tuple of scalars (so that under vmap each is a contiguous (B,) array)."""
    return tuple(a[i] for i in range(a.shape[0]))


def _mat_mul(a, b):
    """Product of two nested-tuple matrices (n x k)(k x m)."""
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0])))
                 for i in range(len(a)))


def _mat_sub(a, b):
    return tuple(tuple(x - y for x, y in zip(ra, rb)) for ra, rb in zip(a, b))


def _mat3_inv(a):
    """3x3 inverse by the adjugate (nested tuples)."""
    c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1]
    c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2]
    c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0]
    inv_det = 1.0 / (a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02)
    return (
        (c00 * inv_det, (a[0][2] * a[2][1] - a[0][1] * a[2][2]) * inv_det,
         (a[0][1] * a[1][2] - a[0][2] * a[1][1]) * inv_det),
        (c01 * inv_det, (a[0][0] * a[2][2] - a[0][2] * a[2][0]) * inv_det,
         (a[0][2] * a[1][0] - a[0][0] * a[1][2]) * inv_det),
        (c02 * inv_det, (a[0][1] * a[2][0] - a[0][0] * a[2][1]) * inv_det,
         (a[0][0] * a[1][1] - a[0][1] * a[1][0]) * inv_det),
    )


def _skew_tuple(v):
    """S(v) of eq 2.5 as nested tuples (v x w = S(v) w)."""
    return ((0.0, -v[2], v[1]), (v[2], 0.0, -v[0]), (-v[1], v[0], 0.0))


def vehicle_block_inverse(m_v, r_bg, added1, added2, inertia, stage: Stage = direct):
    """K^-1 of the constant 6x6 K = [[A, -m_v S], [m_v S, J]] (module docstring), nested tuples.

    A = m_v I + diag(added1) and J = diag(inertia + added2) are diagonal, so the block inverse
    needs only the 3x3 Schur complement Sc = J + m_v^2 S A^-1 S (S = S(r_bg)):
    K^-1 = [[A^-1 - m_v^2 A^-1 S Sc^-1 S A^-1, m_v A^-1 S Sc^-1], [-m_v Sc^-1 S A^-1, Sc^-1]].
    Written out on scalars: a few fused kernels, where `jnp.linalg.inv` of a batch of (6, 6)
    matrices compiled an LU loop and its triangular solves (compile time), and indexing its
    (B, 6, 6) result in the time loop read strided memory (run time).
    `stage` (stages.make_stage) evaluates each product once: every entry of K^-1 and of the
    rail compliance is a chain through S A^-1 S, Sc^-1 and the off-diagonal blocks, which XLA
    otherwise copies into the fusion of each of the 63 entries.
    """
    a_inv = tuple(1.0 / (m_v + a) for a in added1)
    s = _skew_tuple(r_bg)
    a_inv_s = tuple(tuple(a_inv[i] * s[i][j] for j in range(3)) for i in range(3))  # A^-1 S
    s_a_inv = tuple(tuple(s[i][j] * a_inv[j] for j in range(3)) for i in range(3))  # S A^-1
    sas = stage(lambda: _mat_mul(s, a_inv_s))
    sc = tuple(tuple((inertia[i] + added2[i] if i == j else 0.0) + m_v * m_v * sas[i][j]
                     for j in range(3)) for i in range(3))
    q22 = stage(lambda: _mat3_inv(sc))
    q12, q21 = stage(lambda: (
        tuple(tuple(m_v * x for x in row) for row in _mat_mul(a_inv_s, q22)),
        tuple(tuple(-m_v * x for x in row) for row in _mat_mul(q22, s_a_inv))))
    corr = stage(lambda: _mat_mul(q12, s_a_inv))  # m_v A^-1 S Sc^-1 S A^-1
    q11 = tuple(tuple((a_inv[i] if i == j else 0.0) - m_v * corr[i][j] for j in range(3))
                for i in range(3))
    return q11, q12, q21, q22


def plant_constants(params, damping_vehicle_rows_only: bool = False,
                    stage: Stage = direct) -> Plant:
    """Derived plant constants of one run (call inside jit, outside the scan); `stage` is
    passed to `vehicle_block_inverse`."""
    vp, ep = params.vehicle, params.environment
    inertia = box_inertia(vp.m_v, vp.length, vp.width, vp.height)
    added1 = (vp.X_udot, vp.Y_vdot, vp.Z_wdot)
    added2 = (vp.K_pdot, vp.M_qdot, vp.N_rdot)
    r_bg = _split(vp.r_bg)
    q11, q12, q21, q22 = vehicle_block_inverse(vp.m_v, r_bg, added1, added2, inertia, stage)
    kinv = tuple(a + b for a, b in zip(q11, q12)) + tuple(a + b for a, b in zip(q21, q22))
    # B(r) = I/m_p + [I, -S(r)] K^-1 [I; S(r)] with S(r) = r_x E, E = S(e_x)
    e = _skew_tuple((1.0, 0.0, 0.0))
    b0 = tuple(tuple((1.0 / vp.m_p if i == j else 0.0) + q11[i][j] for j in range(3))
               for i in range(3))
    b1 = _mat_sub(_mat_mul(q12, e), _mat_mul(e, q21))
    b2 = tuple(tuple(-x for x in row) for row in _mat_mul(_mat_mul(e, q22), e))
    volume = jnp.where(vp.neutral_buoyancy > 0.5, (vp.m_v + vp.m_p) / ep.rho_w,
                       vp.length * vp.width * vp.height)
    buoy = ep.rho_w * volume * ep.g
    d1, d2 = base_damping(vp, ep, inertia)
    alpha_stall, alpha_max = jnp.deg2rad(vp.alpha_stall_deg), jnp.deg2rad(vp.alpha_max_deg)
    return Plant(
        m_v=vp.m_v, m_p=vp.m_p, g=ep.g, rho=ep.rho_w, buoy=buoy,
        weight_net=(vp.m_v + vp.m_p) * ep.g - buoy,
        r_weight=_split(vp.m_v * ep.g * vp.r_bg - buoy * vp.r_bb),
        r_bg=r_bg, r_bb=_split(vp.r_bb), r_bl=_split(vp.r_bl), r_bdp=_split(vp.r_bdp),
        r_max=vp.r_max, added1=added1, added2=added2,
        inertia=inertia, dstar1=d1, dstar2=d2,
        # vectors and matrices as tuples of scalars: under vmap each is a contiguous (B,) array
        # (indexing (B, 3) or (B, 6, 6) arrays in the time loop read strided memory)
        kinv=kinv, bpoly=(b0, b1, b2),
        current_ned=_split(ep.current_ned),
        A_cd=vp.A_cd, A_cl=vp.A_cl, Cd=vp.Cd, Cl_max=vp.Cl_max,
        alpha_stall=alpha_stall, alpha_max=alpha_max,
        A_dp=vp.A_dp, C_dp=vp.C_dp,
        damping_vehicle_rows_only=damping_vehicle_rows_only,
        inv_m_p=1.0 / vp.m_p,
        q_drag=0.5 * ep.rho_w * vp.A_cd * vp.Cd,
        q_lift=0.5 * ep.rho_w * vp.A_cl,
        q_dp=0.5 * ep.rho_w * vp.A_dp * vp.C_dp,
        cl_pre=vp.Cl_max / alpha_stall,
        cl_post=vp.Cl_max / (alpha_max - alpha_stall),
    )


def _kinv_apply(k, a):
    return tuple(sum(k[i][j] * a[j] for j in range(6)) for i in range(6))


def rail_compliance(c: Plant, r_x):
    """B(r_x) = d v_bp / d P_p (inverse effective mass of the point mass), 3x3 nested tuple."""
    b0, b1, b2 = c.bpoly
    r2 = r_x * r_x
    return tuple(tuple(b0[i][j] + r_x * b1[i][j] + r2 * b2[i][j] for j in range(3)) for i in range(3))


class Velocities(NamedTuple):
    v_bp: tuple  # point-mass velocity relative to the hull, {b}, m/s
    nu1: tuple  # (u, v, w), m/s
    nu2: tuple  # (p, q, r), rad/s


def velocities(c: Plant, P, r_x) -> Velocities:
    """nu = M(r_bp)^-1 P (eq 2.34) by the structured solve; P is a 9-tuple."""
    pp, pv, h = P[0:3], P[3:6], P[6:9]
    rhs = sub(pv, pp) + sub(h, cross_x(r_x, pp))
    nuv = _kinv_apply(c.kinv, rhs)
    nu1, nu2 = nuv[0:3], nuv[3:6]
    v_bp = add(sub(scale(c.inv_m_p, pp), nu1), cross_x(r_x, nu2))
    return Velocities(v_bp, nu1, nu2)


def momenta(c: Plant, v_bp, nu1, nu2, r_x):
    """P = M(r_bp) nu (eq 2.28), written out by blocks of eq 2.17; returns a 9-tuple."""
    m_p, m_v = c.m_p, c.m_v
    pp = scale(m_p, sub(add(v_bp, nu1), cross_x(r_x, nu2)))
    pv = add(pp, scale(m_v, nu1), tuple(a * n for a, n in zip(c.added1, nu1)),
             scale(-m_v, cross(c.r_bg, nu2)))
    h = add(cross_x(r_x, pp), scale(m_v, cross(c.r_bg, nu1)),
            tuple((i + a) * n for i, a, n in zip(c.inertia, c.added2, nu2)))
    return pp + pv + h


def smooth_abs(x, eps):
    return jnp.sqrt(x * x + eps * eps)


def lift_coefficient(alpha, c: Plant):
    """C_L(alpha) of eq 2.53, odd in alpha; zero beyond alpha_max (no lift past the plate)."""
    a = jnp.abs(alpha)
    pre = c.cl_pre * a
    post = c.cl_post * (c.alpha_max - a)
    cl = jnp.where(a < c.alpha_stall, pre, jnp.maximum(post, 0.0))
    return jnp.sign(alpha) * cl


class Flow(NamedTuple):
    """Relative flow at CO (DESIGN choice 6): U_r, alpha, and the trig of alpha and beta."""

    U2: object
    alpha: object
    ca: object
    sa: object
    cb: object
    sb: object


def relative_flow(nu_r1) -> Flow:
    """U_r = |nu1 - v_c^b|, alpha = atan2(w_r, u_r), beta = asin(v_r / U_r).

    cos/sin of alpha and beta come from ratios of the components, not from trig calls, and every
    division is guarded so that U_r = 0 (start-up) gives alpha = beta = 0 with finite gradients.
    One reciprocal per norm serves both ratios (two divisions per step instead of four).
    """
    u, v, w = nu_r1
    uw2 = u * u + w * w
    U2 = uw2 + v * v
    uw_ok = uw2 > _TINY
    U_ok = U2 > _TINY
    uw = jnp.sqrt(jnp.where(uw_ok, uw2, 1.0))
    inv_uw = 1.0 / uw
    inv_U = 1.0 / jnp.sqrt(jnp.where(U_ok, U2, 1.0))
    ca = jnp.where(uw_ok, u * inv_uw, 1.0)
    sa = jnp.where(uw_ok, w * inv_uw, 0.0)
    cb = jnp.where(U_ok, uw * inv_U, 1.0)
    sb = jnp.where(U_ok, v * inv_U, 0.0)
    alpha = jnp.where(uw_ok, vm.atan2(jnp.where(uw_ok, w, 0.0), jnp.where(uw_ok, u, 1.0)), 0.0)
    return Flow(U2, alpha, ca, sa, cb, sb)


def flow_to_body(f: Flow, fx, fz):
    """R_f^b (fx, 0, fz) with R_f^b of eq 2.4."""
    return (f.cb * f.ca * fx - f.sa * fz, f.sb * fx, f.cb * f.sa * fx + f.ca * fz)


def hull_lift_drag(c: Plant, f: Flow, smooth: bool = False):
    """Drag and lift magnitudes (N) of eq 2.49, C_D = Cd |alpha| (eq 2.51), C_L eq 2.53."""
    abs_alpha = smooth_abs(f.alpha, 1e-3) if smooth else jnp.abs(f.alpha)
    drag = c.q_drag * f.U2 * abs_alpha
    lift = c.q_lift * f.U2 * lift_coefficient(f.alpha, c)
    return drag, lift


def dive_plane_pressure(c: Plant, U2):
    """1/2 rho U_r^2 A_dp C_dp (N per rad of deflection)."""
    return c.q_dp * U2


def dive_plane_force(c: Plant, f: Flow, delta):
    """Dive-plane force in {b} (eq 2.101): drag q delta^2, lift +q delta (delta>0: tail down)."""
    qd = dive_plane_pressure(c, f.U2)
    return flow_to_body(f, -qd * delta * delta, qd * delta), qd * delta * delta, qd * delta


class Forces(NamedTuple):
    """Parts of P' (each a 9-tuple unless noted) and scalars the controllers and metrics use."""

    coriolis: tuple
    restoring: tuple
    damping: tuple  # already with its minus sign: -D nu_r
    env: tuple  # 3, body, at CO
    dp: tuple  # 3, body
    thrust: tuple  # 3, body
    tau_p: tuple  # 3
    hull_drag: object
    hull_lift: object
    dp_drag: object
    dp_lift: object


class Controls(NamedTuple):
    """Actuator inputs held over one step: force on the mass (3, N), thrust (N), plane angle (rad)."""

    tau_p: tuple
    thrust: object
    delta: object


class Measurement(NamedTuple):
    """What one evaluation of the plant needs and the controllers measure, computed once."""

    vel: Velocities
    att: Attitude
    nu_r1: tuple  # velocity relative to the water, {b}
    flow: Flow
    hull_drag: object  # N
    hull_lift: object  # N


def measure(c: Plant, x, smooth: bool = False, stage: Stage = direct) -> Measurement:
    """Velocities, attitude trig, relative flow and hull lift/drag at state x.

    `stage` (see `stages.make_stage`) evaluates the attitude trig, then everything else, as
    two units whose results every consumer reads instead of recomputing: the six sin/cos, the
    6x6 solve, the two norms and atan2(w_r, u_r) are shared by nearly every output of the step.
    """
    eta = x[10:16]
    att = attitude(eta[3], eta[4], eta[5], stage=stage)

    def rest():
        vel = velocities(c, x[0:9], x[9])
        nu_r1 = sub(vel.nu1, ned_to_body(att, c.current_ned))
        flow = relative_flow(nu_r1)
        hull_drag, hull_lift = hull_lift_drag(c, flow, smooth)
        return Measurement(vel, att, nu_r1, flow, hull_drag, hull_lift)

    return stage(rest)


def forces(c: Plant, x, m: Measurement, u: Controls) -> Forces:
    """All parts of eq 2.38-2.40 except the rail constraint force."""
    P = x[0:9]
    r_x = x[9]
    pp, pv, h = P[0:3], P[3:6], P[6:9]
    v_bp, nu1, nu2 = m.vel
    # Coriolis and centripetal terms, eq 2.42
    cor = scale(-1.0, cross(nu2, pp)) + scale(-1.0, cross(nu2, pv)) + scale(
        -1.0, add(cross(nu1, pv), cross(nu2, h)))
    # restoring forces in component form (DESIGN choice 7), eq 2.38-2.40
    # f_p, f_g, f_b are multiples of the down axis: their moments about CO are one cross product
    # with the per-run weighted arm c.r_weight = m_v g r_bg - buoy r_bb, plus the mass's own
    # r_bp x f_p
    down = gravity_direction_body(m.att)
    f_p = scale(c.m_p * c.g, down)
    f_v = scale(c.weight_net, down)  # f_p + f_g + f_b = ((m_v + m_p) g - buoy) down
    rest = f_p + f_v + add(cross_x(r_x, f_p), cross(c.r_weight, down))
    # damping D nu_r with D = M(r_bp) D* (eq 2.93-2.95), on the velocity relative to the water
    a1 = tuple(d * n for d, n in zip(c.dstar1, m.nu_r1))
    a2 = tuple(d * n for d, n in zip(c.dstar2, nu2))
    dmp = momenta(c, (0.0, 0.0, 0.0), a1, a2, r_x)
    if c.damping_vehicle_rows_only:
        dmp = (0.0, 0.0, 0.0) + dmp[3:]
    dmp = tuple(-d for d in dmp)
    # lift and drag (eq 2.48-2.53) and dive-planes (eq 2.101), all at the relative flow
    env = flow_to_body(m.flow, -m.hull_drag, -m.hull_lift)
    dp, dp_drag, dp_lift = dive_plane_force(c, m.flow, u.delta)
    thrust = (u.thrust, 0.0, 0.0)
    return Forces(cor, rest, dmp, env, dp, thrust, u.tau_p, m.hull_drag, m.hull_lift,
                  dp_drag, dp_lift)


def momentum_rates_free(c: Plant, x, fr: Forces):
    """P' of eq 2.38-2.40 without the rail constraint force (9-tuple)."""
    # the thruster acts along x_b through CO (DESIGN choice 6): no moment
    ext = fr.tau_p + add(fr.env, fr.dp, fr.thrust) + add(cross(c.r_bl, fr.env),
                                                         cross(c.r_bdp, fr.dp))
    return tuple(a + b + d + e for a, b, d, e in zip(fr.coriolis, fr.restoring, fr.damping, ext))


def velocity_rates(c: Plant, x, vel: Velocities, Pdot):
    """nu' = d/dt M(r)^-1 P for a given P' (eq 2.34 differentiated, with r' = (v_bp,x, 0, 0))."""
    P = x[0:9]
    r_x = x[9]
    pp = P[0:3]
    ppd, pvd, hd = Pdot[0:3], Pdot[3:6], Pdot[6:9]
    rd = vel.v_bp[0]
    rhs = sub(pvd, ppd) + sub(hd, add(cross_x(rd, pp), cross_x(r_x, ppd)))
    nuvd = _kinv_apply(c.kinv, rhs)
    nu1d, nu2d = nuvd[0:3], nuvd[3:6]
    vd = add(sub(scale(c.inv_m_p, ppd), nu1d), cross_x(rd, vel.nu2), cross_x(r_x, nu2d))
    return vd + nu1d + nu2d


def rail_force(c: Plant, x, vel: Velocities, Pdot_free):
    """Constraint force (0, l_y, l_z) on the mass that holds it on the rail.

    Solves B_yz l = -(v'_bp,yz(free) + RAIL_RATE v_bp,yz) with B the compliance of the mass.
    """
    nud = velocity_rates(c, x, vel, Pdot_free)
    b = rail_compliance(c, x[9])
    ay = nud[1] + RAIL_RATE * vel.v_bp[1]
    az = nud[2] + RAIL_RATE * vel.v_bp[2]
    inv_det = 1.0 / (b[1][1] * b[2][2] - b[1][2] * b[2][1])
    ly = -(b[2][2] * ay - b[1][2] * az) * inv_det
    lz = -(-b[2][1] * ay + b[1][1] * az) * inv_det
    return ly, lz


class Rates(NamedTuple):
    xdot: tuple  # 16-tuple: P', r_x', eta'
    forces: Forces
    vel: Velocities
    rail: tuple  # (l_y, l_z), N


def plant_rhs(c: Plant, x, u: Controls, smooth: bool = False,
              m: Measurement | None = None, stage: Stage = direct) -> Rates:
    """x' = f(x, u): momentum rates with the rail force, r_x' = v_bp,x, eta' = J(eta) nu.

    `m` may carry a `measure(c, x)` already computed for the same x (the controller's); `stage`
    is passed to `measure` when it is not.
    """
    if m is None:
        m = measure(c, x, smooth, stage=stage)
    vel, att = m.vel, m.att
    fr = forces(c, x, m, u)
    # staged: the rail force needs all nine free rates, and P_p,y/z' need the rail force
    pd = stage(lambda: momentum_rates_free(c, x, fr))
    ly, lz = rail_force(c, x, vel, pd)
    pd = (pd[0], pd[1] + ly, pd[2] + lz) + pd[3:]
    pos_dot = body_to_ned(att, vel.nu1)
    ang_dot = euler_rates(att, vel.nu2)
    xdot = pd + (vel.v_bp[0],) + pos_dot + ang_dot
    return Rates(xdot, fr, vel, (ly, lz))


def end_stop(c: Plant, x, stage: Stage = direct):
    """Inelastic end stops at +-r_max: clamp r_x and remove the outward velocity by an impulse.

    The impulse J acts on the mass only (internal: P_v and H keep their values). It is chosen so
    that v_bp,x becomes 0 while v_bp,y/z stay unchanged: J_yz = -B_yz^-1 B_yz,x J_x and
    J_x = -v_x / (B_xx - B_x,yz B_yz^-1 B_yz,x).
    """
    P = x[0:9]
    r_x = x[9]
    r_new = jnp.clip(r_x, -c.r_max, c.r_max)
    hit = r_new != r_x
    vel = velocities(c, P, r_new)
    vx = vel.v_bp[0]
    outward = hit & (vx * (r_x - r_new) > 0.0)

    def impulse():
        b = rail_compliance(c, r_new)
        inv_det = 1.0 / (b[1][1] * b[2][2] - b[1][2] * b[2][1])
        # s = B_yz^-1 B_yz,x
        sy = (b[2][2] * b[1][0] - b[1][2] * b[2][0]) * inv_det
        sz = (-b[2][1] * b[1][0] + b[1][1] * b[2][0]) * inv_det
        beff = b[0][0] - b[0][1] * sy - b[0][2] * sz
        jx = jnp.where(outward, -vx / beff, 0.0)
        return jx, sy * jx, sz * jx

    # staged: the impulse feeds three momenta, which would each recompute it
    jx, jy, jz = stage(impulse)
    P_new = (P[0] + jx, P[1] - jy, P[2] - jz) + P[3:]
    return P_new + (r_new,) + tuple(x[10:16])


def state_from_velocities(c: Plant, v_bp, nu1, nu2, r_x, eta):
    """Plant state tuple from velocities (the mass's y/z velocity must be 0 on the rail)."""
    return momenta(c, v_bp, nu1, nu2, r_x) + (r_x,) + tuple(eta)


def batched_zero(like, dtype):
    """0 of `dtype` with the batch axes of `like` under vmap (jnp.zeros_like has none)."""
    return jnp.where(jnp.isnan(like), 0, 0).astype(dtype)


def zero_state(c: Plant, z0, dtype):
    """The state at rest at depth z0: 16 scalars (batched like z0 under vmap)."""
    # a zero that depends on z0 (XLA folds the select): under vmap the state is then batched
    # from the start, and the scan batching rule batches the step once instead of iterating
    # to a fixpoint (zeros_like(z0) would be an unbatched constant)
    z = batched_zero(z0, dtype)
    return (z,) * 9 + (z,) + (z, z, z0 + z, z, z, z)


def tree_axpy(a, x, y):
    """y + a x on tuples of arrays."""
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)
