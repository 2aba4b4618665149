"""Monte-Carlo study: spread of the depth error under +-10 % model uncertainty, and its drivers.

For each actuation mode: the distribution of rms e_z over the draws (histogram, 5/50/95 %
quantiles) and the Spearman rank correlation of each perturbed parameter with rms e_z (which
uncertainty matters). Rank correlation = Pearson correlation of the ranks (no scipy needed).
"""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def _ranks(x):
    return pd.Series(np.asarray(x, float)).rank().to_numpy()


def spearman(x, y) -> float:
    """Spearman rank correlation of two samples (NaN when one is constant)."""
    rx, ry = _ranks(x), _ranks(y)
    if np.std(rx) == 0 or np.std(ry) == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


def analyse(ctx):
    s = ctx.result.summary
    params = [k for k in ctx.cfg.tables["sweep"]["axes"] if k != "control.actuation"]
    acts = list(dict.fromkeys(s["control.actuation"]))
    fig, (ax_h, ax_c) = plt.subplots(1, 2, figsize=(12, 4.6), layout="constrained")
    rows, sent = [], []
    width = 0.8 / max(len(acts), 1)
    for i, act in enumerate(acts):
        d = s[(s["control.actuation"] == act) & ~s["diverged"]]
        rms = d["rms_e_z"].to_numpy(float)
        ax_h.hist(rms, bins=20, alpha=0.6, label=f"{act} ({len(d)} runs)")
        corr = [spearman(d[p], rms) for p in params]
        ax_c.barh(np.arange(len(params)) + (i - (len(acts) - 1) / 2) * width, corr, height=width, label=act)
        q5, q50, q95 = np.quantile(rms, [0.05, 0.5, 0.95]) if len(rms) else (np.nan,) * 3
        k = int(np.nanargmax(np.abs(corr))) if np.isfinite(corr).any() else 0
        n_div = int(s[s["control.actuation"] == act]["diverged"].sum())
        rows.append([act, len(d) + n_div, n_div, q5, q50, q95, params[k], corr[k]])
        sent.append(f"{act}: rms e_z {q5:.3f} / {q50:.3f} / {q95:.3f} m (5/50/95 %), spread "
                    f"{100 * (q95 - q5) / q50:.0f} % of the median for +-10 % uncertainty; {n_div} diverged; "
                    f"the strongest driver is {params[k]} (rank correlation {corr[k]:+.2f}).")
    ax_h.set_xlabel("rms e_z [m]")
    ax_h.set_ylabel("draws")
    ax_h.set_title("Distribution over the draws", fontsize=10)
    ax_h.legend(fontsize=8)
    ax_h.grid(alpha=0.3)
    ax_c.set_yticks(np.arange(len(params)), [p.split(".", 1)[1] for p in params])
    ax_c.axvline(0, color="k", lw=0.8)
    ax_c.set_xlim(-1, 1)
    ax_c.set_xlabel("Spearman rank correlation with rms e_z [-]")
    ax_c.set_title("Which uncertainty drives the depth error", fontsize=10)
    ax_c.legend(fontsize=8)
    ax_c.grid(alpha=0.3, axis="x")
    path = ctx.out_dir / "mc_sensitivity.png"
    fig.suptitle("Monte-Carlo: rms depth error under +-10 % model uncertainty")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"figures": [(path, "distribution of rms e_z over the draws (left) and rank correlation "
                               "of each perturbed parameter with it (right)")],
            "tables": [("Spread and drivers", ["actuation", "draws", "diverged", "rms e_z 5 % [m]",
                                               "median [m]", "95 % [m]", "strongest driver",
                                               "rank correlation"], rows)],
            "sentences": sent}
