"""Fig 5.14: tolerated stuck angles at u_ref = 1 m/s (ungoverned vs governed) and eq 5.12."""
import math

from mmauv_jax.studies.failsafe import failsafe_inputs, stuck_angle_limit


def ok_mask(s, tol=2.0):
    """A run 'holds depth' if it did not diverge and the final depth error is within tol m."""
    return (~s["diverged"].to_numpy(bool)) & (s["final_e_z"].abs().to_numpy(float) < tol) & \
        (s["max_abs_e_z"].to_numpy(float) < 15.0)


def analyse(ctx):
    s = ctx.result.summary
    vals = ctx.cfg.resolved()
    p = failsafe_inputs(vals)
    u = float(vals["control.u_ref"])
    lim = math.degrees(float(stuck_angle_limit(u, float(vals["vehicle.r_max"]), **p)))
    rows, sent = [], []
    for gov in (False, True):
        d = s[s["control.governor"] == gov]
        ok = ok_mask(d)
        ang = d["failure.stuck_dp_deg"].to_numpy(float)
        neg = ang[ok & (ang < 0)].min() if (ok & (ang < 0)).any() else float("nan")
        pos = ang[ok & (ang > 0)].max() if (ok & (ang > 0)).any() else float("nan")
        rows.append(["on" if gov else "off", int(ok.sum()), len(d), neg, pos, float(d["rms_e_z"].median())])
    sent.append(f"Eq 5.11 with this vehicle (|r_bdp,x| = l/2) gives |delta_f| < {lim:.1f} deg at u_ref = {u:g} m/s; the thesis prints 28.2 deg (unit arm).")
    sent.append(f"Without the governor {rows[0][1]} of {rows[0][2]} stuck angles hold depth (|final e_z| < 2 m, no divergence), range [{rows[0][3]:g}, {rows[0][4]:g}] deg; with it {rows[1][1]} of {rows[1][2]}, range [{rows[1][3]:g}, {rows[1][4]:g}] deg.")
    return dict(tables=[("Tolerated stuck angles (|final e_z| < 2 m, not diverged)",
                         ["governor", "angles ok", "angles", "most negative ok [deg]", "most positive ok [deg]", "median rms_e_z [m]"], rows)],
                sentences=sent)
