"""Plant: the 9-DOF momentum model of the hull with a moving point mass on a rail: per-run constants,
forces, momentum rates, the right-hand side x' = f(x, u) and the end stops.

Equations (thesis numbering):
* momentum rates eq 2.38-2.40 (Coriolis eq 2.42, restoring in component form, damping
  D = M(r_bp) D* eq 2.93-2.95), nu = M^-1 P eq 2.34 (model/mass.py), r_bp' = v_bp eq 2.35,
  eta' = J nu eq 2.36;
* lift/drag in the flow frame eq 2.48-2.53 and dive-plane force eq 2.101 at r_bdp
  (model/hydrodynamics.py), thrust along x_b through CO (eq 2.98, 3.1).

Modelling choices (DESIGN.md): the mass rides a rail along x_b: it is locked in body y/z by
constraint forces on the point-mass rows (internal forces, so P_v and H do not see them), and
held in [-r_max, r_max] by inelastic end stops (`end_stop`). The state (model/state.py)
therefore carries only r_bp,x.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mmauv_jax.model import glider, mass, remus100
from mmauv_jax.model import state as st
from mmauv_jax.model.currents import current_at
from mmauv_jax.model.hydrodynamics import (
    Flow,
    dive_plane_force,
    flow_to_body,
    flow_to_body_lateral,
    hull_lift_drag,
    relative_flow,
    rudder_force,
)
from mmauv_jax.model.kinematics import (
    Attitude,
    add,
    attitude,
    body_to_ned,
    cross,
    cross_x,
    euler_rates,
    gravity_direction_body,
    ned_to_body,
    scale,
    sub,
)
from mmauv_jax.model.state import PlantState
from mmauv_jax.xla.stages import Stage, direct

# Velocity-level (Baumgarte) stabilisation of the rail constraint, 1/s. The constraint force
# makes d/dt v_bp,y = d/dt v_bp,z = -RAIL_RATE * v_bp,y/z, so round-off and integrator drift
# decay instead of accumulating. It is zero on the constraint manifold (the test vectors).
RAIL_RATE = 10.0


class Plant(NamedTuple):
    """Per-run constants of the plant, computed once outside the time loop (`plant_constants`).

    A scalar is () per run ((B,) in a batch, or () when the batch shares it); a 3-vector is a
    tuple of three such scalars, a matrix a nested tuple of them.
    """

    m_v: jax.Array  # () per run, kg: hull
    m_p: jax.Array  # () per run, kg: moving mass
    g: jax.Array  # () per run, m/s^2
    rho: jax.Array  # () per run, kg/m^3: water
    buoy: jax.Array  # () per run, N: rho_w V g
    weight_net: jax.Array  # () per run, N: (m_v + m_p) g - rho V g (tau_g of eq 4.33)
    r_weight: tuple  # 3 x () per run, N m: m_v g r_bg - buoy r_bb, arm of hull weight and buoyancy
    r_bg: tuple  # 3 x () per run, m: CG in {b}
    r_bb: tuple  # 3 x () per run, m: CB
    r_bl: tuple  # 3 x () per run, m: centre of lift
    r_bdp: tuple  # 3 x () per run, m: dive-plane
    r_max: jax.Array  # () per run, m: end stops at +-r_max
    added1: tuple  # 3 x () per run, kg: (X_udot, Y_vdot, Z_wdot)
    added2: tuple  # 3 x () per run, kg m^2: (K_pdot, M_qdot, N_rdot)
    inertia: tuple  # 3 x () per run, kg m^2: (I_xx, I_yy, I_zz), eq 2.25-2.27
    dstar1: tuple  # 3 x () per run, 1/s: base damping D* on (u, v, w), eq 2.93
    dstar2: tuple  # 3 x () per run, 1/s: base damping D* on (p, q, r)
    kinv: tuple  # 6 x 6 x () per run: inverse of the constant vehicle block (model/mass.py)
    bpoly: tuple  # (B0, B1, B2), 3 x 3 x () per run each, of B(r_x) = B0 + r_x B1 + r_x^2 B2, 1/kg
    current_ned: tuple  # 3 x () per run, m/s
    A_cd: jax.Array  # () per run, m^2: projected drag area
    A_cl: jax.Array  # () per run, m^2: wing area
    Cd: jax.Array  # () per run, 1/rad: drag slope of eq 2.51
    Cl_max: jax.Array  # () per run
    alpha_stall: jax.Array  # () per run, rad
    alpha_max: jax.Array  # () per run, rad
    A_dp: jax.Array  # () per run, m^2: dive-plane area
    C_dp: jax.Array  # () per run, 1/rad
    damping_vehicle_rows_only: bool  # Python flag (None inside simulate_batch's loop over runs)
    # derived per-run constants, so that the step multiplies instead of dividing or re-forming
    # products of parameters (computed once in `plant_constants`, outside the time loop)
    inv_m_p: jax.Array  # () per run, 1/kg: 1 / m_p
    q_drag: jax.Array  # () per run, kg/m: 1/2 rho A_cd Cd, hull drag per U_r^2 |alpha|, eq 2.49-2.51
    q_lift: jax.Array  # () per run, kg/m: 1/2 rho A_cl, hull lift per U_r^2 C_L, eq 2.49
    q_dp: jax.Array  # () per run, kg/m: 1/2 rho A_dp C_dp, plane force per U_r^2 and rad, eq 2.101
    cl_pre: jax.Array  # () per run, 1/rad: Cl_max / alpha_stall, lift slope before stall, eq 2.53
    cl_post: jax.Array  # () per run, 1/rad: Cl_max / (alpha_max - alpha_stall), after stall
    q_rudder: jax.Array  # () per run, kg/m: 1/2 rho A_rudder C_dp, rudder force per U_r^2 and rad
    munk_moment: bool = True  # Python flag like damping_vehicle_rows_only (vehicle.munk_moment)
    # static (depth m, factor) points of environment.current_profile, () for a constant current;
    # a Python value like the flags above (None inside simulate_batch's loop over runs)
    current_profile: tuple | None = ()
    # REMUS 100 (vehicle.preset, model/remus100.py): None for the thesis vehicle (static)
    remus_form: str | None = None  # Python flag: "pvs" | "physical" (Options.remus_form)
    remus: remus100.RemusConsts | None = None
    # Seaglider (vehicle.preset = "seaglider", model/glider.py): None for the other vehicles (static)
    glider: glider.GliderConsts | None = None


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


def _split(a):
    """An (n,) array as a tuple of scalars (so that under vmap each is a contiguous (B,) array)."""
    return tuple(a[i] for i in range(a.shape[0]))


def plant_constants(params, damping_vehicle_rows_only: bool = False,
                    stage: Stage = direct, munk_moment: bool = True, current_profile: tuple = (),
                    remus_form: str | None = None, is_glider: bool = False) -> Plant:
    """Derived plant constants of one run (eq 2.25-2.27, 2.34, 2.93; call inside jit, outside the
    scan); `stage` is passed to `mass.vehicle_block_inverse`. `remus_form` (static): the REMUS 100
    of model/remus100.py (spheroid inertia about CO) instead of the thesis vehicle; `is_glider`
    (static): the Seaglider of model/glider.py (spheroid inertia, flight model, VBD, roll)."""
    vp, ep = params.vehicle, params.environment
    if remus_form is None and not is_glider:
        inertia = mass.box_inertia(vp.m_v, vp.length, vp.width, vp.height)
    else:  # spheroid about CG moved to CO (parallel axes; exact for r_bg on the z axis)
        i_cg = remus100.spheroid_inertia(vp.m_v, vp.length, vp.width)
        zg2 = vp.m_v * vp.r_bg[2] ** 2
        inertia = (i_cg[0] + zg2, i_cg[1] + zg2, i_cg[2])
    added1 = (vp.X_udot, vp.Y_vdot, vp.Z_wdot)
    added2 = (vp.K_pdot, vp.M_qdot, vp.N_rdot)
    r_bg = _split(vp.r_bg)
    kinv, bpoly = mass.velocity_solve_constants(vp.m_v, vp.m_p, r_bg, added1, added2, inertia, stage)
    volume = jnp.where(vp.neutral_buoyancy > 0.5, (vp.m_v + vp.m_p) / ep.rho_w,
                       vp.length * vp.width * vp.height)
    if is_glider:  # its own volume key (default: neutral at vbd_cc = 0)
        volume = vp.volume
    buoy = ep.rho_w * volume * ep.g
    d1, d2 = base_damping(vp, ep, inertia)
    if is_glider:  # the pitch and roll springs include the battery's eccentric weight m_p g e
        d2 = glider_rotational_damping(vp, ep, inertia)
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
        kinv=kinv, bpoly=bpoly,
        current_ned=_split(ep.current_ned),
        A_cd=vp.A_cd, A_cl=vp.A_cl, Cd=vp.Cd, Cl_max=vp.Cl_max,
        alpha_stall=alpha_stall, alpha_max=alpha_max,
        A_dp=vp.A_dp, C_dp=vp.C_dp,
        damping_vehicle_rows_only=damping_vehicle_rows_only,
        munk_moment=munk_moment,
        current_profile=current_profile,
        inv_m_p=1.0 / vp.m_p,
        q_drag=0.5 * ep.rho_w * vp.A_cd * vp.Cd,
        q_lift=0.5 * ep.rho_w * vp.A_cl,
        q_dp=0.5 * ep.rho_w * vp.A_dp * vp.C_dp,
        cl_pre=vp.Cl_max / alpha_stall,
        cl_post=vp.Cl_max / (alpha_max - alpha_stall),
        q_rudder=0.5 * ep.rho_w * vp.A_rudder * vp.C_dp,
        remus_form=remus_form,
        remus=None if remus_form is None else remus100.remus_constants(
            vp, ep, r_bg, inertia, added1, added2, d1, d2),
        glider=glider.glider_constants(vp, ep) if is_glider else None,
    )


def glider_rotational_damping(vp, ep, inertia):
    """D* of eq 2.93 on (p, q, r) for the glider: 2 zeta omega in roll and pitch with the spring
    (r_bg,z m_v + e m_p) g of hull and eccentric battery, 1/T_yaw in yaw."""
    spring = (vp.r_bg[2] * vp.m_v + vp.battery_offset * vp.m_p) * ep.g
    w_roll = jnp.sqrt(jnp.maximum(spring / (inertia[0] + vp.K_pdot), 0.0))
    w_pitch = jnp.sqrt(jnp.maximum(spring / (inertia[1] + vp.M_qdot), 0.0))
    return (2.0 * vp.zeta_roll * w_roll, 2.0 * vp.zeta_pitch * w_pitch, 1.0 / vp.T_yaw)


class Forces(NamedTuple):
    """Parts of P' (eq 2.38-2.40) and scalars the controllers and metrics use; a 9-tuple is
    (force on the mass, force on the hull, moment about CO), each 3 x () per run, N and N m."""

    coriolis: tuple  # 9-tuple, eq 2.42
    restoring: tuple  # 9-tuple
    damping: tuple  # 9-tuple, already with its minus sign: -D nu_r
    env: tuple  # 3 x () per run, N: hull lift and drag, {b}, at CO
    dp: tuple  # 3 x () per run, N: dive-plane force, {b}
    thrust: tuple  # 3 x () per run, N: {b}
    tau_p: tuple  # 3 x () per run, N: actuator force on the mass, {b}
    hull_drag: jax.Array  # () per run, N
    hull_lift: jax.Array  # () per run, N
    dp_drag: jax.Array  # () per run, N
    dp_lift: jax.Array  # () per run, N
    rudder: tuple | None = None  # 3 x () per run, N: rudder force, {b}; None: no rudder (static)
    side: tuple | None = None  # 3 x () per run, N: the glider's side force, {b}; None: no glider


class Controls(NamedTuple):
    """Actuator inputs held over one step."""

    tau_p: tuple  # 3 x () per run, N: force on the mass, {b}
    thrust: jax.Array  # () per run, N: along x_b
    delta: jax.Array  # () per run, rad: dive-plane angle (> 0: tail down)
    # rad: rudder angle (> 0: tail to starboard); None: the vehicle has no rudder (a static
    # switch, vehicle.rudder: the rudderless program is the thesis's)
    delta_rudder: jax.Array | None = None
    rpm: jax.Array | None = None  # rpm: REMUS propeller speed (None: the thesis's thruster force)
    # Seaglider (None for the other vehicles): the buoyancy engine's volume change (cc, > 0 more
    # buoyant) and the battery's rotation about x_b (rad, > 0: its CG to starboard)
    vbd_cc: jax.Array | None = None
    battery_roll: jax.Array | None = None


class Measurement(NamedTuple):
    """What one evaluation of the plant needs and the controllers measure, computed once."""

    vel: mass.Velocities
    att: Attitude
    nu_r1: tuple  # 3 x () per run, m/s: velocity relative to the water, {b}
    flow: Flow
    hull_drag: jax.Array  # () per run, N
    hull_lift: jax.Array  # () per run, N
    hull_side: jax.Array | None = None  # () per run, N: the glider's side force (None: no glider)


def measure(c: Plant, x: PlantState, smooth: bool = False, stage: Stage = direct) -> Measurement:
    """Velocities (eq 2.34), attitude trig, relative flow and hull lift/drag (eq 2.49) at state x.

    `stage` (see `stages.make_stage`) evaluates the attitude trig, then everything else, as
    two units whose results every consumer reads instead of recomputing: the six sin/cos, the
    6x6 solve, the two norms and atan2(w_r, u_r) are shared by nearly every output of the step.
    """
    att = attitude(x.phi, x.theta, x.psi, stage=stage)

    def rest():
        vel = mass.velocities(c, st.momenta(x), x.r_px)
        nu_r1 = sub(vel.nu1, ned_to_body(att, current_at(c.current_ned, x.z, c.current_profile)))
        flow = relative_flow(nu_r1, stage)  # stage: its derivative is staged too
        if c.glider is not None:  # Seaglider flight model (model/glider.py)
            drag, lift, side = glider.lift_drag(c.glider, flow.U2, flow.alpha, flow.sb, flow.cb)
            return Measurement(vel, att, nu_r1, flow, drag, lift, side)
        hull_drag, hull_lift = hull_lift_drag(c, flow, smooth)
        return Measurement(vel, att, nu_r1, flow, hull_drag, hull_lift)

    return stage(rest)


def forces(c: Plant, x: PlantState, m: Measurement, u: Controls) -> Forces:
    """All parts of eq 2.38-2.40 except the rail constraint force."""
    r_x = x.r_px
    pp, pv, h = st.mass_momentum(x), st.vehicle_momentum(x), st.angular_momentum(x)
    v_bp, nu1, nu2 = m.vel
    # Coriolis and centripetal terms, eq 2.42
    cor = scale(-1.0, cross(nu2, pp)) + scale(-1.0, cross(nu2, pv)) + scale(
        -1.0, add(cross(nu1, pv), cross(nu2, h)))
    if not c.munk_moment:
        # without the Munk moments -nu1 x (A11 nu1) (Fossen 2021 eq 6.46's added-mass part; his
        # PythonVehicleSimulator zeroes them in its REMUS 100 when quadratic damping is missing)
        cor = cor[:6] + add(cor[6:], cross(nu1, tuple(a * n for a, n in zip(c.added1, nu1))))
    # restoring forces in component form (DESIGN choice 7), eq 2.38-2.40
    # f_p, f_g, f_b are multiples of the down axis: their moments about CO are one cross product
    # with the per-run weighted arm c.r_weight = m_v g r_bg - buoy r_bb, plus the mass's own
    # r_bp x f_p
    down = gravity_direction_body(m.att)
    f_p = scale(c.m_p * c.g, down)
    f_v = scale(c.weight_net, down)  # f_p + f_g + f_b = ((m_v + m_p) g - buoy) down
    rest = f_p + f_v + add(cross_x(r_x, f_p), cross(c.r_weight, down))
    if c.glider is not None:  # the VBD's buoyancy at CO, the battery's eccentric weight
        f_vbd = scale(-glider.vbd_buoyancy(c.glider, u.vbd_cc), down)
        arm = glider.roll_moment_arm(c.glider, u.battery_roll)
        rest = rest[:3] + add(rest[3:6], f_vbd) + add(rest[6:9], cross(arm, down))
    # damping D nu_r with D = M(r_bp) D* (eq 2.93-2.95), on the velocity relative to the water
    a1 = tuple(d * n for d, n in zip(c.dstar1, m.nu_r1))
    a2 = tuple(d * n for d, n in zip(c.dstar2, nu2))
    dmp = mass.momenta(c, (0.0, 0.0, 0.0), a1, a2, r_x)
    if c.damping_vehicle_rows_only:
        dmp = (0.0, 0.0, 0.0) + dmp[3:]
    dmp = tuple(-d for d in dmp)
    # lift and drag (eq 2.48-2.53) and dive-planes (eq 2.101), all at the relative flow
    env = flow_to_body(m.flow, -m.hull_drag, -m.hull_lift)
    side = None
    if m.hull_side is not None:  # the glider's side force, along -y of the flow frame, at r_side
        side = flow_to_body_lateral(m.flow, 0.0, -m.hull_side)
    dp, dp_drag, dp_lift = dive_plane_force(c, m.flow, u.delta)
    thrust = (u.thrust, 0.0, 0.0)
    rudder = None if u.delta_rudder is None else rudder_force(c, m.flow, u.delta_rudder)
    return Forces(cor, rest, dmp, env, dp, thrust, u.tau_p, m.hull_drag, m.hull_lift,
                  dp_drag, dp_lift, rudder, side)


def momentum_rates_free(c: Plant, x: PlantState, fr: Forces):
    """P' of eq 2.38-2.40 without the rail constraint force (9-tuple)."""
    # the thruster acts along x_b through CO (DESIGN choice 6): no moment
    ext = fr.tau_p + add(fr.env, fr.dp, fr.thrust) + add(cross(c.r_bl, fr.env),
                                                         cross(c.r_bdp, fr.dp))
    if fr.rudder is not None:  # the rudder acts at the planes' arm r_bdp (eq 2.101)
        ext = ext[:3] + add(ext[3:6], fr.rudder) + add(ext[6:9], cross(c.r_bdp, fr.rudder))
    if fr.side is not None:  # the glider's side force acts at its own arm (model/glider.py)
        arm = (c.glider.x_side, 0.0, 0.0)
        ext = ext[:3] + add(ext[3:6], fr.side) + add(ext[6:9], cross(arm, fr.side))
    return tuple(a + b + d + e for a, b, d, e in zip(fr.coriolis, fr.restoring, fr.damping, ext))


