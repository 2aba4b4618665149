"""Plant integration over one step with the controls held: forward Euler, classical RK4 or
semi-implicit Euler (PythonVehicleSimulator's order), then the end stops."""
from __future__ import annotations

import jax

from mmauv_jax.config.options import Options, PlantIntegrator, unknown
from mmauv_jax.model import dynamics as dyn
from mmauv_jax.model import mass
from mmauv_jax.model import state as st
from mmauv_jax.model.kinematics import body_to_ned, euler_rates
from mmauv_jax.model.state import PlantState, tree_axpy
from mmauv_jax.xla.stages import Stage, direct


def integrate(c: dyn.Plant, x: PlantState, u: dyn.Controls, m: dyn.Measurement, opts: Options,
              stage: Stage = direct) -> PlantState:
    """x(t + dt) with the controls held; end stops applied after the step.

    Each right-hand side and the state before the end stop are `stage`d: the nine momentum
    rates, the rail force and the end-stop impulse all feed several state components, which
    XLA would otherwise recompute once per component.
    """
    dt = opts.dt

    def rhs(xi, mi=None):
        return stage(lambda: dyn.plant_rhs(c, xi, u, opts.smooth, mi, stage=stage).xdot)

    k1 = rhs(x, m)
    if opts.integrator == PlantIntegrator.EULER:
        x_new = stage(lambda: tree_axpy(dt, k1, x))
    elif opts.integrator == PlantIntegrator.RK4:
        k2 = rhs(tree_axpy(0.5 * dt, k1, x))
        k3 = rhs(tree_axpy(0.5 * dt, k2, x))
        k4 = rhs(tree_axpy(dt, k3, x))
        incr = jax.tree_util.tree_map(lambda a, b, cc, d: (a + 2.0 * b + 2.0 * cc + d) / 6.0,
                                      k1, k2, k3, k4)
        x_new = stage(lambda: tree_axpy(dt, incr, x))
    elif opts.integrator == PlantIntegrator.SEMI_IMPLICIT_EULER:
        x_new = stage(lambda: semi_implicit_pose(c, x, tree_axpy(dt, k1, x), m, dt))
    else:
        raise unknown("scenario.integrator", opts.integrator)
    return dyn.end_stop(c, x_new, stage)


def semi_implicit_pose(c: dyn.Plant, x: PlantState, x_euler: PlantState, m: dyn.Measurement, dt):
    """x_euler (forward Euler) with the pose advanced by the NEW velocities: eta + dt J(eta) nu(P_new)
    (the velocity step first, then the pose with the old attitude, as PVS's mainLoop)."""
    vel = mass.velocities(c, st.momenta(x_euler), x.r_px)
    rates = body_to_ned(m.att, vel.nu1) + euler_rates(m.att, vel.nu2)
    eta = tuple(e + dt * d for e, d in zip(st.eta(x), rates))
    return st.from_parts(st.momenta(x_euler), x_euler.r_px, eta)
