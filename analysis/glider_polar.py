"""The Seaglider polar (sweeps/glider_polar.toml): per run the steady straight glide at the end of
the horizon (speed, glide angle, horizontal and vertical speed, pitch) against the flight model's
steady solution of the same plant (model/glider.steady_glide: Eriksen's force balance and the
pitch moment balance, solved in NumPy); figures of glide angle and horizontal speed over the
battery position per buoyancy, and the polar (vertical over horizontal speed)."""
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mmauv_jax.model.glider import steady_glide  # noqa: E402

BATTERY, VBD = "control.battery_dive_cm", "control.vbd_dive_cc"


def final_glide(result):
    """Per run_id: (U, glide angle deg, horizontal speed, vertical speed, pitch deg, steady: the
    largest change of U, zdot and pitch over the last trace interval) from the traces."""
    tr = result.traces.sort_values(["run_id", "t"])
    last = tr.groupby("run_id").tail(1).set_index("run_id")
    prev = tr.groupby("run_id").nth(-2).set_index("run_id")
    U, zdot, pitch = last["U_r"], last["zdot"], last["theta_deg"]
    change = np.maximum.reduce([np.abs(last[c] - prev[c]) for c in ("U_r", "zdot", "theta_deg")])
    gamma = np.degrees(np.arcsin(zdot / U))
    return dict(U=U, gamma=gamma, horizontal=np.sqrt(U * U - zdot * zdot), zdot=zdot, pitch=pitch,
                change=change)


def model_solution(values, battery_cm, vbd_cc):
    """(U, gamma deg, pitch deg) of the flight model's steady glide, NaN where it has none."""
    try:
        U, _, gamma, pitch = steady_glide(values, 0.01 * battery_cm, vbd_cc)
    except (ValueError, ZeroDivisionError, OverflowError):
        return math.nan, math.nan, math.nan
    return U, gamma, pitch


def analyse(ctx):
    s = ctx.result.summary.set_index("run_id")
    g = final_glide(ctx.result)
    values = dict(ctx.cfg.values)
    rows, dev = [], []
    for rid, r in s.iterrows():
        U_m, gamma_m, pitch_m = model_solution(values, r[BATTERY], r[VBD])
        dev.append((abs(g["U"][rid] - U_m) / U_m, abs(g["gamma"][rid] - gamma_m), abs(g["pitch"][rid] - pitch_m)))
        rows.append((r[BATTERY], r[VBD], g["pitch"][rid], g["gamma"][rid], g["U"][rid], g["horizontal"][rid],
                     g["zdot"][rid], U_m, gamma_m, pitch_m, bool(r["diverged"])))
    a = np.array([x[:10] for x in rows], float)
    vbds = sorted(set(a[:, 1]), reverse=True)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), layout="constrained")
    for v in vbds:
        d = a[a[:, 1] == v]
        d = d[np.argsort(d[:, 0])]
        line = axes[0].plot(d[:, 0], d[:, 3], "o-", label=f"VBD {v:g} cc")[0]
        axes[0].plot(d[:, 0], d[:, 8], "--", color=line.get_color(), lw=0.8)
        axes[1].plot(d[:, 0], d[:, 5], "o-", color=line.get_color())
        axes[1].plot(d[:, 0], d[:, 7] * np.cos(np.radians(d[:, 8])), "--", color=line.get_color(), lw=0.8)
        axes[2].plot(d[:, 5], d[:, 6], "o-", color=line.get_color(), label=f"VBD {v:g} cc")
    axes[0].set_xlabel("battery position [cm forward]")
    axes[0].set_ylabel("glide angle below horizontal [deg]")
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("battery position [cm forward]")
    axes[1].set_ylabel("horizontal speed [m/s]")
    axes[2].set_xlabel("horizontal speed [m/s]")
    axes[2].set_ylabel("vertical speed dz/dt [m/s] (down)")
    axes[2].invert_yaxis()
    axes[2].set_title("polar: one line per VBD, points along the battery position", fontsize=9)
    fig.suptitle("Seaglider steady glide: simulated (points) and the flight model's steady solution (dashed)")
    path = ctx.out_dir / "glider_polar.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    dev = np.array(dev)
    steady = float(np.max(g["change"]))
    ok = np.isfinite(dev).all(axis=1)
    sent = [f"Steady at the end: the largest change of U, dz/dt or pitch over the last trace interval "
            f"is {steady:.1e}.",
            f"Simulated against the flight model's steady solution over the {int(ok.sum())} runs where it has "
            f"one: speed within {np.nanmax(dev[:, 0]):.1e} (relative), glide angle within "
            f"{np.nanmax(dev[:, 1]):.1e} deg, pitch within {np.nanmax(dev[:, 2]):.1e} deg."]
    i_flat = int(np.argmin(a[:, 3]))
    i_fast = int(np.argmax(a[:, 5]))
    sent.append(f"Shallowest glide {a[i_flat, 3]:.1f} deg (battery {a[i_flat, 0]:g} cm, VBD {a[i_flat, 1]:g} cc, "
                f"{a[i_flat, 5]:.3f} m/s horizontal); fastest horizontal speed {a[i_fast, 5]:.3f} m/s "
                f"(battery {a[i_fast, 0]:g} cm, VBD {a[i_fast, 1]:g} cc, glide angle {a[i_fast, 3]:.1f} deg).")
    head = ["VBD [cc]", "battery [cm]", "pitch [deg]", "glide angle [deg]", "U [m/s]", "horizontal [m/s]",
            "dz/dt [m/s]", "model U [m/s]", "model glide angle [deg]", "model pitch [deg]"]
    table = [[f"{x[1]:g}", f"{x[0]:g}", f"{x[2]:.3f}", f"{x[3]:.3f}", f"{x[4]:.4f}", f"{x[5]:.4f}",
              f"{x[6]:.4f}", f"{x[7]:.4f}", f"{x[8]:.3f}", f"{x[9]:.3f}"] for x in sorted(rows, key=lambda r: (-r[1], r[0]))]
    return {"figures": [(path, "glide angle and horizontal speed over the battery position, and the polar")],
            "tables": [("Steady glide per run, simulated and the flight model's solution", head, table)],
            "sentences": sent}