def remus_rates_free(c: Plant, x: PlantState, m: Measurement, u: Controls, fr: Forces):
    """P' of the REMUS 100 (model/remus100.py) without the rail force (9-tuple): the hull's
    forces about CO in place of eq 2.38-2.40's, the moving mass's terms as the momentum form
    (its Coriolis part, weight, motor force). Form "pvs": the hull Coriolis as PVS writes it at
    nu_r (plus M dnu_c/dt); "physical": the momentum form's (DESIGN choice 25)."""
    rc = c.remus
    pp = st.mass_momentum(x)
    nu1, nu2 = m.vel.nu1, m.vel.nu2
    rx = (x.r_px, 0.0, 0.0)
    # the point mass's share of the momentum-form Coriolis terms (eq 2.42 with P_p only)
    mass_f = scale(-1.0, cross(nu2, pp))
    mass_m = scale(-1.0, add(cross(nu1, pp), cross(nu2, cross(rx, pp))))
    if c.remus_form == "pvs":
        uc, vc, _ = remus100.current_pvs(c.current_ned[:2], x.psi)
        nu_r = (nu1[0] - uc, nu1[1] - vc, nu1[2])
        cor_f, cor_m = remus100.hull_coriolis_pvs(rc, nu_r, nu2)
        # M dnu_c/dt with dnu_c/dt = (r v_c, -r u_c, 0) (PVS's Dnu_c): [A d; m r_g x d]
        dnc = (nu2[2] * vc, -nu2[2] * uc, 0.0)
        cor_f = add(cor_f, tuple((rc.m + a) * d for a, d in zip(rc.added1, dnc)))
        cor_m = add(cor_m, scale(rc.m, cross(rc.r_bg, dnc)))
    elif c.remus_form == "physical":
        nu_r = m.nu_r1
        cor_f = sub(fr.coriolis[3:6], mass_f)
        cor_m = sub(fr.coriolis[6:9], mass_m)
    else:
        raise ValueError(f"vehicle.preset: unknown REMUS form {c.remus_form!r}")
    speed2 = nu1[0] * nu1[0] + nu1[1] * nu1[1] + nu1[2] * nu1[2]
    # guarded: d sqrt is inf at rest (every run's start), 0 * inf = NaN in gradients
    moving = speed2 > 0.0
    speed = jnp.where(moving, jnp.sqrt(jnp.where(moving, speed2, 1.0)), 0.0)
    # the plant's Controls use the thesis's signs; model/remus100.py PVS's
    hf, hm = remus100.hull_forces(rc, nu_r, nu2, speed, -u.delta_rudder, -u.delta, u.rpm)
    rest = fr.restoring
    rows_p = add(fr.coriolis[0:3], rest[0:3], fr.tau_p)
    rows_v = add(mass_f, cor_f, hf, rest[3:6])
    rows_h = add(mass_m, cor_m, hm, rest[6:9])
    return rows_p + rows_v + rows_h


