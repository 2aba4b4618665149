"""Figs 5.5-5.8: pitch following a sine reference over u_ref, coloured by |e_theta|, dive-planes
only (top) and combined actuation (bottom), and the MMA's pitch limit of eq 5.1.

The thesis's four figures carry the same caption (5.5 and 5.6 with the reference drawn
transparent, 5.7 and 5.8 without it) and print no other difference; here they are four views of
the same runs: 5.5 theta over (t, u_ref) in 3-D, 5.6 theta over t (all u_ref), 5.7 |e_theta|
over (t, u_ref) seen from above, 5.8 theta over u_ref with eq 5.1's limit.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402

from mmauv_jax.studies.checks import row  # noqa: E402

ACTS = (("dp", "dive-planes only"), ("combined", "combined actuation"))
CMAP = "viridis"


def _runs(result, act):
    """[(u_ref, t, theta, theta_d)] of one actuation, by u_ref, cut at divergence (deg, s)."""
    s = result.summary[result.summary["control.actuation"] == act].sort_values("control.u_ref")
    tr = result.traces
    out = []
    for _, r in s.iterrows():
        d = tr[tr["run_id"] == r["run_id"]].sort_values("t")
        if np.isfinite(r["t_diverged"]):
            d = d[d["t"] <= r["t_diverged"]]
        out.append(
            (
                float(r["control.u_ref"]),
                d["t"].to_numpy(float),
                d["theta_deg"].to_numpy(float),
                d["theta_d_deg"].to_numpy(float),
            )
        )
    return out


def _segments(x, y, z=None):
    pts = np.column_stack([x, y] if z is None else [x, y, z])
    return np.stack([pts[:-1], pts[1:]], axis=1)


def theta_max_eq5_1(values) -> float:
    """theta_max = atan(-sigma_p r_bp,x,max / r_bg,z) of eq 5.1 (3.14), deg, nose-up extreme."""
    sigma = values["vehicle.m_p"] / values["vehicle.m_v"]
    return float(np.degrees(np.arctan(sigma * values["vehicle.r_max"] / values["vehicle.r_bg"][2])))


def _plus_minus(ax, value, label, **style):
    """Horizontal lines at +-value (deg), the label on the upper one."""
    for sgn in (1, -1):
        ax.axhline(sgn * value, lw=1, label=label if sgn > 0 else None, **style)


def _pitch_panel(ax, title):
    """The common frame of the pitch panels of Figs 5.6 and 5.8: +-30 deg, grid, legend."""
    ax.set_ylim(-30, 30)
    ax.set_ylabel("theta [deg]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")


def analyse(ctx):
    res = ctx.result
    by_act = {a: _runs(res, a) for a, _ in ACTS}
    err_max = max(float(np.nanmax(np.abs(th - thd))) for runs in by_act.values() for _, _, th, thd in runs)
    norm = plt.Normalize(0.0, min(err_max, 40.0))
    th_max = theta_max_eq5_1(ctx.cfg.resolved())
    figs = []

    def two(projection=None):
        if projection:  # constrained layout leaves 3-D axes small: place them by hand
            fig = plt.figure(figsize=(9, 11))
            axes = [
                fig.add_axes((-0.02, 0.5 - 0.47 * i, 0.86, 0.43), projection=projection) for i in range(2)
            ]
            return fig, axes
        fig = plt.figure(figsize=(10, 9), layout="constrained")
        return fig, [fig.add_subplot(2, 1, i + 1) for i in range(2)]

    def finish(fig, axes, name, title, caption):
        sm = plt.cm.ScalarMappable(norm=norm, cmap=CMAP)
        if axes[0].name == "3d":
            fig.colorbar(sm, cax=fig.add_axes((0.88, 0.25, 0.025, 0.5)), label="|e_theta| [deg]")
        else:
            fig.colorbar(sm, ax=axes, shrink=0.8, label="|e_theta| [deg]")
        fig.suptitle(title)
        p = ctx.out_dir / name
        fig.savefig(p, dpi=100)
        plt.close(fig)
        figs.append((p, caption))

    # Fig 5.5: 3-D, theta over t and u_ref; reference transparent
    fig, axes = two(projection="3d")
    for ax, (act, lab) in zip(axes, ACTS):
        for u, t, th, thd in by_act[act]:
            ax.plot(t, np.full_like(t, u), thd, color="k", alpha=0.15, lw=0.8)
            lc = Line3DCollection(
                _segments(t, np.full_like(t, u), np.clip(th, -30.0, 30.0)), cmap=CMAP, norm=norm, lw=1.2
            )
            lc.set_array(np.abs(th - thd)[:-1])
            ax.add_collection(lc)
        ax.set_xlim(0, max(float(t.max()) for _, t, _, _ in by_act[act]))
        ax.set_ylim(min(u for u, *_ in by_act[act]), max(u for u, *_ in by_act[act]) + 1e-9)
        ax.set_zlim(-30, 30)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("u_ref [m/s]")
        ax.set_zlabel("theta [deg]")
        ax.view_init(elev=25, azim=-60)
        ax.set_title(lab, fontsize=10)
    finish(
        fig,
        axes,
        "fig5_5.png",
        "Pitch theta following a sine reference over u_ref (Fig 5.5)",
        "Fig 5.5: theta over time and u_ref (clipped at +-30 deg), coloured by |e_theta|; reference transparent; "
        "dive-planes only "
        "(top), combined (bottom)",
    )

    # Fig 5.6: theta over t, every u_ref; reference transparent
    fig, axes = two()
    for ax, (act, lab) in zip(axes, ACTS):
        for u, t, th, thd in by_act[act]:
            ax.plot(t, thd, color="k", alpha=0.1, lw=0.8)
            lc = LineCollection(_segments(t, th), cmap=CMAP, norm=norm, lw=1.0)
            lc.set_array(np.abs(th - thd)[:-1])
            ax.add_collection(lc)
        for sgn in (1, -1):
            ax.axhline(
                sgn * th_max, color="C3", ls="--", lw=1, label="+-theta_max (eq 5.1)" if sgn > 0 else None
            )
        ax.autoscale_view()
        _pitch_panel(ax, f"{lab}: every u_ref")
    axes[-1].set_xlabel("t [s]")
    finish(
        fig,
        axes,
        "fig5_6.png",
        "Pitch theta over time for every u_ref, sine reference (Fig 5.6)",
        "Fig 5.6: theta over time for every u_ref, coloured by |e_theta|; reference transparent (grey); "
        "dashed: eq 5.1's MMA limit",
    )

    # Fig 5.7: |e_theta| over (t, u_ref), seen from above; response only
    fig, axes = two()
    for ax, (act, lab) in zip(axes, ACTS):
        runs = by_act[act]
        t_all = max((r[1] for r in runs), key=len)
        grid = np.full((len(runs), len(t_all)), np.nan)
        for i, (_, t, th, thd) in enumerate(runs):
            grid[i, : len(t)] = np.abs(th - thd)
        ax.pcolormesh(
            t_all, [r[0] for r in runs], np.ma.masked_invalid(grid), shading="nearest", cmap=CMAP, norm=norm
        )
        ax.set_ylabel("u_ref [m/s]")
        ax.set_title(f"{lab} (blank: after divergence)", fontsize=10)
    axes[-1].set_xlabel("t [s]")
    finish(
        fig,
        axes,
        "fig5_7.png",
        "|e_theta| over time and u_ref, sine reference (Fig 5.7)",
        "Fig 5.7: the pitch response seen from above: |e_theta| over time and u_ref",
    )

    # Fig 5.8: theta over u_ref (every sample), the MMA's limit of eq 5.1
    fig, axes = two()
    for ax, (act, lab) in zip(axes, ACTS):
        for u, t, th, thd in by_act[act]:
            ax.scatter(np.full_like(th, u), th, c=np.abs(th - thd), cmap=CMAP, norm=norm, s=4, lw=0)
        _plus_minus(ax, th_max, f"+-theta_max = {th_max:.1f} deg (eq 5.1)", color="C3", ls="--")
        amp = float(ctx.cfg.resolved()["scenario.pitch_amp_deg"])
        _plus_minus(ax, amp, f"+-reference amplitude {amp:g} deg", color="k", ls=":")
        _pitch_panel(ax, lab)
    axes[-1].set_xlabel("u_ref [m/s]")
    finish(
        fig,
        axes,
        "fig5_8.png",
        "Pitch reached over u_ref, sine reference (Fig 5.8)",
        "Fig 5.8: every pitch sample over u_ref, coloured by |e_theta|; dashed: eq 5.1's MMA limit",
    )

    # the text's claims at u_ref = 0 (the slowest speed of the grid)
    u0 = min(u for u, *_ in by_act["combined"])
    peak = {a: float(np.nanmax(np.abs(next(r for r in by_act[a] if r[0] == u0)[2]))) for a, _ in ACTS}
    sentences = [
        f"At u_ref = {u0:g} m/s the largest |theta| is {peak['dp']:.2f} deg with dive-planes only and "
        f"{peak['combined']:.2f} deg combined; eq 5.1 gives theta_max = {th_max:.2f} deg for this vehicle "
        f"(sigma_p = m_p / m_v, r_max, r_bg,z as configured)."
    ]
    checks = [
        row(
            "fig5_5_pitch_at_zero_speed",
            f"max |theta| combined at u_ref = {u0:g} [deg]",
            peak["combined"],
            th_max,
            "~",
            0.1 * th_max,
            0.3 * th_max,
            "deg",
            "Thesis value: theta_max of eq 5.1 computed for this vehicle; Agrees within 10 %, Partly 30 %.",
        ),
        row(
            "fig5_5_pitch_at_zero_speed",
            f"max |theta| dive-planes only at u_ref = {u0:g} [deg]",
            peak["dp"],
            1.0,
            "<",
            0.0,
            2.0,
            "deg",
            "No flow, no plane force: 1 deg is our threshold for 'no pitching'. True by construction "
            "(the plane force is proportional to U_r^2).",
            kind="consistency",
        ),
    ]
    return dict(figures=figs, sentences=sentences, checks=checks)
