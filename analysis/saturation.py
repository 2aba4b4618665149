"""Fig 4.14: the smooth saturation of eq 4.39 for several orders, and its derivative."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mmauv_jax.control.saturation import smooth_saturation
from mmauv_jax.studies.checks import row


def analyse(ctx):
    x = np.linspace(-3, 3, 601)
    orders = [1, 2, 3, 5, 10]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, layout="constrained")
    rows = []
    for o in orders:
        f = lambda v, o=o: np.asarray(smooth_saturation(np.asarray(v, float), 1.0, o))
        y = f(x)
        dy = np.gradient(y, x)
        a1.plot(x, y, label=f"order {o}")
        a2.plot(x, dy, label=f"order {o}")
        rows.append([o, float(f(1.0)), float(np.interp(1.0, x, dy)), float(f(2.0))])
    at = 2 / np.pi * np.arctan(np.pi / 2 * x)
    a1.plot(x, at, "k--", label="2/pi atan(pi/2 x)")
    a2.plot(x, 1 / (1 + (np.pi / 2 * x) ** 2), "k--", label="2/pi atan(pi/2 x)")
    a1.plot(x, np.clip(x, -1, 1), "k:", lw=1, label="hard clip")
    a1.set_ylabel("sat(x) [-] (x_lim = 1)")
    a2.set_ylabel("d sat / dx [-]")
    a2.set_xlabel("x [-]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    p = ctx.out_dir / "fig4_14.png"
    fig.suptitle("Smooth saturation eq 4.39 for several orders (Fig 4.14)")
    fig.savefig(p, dpi=110)
    plt.close(fig)
    gap = rows[-1][1]
    # continuity of the derivative: its largest jump between neighbouring samples, per order
    jump = max(float(np.max(np.abs(np.diff(np.gradient(np.asarray(smooth_saturation(x, 1.0, o)), x)))))
               for o in orders)
    return dict(figures=[(p, "Saturation function (top) and derivative (bottom) for orders 1-10 (Fig 4.14)")],
                tables=[("Values at x = x_lim and 2 x_lim", ["order", "sat(1)", "sat'(1)", "sat(2)"], rows)],
                sentences=[f"sat(x_lim) goes from {rows[0][1]:.3f} (order 1) to {gap:.3f} (order 10; the hard "
                           f"clip is 1); the derivative's largest jump between samples 0.01 apart is {jump:.3f}."],
                # eq 4.39's own formula evaluated: true by construction (kind "consistency")
                checks=[row("fig4_14_saturation", "sat(x_lim) at order 10", gap, 1.0, "~", 0.05, 0.2,
                            kind="consistency"),
                        row("fig4_14_saturation", "largest step of sat' over dx = 0.01 (continuous: small)",
                            jump, 0.0, "~", 0.1, 0.5, kind="consistency")])
