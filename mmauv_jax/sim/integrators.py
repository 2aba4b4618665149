"""Plant integration over one step with the controls held: forward Euler or classical RK4, then
the end stops."""
from __future__ import annotations

import jax

from mmauv_jax.config.options import Options, PlantIntegrator, unknown
from mmauv_jax.model import dynamics as dyn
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
    else:
        raise unknown("scenario.integrator", opts.integrator)
    return dyn.end_stop(c, x_new, stage)
