"""Linearised closed-loop stability map over u_ref vs simulated divergence times."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mmauv_jax.studies.checks import row, untested
from mmauv_jax.studies.stability import stability_map


def analyse(ctx):
    s = ctx.result.summary
    us = np.sort(s["control.u_ref"].unique())
    if not ctx.quick:
        # every other sweep speed plus a finer look around the boundary found by the lead
        us_lin = np.array(sorted(set(np.round(us[::2], 6)) | {1.125, 1.25, 1.375, 1.5}))
    else:
        us_lin = us[:3]
    settle = 50.0 if ctx.quick else 200.0
    # a speed without a trim is a row with trim_found = False (stability_map does not raise for it)
    st = stability_map(ctx.cfg, us_lin, ("dp", "combined"), settle_s=settle)
    st.to_csv(ctx.out_dir / "stability_map.csv", index=False)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True, layout="constrained")
    rows, sent, u_bound, no_trim = [], [], {}, []
    for act, c in (("dp", "C0"), ("combined", "C1")):
        d = st[st["actuation"] == act]
        a1.plot(d["u_ref"], d["max_real"], "-o", color=c, ms=3, label=f"{act}: longitudinal")
        a1.plot(d["u_ref"], d["lateral_max_real"], ":", color=c, label=f"{act}: lateral")
        r = s[s["control.actuation"] == act].sort_values("control.u_ref")
        td = r["t_diverged"].to_numpy(float)
        a2.plot(r["control.u_ref"], np.where(np.isnan(td), np.nan, td), "-o", color=c, ms=3, label=f"{act}: t_diverged")
        unstable = d[d["max_real"] > 0]
        u_lin = float(unstable["u_ref"].min()) if len(unstable) else np.nan
        div = r[r["diverged"]]
        u_sim = float(div["control.u_ref"].min()) if len(div) else np.nan
        prev = d[d["u_ref"] < u_lin]["u_ref"].max() if np.isfinite(u_lin) else np.nan
        mode = unstable["mode"].iloc[0] if len(unstable) else "-"
        freq = float(unstable["frequency"].iloc[0]) if len(unstable) else np.nan
        u_bound[act] = u_lin
        rows.append([act, prev, u_lin, mode, freq, u_sim, int(r["diverged"].sum()), len(r),
                     float(np.nanmin(d["lateral_max_real"])) if d["lateral_max_real"].notna().any() else np.nan])
        if not d["trim_found"].astype(bool).any():  # nothing linearised: no boundary measured
            no_trim.append(act)
        lin_part = (f"longitudinal max Re > 0 from u_ref = {u_lin:g} m/s (last stable grid speed {prev:g}; mode "
                    f"{mode}, {freq:.2f} rad/s)" if act not in no_trim else "no trim found")
        sent.append(f"{act}: {lin_part}; simulated holds diverge from u_ref = {u_sim:g} m/s "
                    f"({int(r['diverged'].sum())} of {len(r)}).")
    for act, c in (("dp", "C0"), ("combined", "C1")):
        none = st[(st["actuation"] == act) & ~st["trim_found"].astype(bool)]
        if len(none):
            a1.plot(none["u_ref"], np.zeros(len(none)), "x", color=c, ms=7, label=f"{act}: no trim found")
    a1.axhline(0, color="k", lw=0.8)
    # symlog: the lateral exponents (up to ~13 1/s) and the small longitudinal ones near the
    # boundary (+-0.05 1/s) on one axis
    a1.set_yscale("symlog", linthresh=0.1)
    a1.set_ylabel("max Re(sigma) [1/s] (symlog)")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    a1.set_title("Linearised closed loop at the trim (hold, z_ref = 0)", fontsize=10)
    a2.set_ylabel("t_diverged [s] (none: stable for 600 s)")
    a2.set_xlabel("control.u_ref [m/s]")
    a2.set_xlim(-0.3, float(us.max()) + 0.3)
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    a2.set_title("Simulated divergence time of the hold manoeuvre", fontsize=10)
    path = ctx.out_dir / "stability.png"
    fig.suptitle("Stability map over u_ref: dive-planes only vs combined")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    found = [u for u in u_bound.values() if np.isfinite(u)]
    lat = st["lateral_max_real"].dropna()
    if no_trim:  # the boundary is not measured there (not "stable everywhere")
        sent.append(f"{', '.join(no_trim)}: no trim found at any speed of this grid (the settling runs of "
                    f"{settle:g} s from rest did not settle to one): the linearisation measures nothing here.")
    if found:
        where = ("below" if max(found) < 10.0 else "at or above")
        sent.append(
            f"The thesis (s5.2) saw the instability only near u_ref = 10 m/s and attributed it to Coriolis "
            f"terms; the linearisation puts the first unstable speed {where} that, at "
            f"{', '.join(f'{a} {u:g}' for a, u in u_bound.items())} m/s, in the mode named above.")
    elif len(no_trim) < len(u_bound):
        sent.append("No unstable longitudinal trim on this grid: the thesis's divergence near u_ref = 10 m/s "
                    "(s5.2) is not reproduced by the linearisation.")
    if len(lat):
        sent.append(f"The lateral block (sway, roll, yaw: no controller acts on it) has max Re between "
                    f"{lat.min():.3g} and {lat.max():.3g} 1/s; "
                    + ("it is divergent at every speed, but a symmetric run never excites it."
                       if lat.min() > 0 else "it is not divergent at every speed."))
    note = ("Thesis: stable at 5 m/s (Figs 5.18/5.19), diverging at 10 m/s (Fig 5.2): the boundary is in "
            "(5, 10], 7.5 +- 2.5 m/s; an unstable speed beyond the grid counts as inf.")
    checks = [row("s5_2_stability_boundary", f"{a}: first linearly unstable u_ref",
                  u if np.isfinite(u) else np.inf, 7.5, "~", 2.5, 5.0, "m/s", note) for a, u in u_bound.items()]
    checks = [untested(c, "no trim found at any speed") if a in no_trim else c
              for a, c in zip(u_bound, checks)]
    return dict(checks=checks, figures=[(path, "max real part of the closed-loop exponents (top) and simulated t_diverged (bottom) over u_ref")],
                tables=[("Boundary", ["actuation", "last stable u_ref [m/s]", "first unstable u_ref [m/s]", "mode", "frequency [rad/s]",
                                      "first diverged sim u_ref [m/s]", "diverged sims", "sims", "min lateral max Re [1/s]"], rows)],
                sentences=sent)
