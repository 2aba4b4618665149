"""fit.png: the loss over iterations (every start), then logged vs simulated (start and fitted
values) per channel for up to two training and two held-out logs."""
from __future__ import annotations

import io as _io
from pathlib import Path

import numpy as np

from mmauv_jax.fit.spec import CHANNELS

SHOWN = ("pitch_deg", "depth_m", "zdot")
MAX_LOGS = 2


def write_figure(result, path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [("fitted", result.train, i) for i in range(min(MAX_LOGS, len(result.train["logs"])))]
    rows += [("held out", result.held_out, i)
             for i in range(min(MAX_LOGS, len(result.held_out["logs"])))]
    fig = plt.figure(figsize=(13, 2.8 * (len(rows) + 1) + 0.5))
    gs = fig.add_gridspec(len(rows) + 1, len(SHOWN))
    ax = fig.add_subplot(gs[0, :])
    h = result.history
    for s in sorted(set(h["start"])):
        hs = h[h["start"] == s]
        ax.plot(hs["iteration"], hs["loss"], "o-", ms=2.5, lw=1,
                label=f"start {s}" + (" (best)" if s == result.best_start else ""))
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("training loss (weighted mse + priors)")
    names = ", ".join(result.keys)
    ax.set_title("Loss over iterations: " + (names if len(names) <= 110 else
                                             f"{len(result.keys)} parameters (summary.json)"),
                 fontsize=10)
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8)
    t = result.grid_t
    for r, (kind, part, i) in enumerate(rows, start=1):
        grid = part["grid"]
        for j, ch in enumerate(SHOWN):
            c = list(CHANNELS).index(ch)
            ax = fig.add_subplot(gs[r, j])
            m = grid.mask[i, c] > 0
            if m.any():
                ax.plot(t[m], grid.target[i, c][m], "k.", ms=2, label="logged")
            valid = grid.mask[i].max(axis=0) > 0
            for ev, style, lab in ((part["before"], "C0--", "start values"),
                                   (part["after"], "C3-", "fitted")):
                y = np.where(valid, ev.sim[i, c], np.nan)
                ax.plot(t, y, style, lw=1.1, label=lab)
            rb, ra = part["before"].rms[i][ch], part["after"].rms[i][ch]
            unit = CHANNELS[ch][1]
            ax.set_title(f"{kind} {part['logs'][i]}: {ch}, rms {rb:.3g} -> {ra:.3g} {unit}",
                         fontsize=8)
            if ch == "depth_m":
                ax.invert_yaxis()
            ax.grid(True, alpha=0.3)
            if r == len(rows):
                ax.set_xlabel("t [s]")
            if r == 1 and j == 0:
                ax.legend(fontsize=7)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    from mmauv_jax.output.io import atomic_write_bytes

    path = Path(path)
    atomic_write_bytes(path, buf.getvalue())
    return path
