"""Actuator sizing: the smallest moving-mass force or rail speed limit that keeps the
baseline manoeuvre's rms e_z within 110 % of the ideal actuator's.

The swept limit is the one of `vehicle.mma_force_max` / `vehicle.mma_speed_max` in the sweep;
its largest value is the ideal actuator (a limit the run never reaches: checked by the time at
the limit being 0). Per actuation, u_ref and omega_ref: the minimum limit within 110 %; a figure
of rms e_z over the limit (log axis), one line per omega_ref, one panel per actuation x u_ref.
"""
import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LIMITS = {"vehicle.mma_force_max": ("mma_force_limit_s", "N"), "vehicle.mma_speed_max": ("mma_speed_limit_s", "m/s")}


def analyse(ctx):
    s = ctx.result.summary
    key = next(k for k in LIMITS if k in s.columns)
    at_limit, unit = LIMITS[key]
    ideal_value = s[key].max()
    acts = list(dict.fromkeys(s["control.actuation"]))
    speeds = sorted(s["control.u_ref"].unique())
    omegas = sorted(s["control.omega_ref"].unique())
    fig, axes = plt.subplots(len(acts), len(speeds), figsize=(4.2 * len(speeds), 3.4 * len(acts)),
                             squeeze=False, layout="constrained")
    rows, sent, reached = [], [], []
    for i, act in enumerate(acts):
        for j, u in enumerate(speeds):
            ax = axes[i, j]
            for w in omegas:
                d = s[(s["control.actuation"] == act) & (s["control.u_ref"] == u)
                      & (s["control.omega_ref"] == w)].sort_values(key)
                ideal = d[d[key] == ideal_value].iloc[0]
                reached.append(ideal[at_limit] > 0)
                lim = d[d[key] < ideal_value]
                ok = lim[~lim["diverged"] & (lim["rms_e_z"] <= 1.1 * ideal["rms_e_z"])]
                need = ok[key].min() if len(ok) else np.nan
                rows.append([act, f"{u:g}", f"{w:g}", f"{ideal['rms_e_z']:.3f}",
                             f"{ideal[{'N': 'max_abs_tau_p', 'm/s': 'max_abs_v_px'}[unit]]:.3g}",
                             "none in the grid" if np.isnan(need) else f"{need:g}"])
                rms = np.where(lim["diverged"], np.nan, lim["rms_e_z"])
                ax.semilogx(lim[key], rms, "o-", label=f"omega_ref = {w:g}")
                ax.axhline(1.1 * ideal["rms_e_z"], ls=":", color=ax.lines[-1].get_color(), lw=1)
            ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_xticks(sorted(lim[key].unique()))
            ax.set_title(f"{act}, u_ref = {u:g} m/s", fontsize=10)
            ax.set_xlabel(f"{key} [{unit}]")
            if j == 0:
                ax.set_ylabel("rms e_z [m] (dotted: 110 % of ideal)")
            ax.legend(fontsize=7)
    fig.suptitle(f"rms e_z over {key}; diverged runs are not drawn")
    path = ctx.out_dir / f"sizing_{key.split('.')[1]}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    sent.append(f"The ideal column ({key} = {ideal_value:g} {unit}) is "
                + ("NOT always unreached (its time at the limit is > 0 in some runs)." if any(reached)
                   else "never reached (0 s at the limit in every run), so it is the ideal actuator."))
    by_w = {}
    for r in rows:
        if r[5] != "none in the grid":
            by_w.setdefault(float(r[2]), []).append(float(r[5]))
    if by_w:
        sent.append("Median smallest limit within 110 % by omega_ref: "
                    + ", ".join(f"{w:g} rad/s: {np.median(v):g} {unit}" for w, v in sorted(by_w.items())) + ".")
    head = ["actuation", "u_ref [m/s]", "omega_ref [rad/s]", "ideal rms e_z [m]",
            f"ideal peak [{unit}]", f"smallest {key} within 110 % [{unit}]"]
    return {"figures": [(path, f"rms e_z over {key}, per actuation and u_ref")],
            "tables": [(f"Smallest {key} within 110 % of the ideal rms e_z", head, rows)],
            "sentences": sent}
