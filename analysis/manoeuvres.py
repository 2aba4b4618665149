"""Standard manoeuvres (control/manoeuvres.py): x-y tracks of the turning circles, heading
of the zig-zags, and the top view and depth of the survey, from the study's traces."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

SPEED, LIMIT = "control.u_ref", "vehicle.rudder_max_deg"


def _spins(tr, t0, r_c):
    """max |r| after the execute above 3 r_c: the turn is lost (the rudder cannot hold it)."""
    after = tr[tr["t"] >= t0]
    return float(np.abs(after["r"]).max()) > 3.0 * r_c


def _by_run(ctx):
    s, tr = ctx.result.summary, ctx.result.traces
    return s, {rid: g for rid, g in tr.groupby("run_id")}


def _turning(ctx, zigzag):
    s, runs = _by_run(ctx)
    vals = ctx.cfg.resolved()
    t0, r_c = vals["scenario.t_manoeuvre"], np.deg2rad(vals["scenario.turn_rate_deg_s"])
    speeds = sorted(s[SPEED].unique())
    fig, axes = plt.subplots(1, len(speeds), figsize=(max(7.0, 4.6 * len(speeds)), 4.4), layout="constrained",
                             squeeze=False)
    rows, lost = [], []
    for ax, u in zip(axes[0], speeds):
        for _, row in s[s[SPEED] == u].sort_values(LIMIT).iterrows():
            g = runs[row["run_id"]]
            spin = bool(row["diverged"]) or _spins(g, t0, r_c)
            lab = f"limit {row[LIMIT]:g} deg" + (" (lost)" if spin else "")
            if zigzag:
                ax.plot(g["t"], g["psi_deg"], lw=1.0, label=lab)
            else:
                go = g["t"] >= t0 - 20.0
                ax.plot(g["y_n"][go], g["x_n"][go], lw=1.0, label=lab)
            if spin:
                lost.append(f"u_ref {u:g} m/s, limit {row[LIMIT]:g} deg")
            figs = ["overshoot1_deg", "overshoot2_deg"] if zigzag else ["advance_m", "transfer_m",
                                                                         "tactical_diameter_m"]
            rows.append([f"{u:g}", f"{row[LIMIT]:g}"] + [f"{row[m]:.3g}" for m in figs]
                        + [f"{row['max_abs_rudder_deg']:.3g}", "yes" if spin else "no"])
        if zigzag:
            ax.set_xlim(t0 - 5.0, t0 + 60.0)
            ax.set_ylim(-40.0, 40.0)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("psi [deg]")
        else:
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("y_n (east) [m]")
            ax.set_ylabel("x_n (north) [m]")
        ax.set_title(f"u_ref = {u:g} m/s")
        ax.legend(fontsize=7)
    name = "zigzag_psi.png" if zigzag else "turning_tracks.png"
    what = "heading of the zig-zags" if zigzag else "x-y tracks of the turning circles (from 20 s before the execute)"
    fig.suptitle(f"{what}; r_c = {np.rad2deg(r_c):g} deg/s from t = {t0:g} s")
    path = ctx.out_dir / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    head = ["u_ref [m/s]", "rudder limit [deg]"] + (
        ["overshoot 1 [deg]", "overshoot 2 [deg]"] if zigzag else ["advance [m]", "transfer [m]", "tactical diameter [m]"]
    ) + ["max |rudder| [deg]", "lost (spin)"]
    sent = [f"{len(s) - len(lost)} of {len(s)} runs hold the commanded turn"
            + (f"; lost: {', '.join(lost)}." if lost else ".")]
    return {"figures": [(path, what)], "tables": [("Figures of the manoeuvre", head, rows)], "sentences": sent}


def _survey(ctx):
    s, runs = _by_run(ctx)
    wps = np.asarray(ctx.cfg.resolved()["scenario.waypoints"], float)
    fig, (top, cross, side) = plt.subplots(1, 3, figsize=(16, 4.8), layout="constrained")
    top.plot(wps[:, 1], wps[:, 0], "k--", lw=0.8, label="waypoint legs")
    rows = []
    for _, row in s.iterrows():
        g = runs[row["run_id"]]
        law = row["control.heading_law"]
        top.plot(g["y_n"], g["x_n"], lw=1.0, label=law)
        side.plot(g["t"], g["z"], lw=1.0, label=f"{law}: z")
        cross.plot(g["t"], g["e_y"], lw=1.0, label=law)
        rows.append([law] + [f"{row[m]:.3g}" for m in ("track_error_rms_m", "track_error_max_m",
                                                          "mean_abs_cross_track", "rms_e_z")])
    side.plot(g["t"], g["z_ref"], "k:", lw=0.8, label="z_ref (last run)")
    top.set_xlim(-10.0, float(wps[:, 1].max()) + 10.0)
    top.set_xlabel("y_n (east) [m]")
    top.set_ylabel("x_n (north) [m]")
    top.set_title("top view (current flows east, weaker with depth)")
    top.legend(fontsize=7)
    cross.set_xlabel("t [s]")
    cross.set_ylabel("e_y [m] (> 0: right of the leg)")
    cross.set_ylim(-2.0, 2.0)
    cross.set_title("cross-track error (the corners leave the scale)")
    cross.legend(fontsize=7)
    side.invert_yaxis()
    side.set_xlabel("t [s]")
    side.set_ylabel("z (depth) [m]")
    side.set_title("depth: yo-yo between the legs' end depths")
    side.legend(fontsize=7)
    path = ctx.out_dir / "survey_xy.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    head = ["heading law", "track error rms [m]", "track error max [m]", "mean |e_y| [m]", "rms e_z [m]"]
    return {"figures": [(path, "survey: x-y track and depth in a depth-varying cross-current")],
            "tables": [("Track errors", head, rows)], "sentences": []}


def analyse(ctx):
    ref = ctx.cfg.resolved()["scenario.reference"]
    if ref == "turning_circle":
        return _turning(ctx, zigzag=False)
    if ref == "zigzag":
        return _turning(ctx, zigzag=True)
    if ref == "survey":
        return _survey(ctx)
    raise ValueError(f"analysis/manoeuvres.py: no analysis for scenario.reference {ref!r}")
