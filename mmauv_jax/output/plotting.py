"""Generic figure kinds: time-series panels, heatmaps of a metric over two axes or over
time x axis. Matplotlib with the Agg backend; PNG out."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

# (title, [(column, label, style)], y label) of the `mmauv simulate` figure.
SIMULATE_PANELS = (
    ("Depth", [("z", "z", "-"), ("z_d", "z_d (reference model)", "--"), ("z_ref", "z_ref", ":")],
     "depth z [m] (down)"),
    ("Pitch", [("theta_deg", "theta", "-"), ("theta_d_deg", "theta_d", "--"),
               ("theta_max_deg", "theta_max", ":")], "pitch [deg]"),
    ("Moving mass", [("r_px", "r_bp,x", "-"), ("r_d", "r_bp,x,d", "--")], "position [m]"),
    ("Dive-planes", [("delta_dp_deg", "delta_dp", "-")], "angle [deg]"),
    ("Thrust and plane drag", [("thrust_N", "thrust F_u", "-"), ("dp_drag_N", "plane drag", "--")],
     "force [N]"),
)

# the replay figure (`mmauv simulate` on scenario.reference = "replay"): logged vs simulated
REPLAY_PANELS = (
    ("Depth", [("z", "z", "-")], "depth z [m] (down)"),
    ("Pitch", [("theta_deg", "theta", "-")], "pitch [deg]"),
    ("Roll", [("phi_deg", "phi", "-")], "roll [deg]"),
    ("Heading", [("psi_deg", "psi", "-")], "heading [deg]"),
    ("Vertical speed", [("zdot", "zdot (down)", "-")], "[m/s]"),
)


def save_png(fig, path: str | Path) -> Path:
    """Lay out `fig`, write it as PNG at `path` (folders made), close it; returns the path."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

def time_series_panels(traces: Mapping[str, pd.DataFrame], path: str | Path, title: str = "",
                       panels: Sequence = SIMULATE_PANELS, invert_depth: bool = True,
                       t_diverged: float | None = None, t_lost_depth: float | None = None) -> Path:
    """One panel per quantity, one line style per channel, one colour per labelled trace.

    `t_diverged` (s): the run diverged then; the time after it is shaded on every panel (the
    trace is frozen there, not a real state) and the title says so. `t_lost_depth` (s): the run
    lost its depth then (|e_z| > scenario.max_depth_error): a dashed line and the title say so.
    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 2.3 * len(panels) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (ptitle, lines, ylabel) in zip(axes, panels):
        for i, (name, df) in enumerate(traces.items()):
            for j, (col, label, style) in enumerate(lines):
                # with several traces, reference lines are drawn for the first one only
                if col not in df or (i > 0 and j > 0):
                    continue
                lab = label if len(traces) == 1 else f"{name}: {label}"
                ax.plot(df["t"], df[col], style, color=colours[i % len(colours)], lw=1.2,
                        label=lab)
        if t_diverged is not None and np.isfinite(t_diverged):
            ax.axvspan(t_diverged, max(float(df["t"].max()) for df in traces.values()),
                       color="red", alpha=0.12, lw=0,
                       label=(f"diverged (t >= {t_diverged:.2f} s): frozen, not a state"
                              if ax is axes[0] else None))
            ax.axvline(t_diverged, color="red", lw=1)
        if t_lost_depth is not None and np.isfinite(t_lost_depth):
            ax.axvline(t_lost_depth, color="darkorange", lw=1.2, ls="--",
                       label=f"lost depth (t = {t_lost_depth:.1f} s)" if ax is axes[0] else None)
        ax.set_title(ptitle, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=2)
        if ptitle == "Depth" and invert_depth:
            ax.invert_yaxis()
    axes[-1].set_xlabel("time t [s]")
    if t_diverged is not None and np.isfinite(t_diverged):
        title = (title + "\n" if title else "") + f"DIVERGED at t = {t_diverged:.2f} s (shaded after)"
    if t_lost_depth is not None and np.isfinite(t_lost_depth):
        title = (title + "\n" if title else "") + (f"LOST DEPTH at t = {t_lost_depth:.1f} s (|e_z| beyond "
                                                   "scenario.max_depth_error; dashed line)")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_png(fig, path)


def heatmap(x, y, c, path: str | Path, xlabel: str, ylabel: str, clabel: str, title: str = "",
            vmin=None, vmax=None, cmap: str = "viridis", overlay=None) -> Path:
    """pcolormesh of c[len(y), len(x)] over the x and y grids, with a labelled colour bar.

    `overlay` is an optional list of (x, y, style, label) lines drawn on top.
    """
    fig, ax = plt.subplots(figsize=(8, 4.8))
    mesh = ax.pcolormesh(np.asarray(x), np.asarray(y), np.ma.masked_invalid(np.asarray(c)),
                         shading="nearest", cmap=cmap, vmin=vmin, vmax=vmax)
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label(clabel)
    for ox, oy, style, label in overlay or ():
        ax.plot(ox, oy, style, lw=2, label=label)
    if overlay:
        ax.legend(loc="best", fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    return save_png(fig, path)