def rail_force(c: Plant, x: PlantState, vel: mass.Velocities, Pdot_free):
    """Constraint force (0, l_y, l_z) on the mass that holds it on the rail (eq 2.38 with the
    rail, DESIGN.md).

    Solves B_yz l = -(v'_bp,yz(free) + RAIL_RATE v_bp,yz) with B the compliance of the mass.
    """
    nud = mass.velocity_rates(c, x, vel, Pdot_free)
    b = mass.rail_compliance(c, x.r_px)
    ay = nud[1] + RAIL_RATE * vel.v_bp[1]
    az = nud[2] + RAIL_RATE * vel.v_bp[2]
    inv_det = 1.0 / (b[1][1] * b[2][2] - b[1][2] * b[2][1])
    ly = -(b[2][2] * ay - b[1][2] * az) * inv_det
    lz = -(-b[2][1] * ay + b[1][1] * az) * inv_det
    return ly, lz


class Rates(NamedTuple):
    xdot: PlantState  # x' = (P', r_x', eta'): each field's unit per second
    forces: Forces
    vel: mass.Velocities
    rail: tuple  # (l_y, l_z), () per run each, N


def plant_rhs(c: Plant, x: PlantState, u: Controls, smooth: bool = False,
              m: Measurement | None = None, stage: Stage = direct) -> Rates:
    """x' = f(x, u): momentum rates (eq 2.38-2.40) with the rail force, r_x' = v_bp,x (eq 2.35),
    eta' = J(eta) nu (eq 2.36).

    `m` may carry a `measure(c, x)` already computed for the same x (the controller's); `stage`
    is passed to `measure` when it is not.
    """
    if m is None:
        m = measure(c, x, smooth, stage=stage)
    vel, att = m.vel, m.att
    fr = forces(c, x, m, u)
    # staged: the rail force needs all nine free rates, and P_p,y/z' need the rail force
    if c.remus is None:
        pd = stage(lambda: momentum_rates_free(c, x, fr))
    else:
        pd = stage(lambda: remus_rates_free(c, x, m, u, fr))
    ly, lz = rail_force(c, x, vel, pd)
    pd = (pd[0], pd[1] + ly, pd[2] + lz) + pd[3:]
    pos_dot = body_to_ned(att, vel.nu1)
    ang_dot = euler_rates(att, vel.nu2)
    xdot = st.from_parts(pd, vel.v_bp[0], pos_dot + ang_dot)
    return Rates(xdot, fr, vel, (ly, lz))


