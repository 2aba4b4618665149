"""Battery travel for a pitch range over battery mass (sweeps/glider_battery_travel.toml): per
battery mass the steady dive pitch over the battery position (simulated), the travel that gives
pitch targets of 15, 25 and 35 deg (interpolated; twice that is the stroke for +-theta), against
the static balance x = (m_v z_g + m_p e) tan(theta) / m_p (no flow) and the flight model's steady
solution (model/glider.steady_glide, which adds the hydrodynamic moments of the flight)."""
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mmauv_jax.model.glider import steady_glide  # noqa: E402

BATTERY, MASS = "control.battery_dive_cm", "vehicle.m_p"
TARGETS = (15.0, 25.0, 35.0)  # deg of nose-down pitch


def travel_for(pitch_abs, battery, target):
    """The battery position (cm) where |pitch| reaches target, by linear interpolation; NaN if
    the sweep does not reach it."""
    order = np.argsort(pitch_abs)
    p, b = np.asarray(pitch_abs)[order], np.asarray(battery)[order]
    return float(np.interp(target, p, b)) if p[0] <= target <= p[-1] else math.nan


def analyse(ctx):
    s = ctx.result.summary
    v0 = dict(ctx.cfg.values)
    m_v, zg, e = v0["vehicle.m_v"], v0["vehicle.r_bg"][2], v0["vehicle.battery_offset"]
    vbd = v0["control.vbd_dive_cc"]
    masses = sorted(s[MASS].unique())
    need = {t: [] for t in TARGETS}
    model_dev = 0.0
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), layout="constrained")
    for m in masses:
        d = s[(s[MASS] == m) & ~s["diverged"]].sort_values(BATTERY)
        pitch = -d["final_theta_deg"].to_numpy()
        axes[0].plot(d[BATTERY], pitch, "o-", label=f"m_p = {m:g} kg")
        values = {**v0, MASS: m}
        for b, p in zip(d[BATTERY], pitch):
            try:
                model_dev = max(model_dev, abs(-steady_glide(values, 0.01 * b, vbd)[3] - p))
            except (ValueError, ZeroDivisionError, OverflowError):
                pass
        for t in TARGETS:
            need[t].append(travel_for(pitch, d[BATTERY], t))
    axes[0].set_xlabel("battery position [cm forward]")
    axes[0].set_ylabel("steady dive pitch, nose down [deg]")
    axes[0].legend(fontsize=7)
    static = {t: [100.0 * (m_v * zg + m * e) * math.tan(math.radians(t)) / m for m in masses] for t in TARGETS}
    for t in TARGETS:
        line = axes[1].plot(masses, need[t], "o-", label=f"{t:g} deg in flight")[0]
        axes[1].plot(masses, static[t], "--", color=line.get_color(), lw=0.8, label=f"{t:g} deg static")
    axes[1].set_xlabel("battery mass m_p [kg] (hull m_v fixed)")
    axes[1].set_ylabel("battery travel from centre [cm]")
    axes[1].legend(fontsize=7)
    fig.suptitle(f"Seaglider: battery travel for a dive pitch over battery mass (VBD {vbd:g} cc)")
    path = ctx.out_dir / "glider_battery_travel.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    head = ["m_p [kg]"] + [f"travel for {t:g} deg: flight / static [cm]" for t in TARGETS]
    rows = [[f"{m:g}"] + [f"{need[t][i]:.2f} / {static[t][i]:.2f}" for t in TARGETS] for i, m in enumerate(masses)]
    ratio = [need[t][i] / static[t][i] for t in TARGETS for i in range(len(masses)) if np.isfinite(need[t][i])]
    sent = [f"The simulated steady pitch agrees with the flight model's steady solution to {model_dev:.1e} deg "
            "over the runs.",
            f"In flight the battery must travel {min(ratio):.2f}-{max(ratio):.2f} times the static travel "
            "(the lift aft of the centre of buoyancy, net of the Munk moment, turns the nose into the "
            "flow: in a dive it adds nose-down pitch); "
            "a stroke of twice the travel gives the pitch range +-theta."]
    return {"figures": [(path, "steady pitch over battery position per mass; travel for a pitch over mass")],
            "tables": [("Battery travel for a nose-down pitch (in flight, interpolated / static balance)", head, rows)],
            "sentences": sent}
