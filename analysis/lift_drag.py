"""Fig A.4: the hull's lift and drag coefficients over the angle of attack, from the model's own
functions (C_L: model.hydrodynamics.lift_coefficient, eq 2.53; C_D = Cd |alpha|, eq 2.51)."""

import matplotlib

matplotlib.use("Agg")
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mmauv_jax import load_config  # noqa: E402
from mmauv_jax.model.dynamics import plant_constants  # noqa: E402
from mmauv_jax.model.hydrodynamics import Flow, hull_lift_drag  # noqa: E402
from mmauv_jax.studies.checks import row  # noqa: E402

# The checks read the model's own breakpoints (Cl_max, alpha_stall, alpha_max) back through its
# lift function: they hold by construction and test the implementation, not the thesis's data.
KIND = "consistency"


def coefficients(c, alpha):
    """(C_L, C_D) at alpha (rad) through hull_lift_drag at U_r = 1 m/s, divided by 1/2 rho A."""
    a = jnp.asarray(alpha)
    one = jnp.ones_like(a)
    drag, lift = hull_lift_drag(c, Flow(one, a, jnp.cos(a), jnp.sin(a), one, 0.0 * one))
    return np.asarray(lift / c.q_lift), np.asarray(drag / (0.5 * c.rho * c.A_cd))


def analyse(ctx):
    cfg = load_config(None, [])
    c = plant_constants(cfg.params())
    deg = np.linspace(-180.0, 180.0, 1441)
    cl, cd = coefficients(c, np.radians(deg))
    stall, amax, clmax = float(np.degrees(c.alpha_stall)), float(np.degrees(c.alpha_max)), float(c.Cl_max)
    fig, ax = plt.subplots(figsize=(9, 5.5), layout="constrained")
    ax.plot(deg, cl, label="C_L (eq 2.53)")
    ax.plot(deg, cd, label="C_D = Cd |alpha| (eq 2.51)")
    for a in (stall, -stall):
        ax.axvline(a, color="k", ls=":", lw=0.8)
    ax.text(stall, clmax, f" alpha_stall = {stall:g} deg, Cl_max = {clmax:g}", fontsize=8, va="bottom")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("angle of attack alpha [deg]")
    ax.set_ylabel("coefficient [-]")
    ax.set_xticks(np.arange(-180, 181, 30))
    ax.grid(alpha=0.3)
    ax.legend()
    p = ctx.out_dir / "figA4.png"
    fig.suptitle("Hull lift and drag coefficients of the model over alpha (Fig A.4)")
    fig.savefig(p, dpi=110)
    plt.close(fig)
    at = lambda a: coefficients(c, np.radians([a]))  # noqa: E731
    cl_stall, cl_max_a = float(at(stall)[0][0]), float(at(amax)[0][0])
    slope_pre = float(np.min(np.diff(cl[(deg >= 0) & (deg < stall)])))
    slope_post = float(np.max(np.diff(cl[(deg > stall) & (deg <= amax)])))
    odd = float(np.max(np.abs(cl + cl[::-1])))
    rows = [
        ["alpha_stall", stall, cl_stall, float(at(stall)[1][0])],
        ["alpha_max", amax, cl_max_a, float(at(amax)[1][0])],
        ["peak C_L", float(deg[np.argmax(cl)]), float(cl.max()), float(cd[np.argmax(cl)])],
    ]
    return dict(
        figures=[(p, "C_L and C_D of the hull model over alpha (Fig A.4: ours; the thesis shows S809 data)")],
        tables=[("Coefficients at the corners of eq 2.53", ["point", "alpha [deg]", "C_L", "C_D"], rows)],
        sentences=[
            f"C_L rises linearly to Cl_max = {clmax:g} at alpha_stall = {stall:g} deg and falls linearly to 0 "
            f"at alpha_max = {amax:g} deg (zero beyond it); C_L is odd in alpha (largest |C_L(a) + C_L(-a)| "
            f"{odd:.1e}); C_D grows as Cd |alpha| without bound (C_D = {float(at(90.0)[1][0]):.3g} at 90 deg, "
            f"{float(at(180.0)[1][0]):.3g} at 180 deg), where a real foil's drag peaks near 90 deg and falls again "
            "towards 180 deg (reverse flow)."
        ],
        checks=[
            row("figA4_lift_curve", "C_L(alpha_stall) (eq 2.54)", cl_stall, clmax, "~", 1e-6 * clmax, kind=KIND),
            row("figA4_lift_curve", "C_L(alpha_max) (eq 2.55)", cl_max_a, 0.0, "~", 1e-9, kind=KIND),
            row(
                "figA4_lift_curve",
                "smallest step of C_L on [0, alpha_stall) (eq 2.56: > 0)",
                slope_pre,
                0.0,
                ">",
                kind=KIND,
            ),
            row(
                "figA4_lift_curve",
                "largest step of C_L on (alpha_stall, alpha_max] (eq 2.57: < 0)",
                slope_post,
                0.0,
                "<",
                kind=KIND,
            ),
        ],
    )
