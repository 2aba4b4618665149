"""Failsafe boundary: largest tolerable stuck angle over u_ref, against eq 5.11 (eq 5.15/5.16)."""
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mmauv_jax.studies.checks import row
from mmauv_jax.studies.failsafe import failsafe_inputs, speed_limit, stuck_angle_limit


def analyse(ctx):
    s = ctx.result.summary.copy()
    vals = ctx.cfg.resolved()
    p = failsafe_inputs(vals)
    r_max = float(vals["vehicle.r_max"])
    s["ok"] = (~s["diverged"]) & (s["final_e_z"].abs() < 2.0) & (s["max_abs_e_z"] < 15.0)
    us = np.sort(s["control.u_ref"].unique())
    angs = np.sort(s["failure.stuck_dp_deg"].unique())
    piv = s.pivot_table(index="failure.stuck_dp_deg", columns="control.u_ref", values="rms_e_z")
    okp = s.pivot_table(index="failure.stuck_dp_deg", columns="control.u_ref", values="ok", aggfunc="first")
    bound = []
    for u in us:
        col = okp[u].to_numpy(bool)
        # largest angle such that every angle up to it holds depth
        k = np.argmin(col) if not col.all() else len(col)
        bound.append(angs[k - 1] if k > 0 else np.nan)
    uu = np.linspace(max(us.min(), 0.05), us.max(), 200)
    eq511 = np.degrees(stuck_angle_limit(uu, r_max, **p))
    eq516_10 = float(speed_limit(math.radians(10), 0.0, 1.1, m_v=float(vals["vehicle.m_v"]), r_max=r_max,
                                 r_bg_z=float(np.asarray(vals["vehicle.r_bg"])[2]), **p))
    fig, ax = plt.subplots(figsize=(8.5, 5.2), layout="constrained")
    m = ax.pcolormesh(us, angs, np.ma.masked_invalid(piv.to_numpy(float)), shading="nearest", cmap="viridis", vmin=0, vmax=5)
    cb = fig.colorbar(m, ax=ax)
    cb.set_label("rms |e_z| [m] (clipped at 5)")
    bad = s[~s["ok"]]
    ax.plot(bad["control.u_ref"], bad["failure.stuck_dp_deg"], "x", color="red", ms=4, label="fails (diverged or |final e_z| >= 2 m)")
    ax.plot(us, bound, "w-o", lw=2, ms=4, label="simulated boundary")
    ax.plot(uu, np.minimum(eq511, angs.max() * 1.2), "m--", lw=2, label="eq 5.11 / 5.15 (theta_d = 0)")
    ax.set_ylim(angs.min(), angs.max())
    ax.set_xlabel("control.u_ref [m/s]")
    ax.set_ylabel("stuck angle delta_f [deg]")
    ax.legend(fontsize=8, loc="upper right")
    path = ctx.out_dir / "boundary.png"
    fig.suptitle("Failsafe boundary: largest tolerable stuck angle over u_ref, MMA only")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    rows = [[u, b, float(np.degrees(stuck_angle_limit(u, r_max, **p)))] for u, b in zip(us, bound)]
    ratio = [b / a for _, b, a in rows if np.isfinite(b) and a < angs.max()]
    return dict(figures=[(path, "rms |e_z| over u_ref x stuck angle; simulated boundary (white) and eq 5.11 (magenta)")],
                tables=[("Boundary", ["u_ref [m/s]", "simulated largest ok angle [deg]", "eq 5.11 [deg]"], rows)],
                checks=[row("eq5_11_failsafe_boundary", "median simulated / eq 5.11 boundary",
                            float(np.median(ratio)) if ratio else float("nan"), 1.0, "~", 0.2, 0.5)],
                sentences=[f"Where the analytic limit is inside the grid, simulated / analytic boundary = {np.round(ratio, 2).tolist() if ratio else 'n/a'}; eq 5.16 with C_u = 1.1, delta_f = 10 deg gives u_ref < {eq516_10:.3f} m/s for this vehicle (thesis 0.9554)."])