def end_stop(c: Plant, x: PlantState, stage: Stage = direct) -> PlantState:
    """Inelastic end stops at +-r_max (DESIGN.md): clamp r_x and remove the outward velocity by
    an impulse.

    The impulse J acts on the mass only (internal: P_v and H keep their values). It is chosen so
    that v_bp,x becomes 0 while v_bp,y/z stay unchanged: J_yz = -B_yz^-1 B_yz,x J_x and
    J_x = -v_x / (B_xx - B_x,yz B_yz^-1 B_yz,x).
    """
    P = st.momenta(x)
    r_x = x.r_px
    r_new = jnp.clip(r_x, -c.r_max, c.r_max)
    hit = r_new != r_x
    vel = mass.velocities(c, P, r_new)
    vx = vel.v_bp[0]
    outward = hit & (vx * (r_x - r_new) > 0.0)

    def impulse():
        b = mass.rail_compliance(c, r_new)
        inv_det = 1.0 / (b[1][1] * b[2][2] - b[1][2] * b[2][1])
        # s = B_yz^-1 B_yz,x
        sy = (b[2][2] * b[1][0] - b[1][2] * b[2][0]) * inv_det
        sz = (-b[2][1] * b[1][0] + b[1][1] * b[2][0]) * inv_det
        beff = b[0][0] - b[0][1] * sy - b[0][2] * sz
        jx = jnp.where(outward, -vx / beff, 0.0)
        return jx, sy * jx, sz * jx

    # staged: the impulse feeds three momenta, which would each recompute it
    jx, jy, jz = stage(impulse)
    return x._replace(P_px=x.P_px + jx, P_py=x.P_py - jy, P_pz=x.P_pz - jz, r_px=r_new)


def state_from_velocities(c: Plant, v_bp, nu1, nu2, r_x, eta) -> PlantState:
    """Plant state from velocities by P = M nu (eq 2.28; the mass's y/z velocity must be 0 on
    the rail); eta is the 6-tuple (x_n, y_n, z, phi, theta, psi)."""
    return st.from_parts(mass.momenta(c, v_bp, nu1, nu2, r_x), r_x, tuple(eta))


def batched_zero(like, dtype):
    """0 of `dtype` with the batch axes of `like` under vmap (jnp.zeros_like has none)."""
    return jnp.where(jnp.isnan(like), 0, 0).astype(dtype)


def zero_state(c: Plant, z0, dtype) -> PlantState:
    """The state at rest at depth z0 (batched like z0 under vmap)."""
    # a zero that depends on z0 (XLA folds the select): under vmap the state is then batched
    # from the start, and the scan batching rule batches the step once instead of iterating
    # to a fixpoint (zeros_like(z0) would be an unbatched constant)
    z = batched_zero(z0, dtype)
    return PlantState(*(z,) * 16)._replace(z=z0 + z)
