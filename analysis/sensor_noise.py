"""Sensor noise: Monte Carlo over sensors.seed of rms e_z, plane activity (mean
|delta rate|) and moving-mass use (mean |tau_p,x|, peak |v_p,x|) over the depth and pitch sensor
sigmas: mean and 5-95 % band over the seeds."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

METRICS = [("rms_e_z", "rms e_z [m]"), ("mean_abs_delta_rate_deg_s", "mean |delta rate| [deg/s]"),
           ("mean_abs_tau_p", "mean |tau_p,x| [N]"), ("max_abs_v_px", "peak |v_p,x| [m/s]")]


def analyse(ctx):
    s = ctx.result.summary
    s = s[~s["diverged"]]
    pitch = sorted(s["sensors.pitch_sigma_deg"].unique())
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 3.6), layout="constrained")
    rows = []
    for ax, (m, label) in zip(axes, METRICS):
        for p in pitch:
            g = s[s["sensors.pitch_sigma_deg"] == p].groupby("sensors.depth_sigma")[m]
            mean, lo, hi = g.mean(), g.quantile(0.05), g.quantile(0.95)
            ax.plot(mean.index, mean.to_numpy(), "o-", label=f"pitch sigma {p:g} deg")
            ax.fill_between(mean.index, lo.to_numpy(), hi.to_numpy(), alpha=0.2)
        ax.set_xlabel("sensors.depth_sigma [m]")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    n_seeds = s["sensors.seed"].nunique()
    fig.suptitle(f"Mean and 5-95 % band over {n_seeds} seeds")
    path = ctx.out_dir / "noise_bands.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    for (d, p), g in s.groupby(["sensors.depth_sigma", "sensors.pitch_sigma_deg"]):
        rows.append([f"{d:g}", f"{p:g}"] + [f"{g[m].mean():.3g}" for m, _ in METRICS])
    base = s[(s["sensors.depth_sigma"] == 0) & (s["sensors.pitch_sigma_deg"] == 0)]["rms_e_z"].mean()
    worst = s[(s["sensors.depth_sigma"] == s["sensors.depth_sigma"].max())
              & (s["sensors.pitch_sigma_deg"] == s["sensors.pitch_sigma_deg"].max())]["rms_e_z"].mean()
    sent = [f"Over {n_seeds} seeds: mean rms e_z {base:.3f} m with ideal sensors, {worst:.3f} m at the largest "
            "sigmas of both sensors."]
    head = ["depth sigma [m]", "pitch sigma [deg]"] + [lab for _, lab in METRICS]
    return {"figures": [(path, "rms e_z, plane activity and mass use over the sensor sigmas (Monte Carlo bands)")],
            "tables": [("Means over the seeds", head, rows)], "sentences": sent}
