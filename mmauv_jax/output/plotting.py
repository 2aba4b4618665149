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

# (title, [(column, label, style)], y label) of the `mmauv simulate` figure; a 4th element names
# the x column of a panel that is not over time (the x-y track).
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
TRACK_PANEL = ("Track (north up)", [("x_n", "track", "-")], "north x [m]", "y_n")
STEERING_PANELS = (
    ("Heading", [("psi_deg", "psi", "-"), ("psi_d_deg", "psi_d (heading law)", "--")], "heading [deg]"),
    ("Rudder", [("delta_rudder_deg", "delta_r (> 0: tail to starboard)", "-")], "angle [deg]"),
)
REMUS_PANELS = (
    ("Stern planes", [("delta_dp_deg", "delta_s", "-")], "angle [deg]"),
    ("Propeller thrust and plane drag", [("thrust_N", "propeller thrust (1 - t) T", "-"),
                                         ("dp_drag_N", "plane drag", "--")], "force [N]"),
    ("Propeller speed", [("rpm", "rpm", "-")], "rpm [1/min]"),
)
# the Seaglider's own actuators and what they move (no planes, no thruster)
GLIDER_PANELS = (
    ("Depth", [("z", "z", "-"), ("z_d", "target depth (dive, then climb)", "--")], "depth z [m] (down)"),
    ("Pitch", [("theta_deg", "theta", "-")], "pitch [deg]"),
    ("Vertical speed", [("zdot", "zdot (down)", "-")], "[m/s]"),
    ("Battery position", [("battery_x_cm", "battery x (> 0 forward: nose down)", "-")], "[cm]"),
    ("Battery roll and vehicle roll", [("battery_roll_deg", "battery roll", "-"),
                                       ("phi_deg", "vehicle roll phi", "--")], "[deg]"),
    ("Heading", [("psi_deg", "psi", "-")], "heading [deg]"),
    ("Buoyancy engine", [("vbd_cc", "VBD volume change (> 0: buoyant)", "-")], "[cc]"),
)

# the replay figure (`mmauv simulate` on scenario.reference = "replay"): logged vs simulated
REPLAY_PANELS = (
    ("Depth", [("z", "z", "-")], "depth z [m] (down)"),
    ("Pitch", [("theta_deg", "theta", "-")], "pitch [deg]"),
    ("Roll", [("phi_deg", "phi", "-")], "roll [deg]"),
    ("Heading", [("psi_deg", "psi", "-")], "heading [deg]"),
    ("Vertical speed", [("zdot", "zdot (down)", "-")], "[m/s]"),
)

def simulate_panels(values: Mapping) -> tuple:
    """The panels of `mmauv simulate`'s figure for a resolved config (`Config.resolved()`): the
    thesis's five; with a rudder (a heading law or manoeuvre needs one) the x-y track, heading
    and rudder; for a REMUS preset its stern planes, propeller thrust and rpm, and no moving-mass
    panel while m_p is the preset's own negligible mass; for the Seaglider its battery, roll,
    heading, buoyancy engine and vertical speed (`GLIDER_PANELS`)."""
    from mmauv_jax.config.presets import preset_values

    preset = str(values.get("vehicle.preset", "lovdal2021"))
    if preset == "seaglider":
        return GLIDER_PANELS
    by_title = {p[0]: p for p in SIMULATE_PANELS}
    panels = [by_title["Depth"], by_title["Pitch"]]
    remus = preset.startswith("remus100")
    if not (remus and values.get("vehicle.m_p") == preset_values(preset).get("vehicle.m_p")):
        panels.append(by_title["Moving mass"])
    panels += list(REMUS_PANELS) if remus else [by_title["Dive-planes"], by_title["Thrust and plane drag"]]
    if values.get("vehicle.rudder"):
        heading, rudder = STEERING_PANELS
        if values.get("control.heading_law", "none") == "none":  # no psi_d without a law
            heading = (heading[0], heading[1][:1], heading[2])
        panels = [TRACK_PANEL] + panels + [heading, rudder]
    return tuple(panels)


def save_png(fig, path: str | Path, top: float = 1.0) -> Path:
    """Lay out `fig` below `top` (a fraction of its height: room for a suptitle), write it as
    PNG at `path` (folders made), close it; returns the path."""
    fig.tight_layout(rect=(0.0, 0.0, 1.0, top))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

def time_series_panels(traces: Mapping[str, pd.DataFrame], path: str | Path, title: str = "",
                       panels: Sequence = SIMULATE_PANELS, invert_depth: bool = True,
                       t_diverged: float | None = None, t_lost_depth: float | None = None,
                       waypoints: Sequence | None = None) -> Path:
    """One panel per quantity, one line style per channel, one colour per labelled trace.

    `panels` as SIMULATE_PANELS (`simulate_panels` picks them for a config); a panel with an x
    column (the track) is drawn over that column, with `waypoints` ([x, y, ...] points) on it.

    `t_diverged` (s): the run diverged then; the time after it is shaded on every panel (the
    trace is frozen there, not a real state) and the title says so. `t_lost_depth` (s): the run
    lost its depth then (|e_z| > scenario.max_depth_error): a dashed line and the title say so.
    """
    if not traces:
        raise ValueError("time_series_panels: no traces to draw (an empty figure says nothing)")
    fig, axes, timed = _panel_axes(panels)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, panel in zip(axes, panels):
        ptitle, lines, ylabel = panel[:3]
        xcol = panel[3] if len(panel) > 3 else "t"
        _trace_lines(ax, traces, lines, xcol, colours)
        ax.set_title(ptitle, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if xcol != "t":
            _finish_track(ax, waypoints)
            continue
        _mark_events(ax, traces, t_diverged, t_lost_depth, first=ax is timed[0])
        ax.legend(fontsize=7, loc="best", ncol=2)
        if ptitle == "Depth" and invert_depth:
            ax.invert_yaxis()
    timed[-1].set_xlabel("time t [s]")
    title = _events_title(title, t_diverged, t_lost_depth)
    top = 1.0
    if title:
        fig.suptitle(title, fontsize=10)
        top = 1.0 - (0.2 * (title.count("\n") + 1) + 0.1) / fig.get_figheight()  # inches of text
    return save_png(fig, path, top)


def _panel_axes(panels: Sequence) -> tuple:
    """(figure, axes, the axes over time) of one panel per row, 10 in wide: the track 2.5 x a
    time panel's height (~2.3 in, 1.9 past six panels); the time panels share their x axis,
    labelled on the last one only."""
    height = 2.3 if len(panels) <= 6 else 1.9
    ratios = [2.5 if len(p) > 3 else 1.0 for p in panels]  # the track needs room for its shape
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, height * sum(ratios) + 0.6),
                             height_ratios=ratios)
    axes = np.atleast_1d(axes)
    timed = [ax for ax, p in zip(axes, panels) if len(p) < 4]
    for ax in timed[:-1]:
        ax.sharex(timed[-1])
        ax.tick_params(labelbottom=False)
    return fig, axes, timed


def _trace_lines(ax, traces: Mapping[str, pd.DataFrame], lines: Sequence, xcol: str,
                 colours: Sequence) -> None:
    """A panel's channels `lines` [(column, label, style)] over column `xcol`, one colour per
    trace; with several traces only the first channel of each past the first trace."""
    for i, (name, df) in enumerate(traces.items()):
        for j, (col, label, style) in enumerate(lines):
            # with several traces, reference lines are drawn for the first one only
            if col not in df or xcol not in df or (i > 0 and j > 0):
                continue
            lab = label if len(traces) == 1 else f"{name}: {label}"
            ax.plot(df[xcol], df[col], style, color=colours[i % len(colours)], lw=1.2,
                    label=lab)


def _finish_track(ax, waypoints: Sequence | None) -> None:
    """The x-y track panel: `waypoints` ([x, y, ...]) dotted on it, east to the right, north
    up, true shape (equal axes)."""
    if waypoints is not None:
        ax.plot([p[1] for p in waypoints], [p[0] for p in waypoints], "k:", lw=1, marker="o",
                ms=3, label="waypoints")
    ax.set_xlabel("east y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")


def _mark_events(ax, traces: Mapping[str, pd.DataFrame], t_diverged: float | None,
                 t_lost_depth: float | None, first: bool) -> None:
    """On a time panel: the time after divergence (s) shaded red with a line at it, and a
    dashed line at the loss of depth (s); labelled on the `first` panel only."""
    if t_diverged is not None and np.isfinite(t_diverged):
        ax.axvspan(t_diverged, max(float(df["t"].max()) for df in traces.values()),
                   color="red", alpha=0.12, lw=0,
                   label=(f"diverged (t >= {t_diverged:.2f} s): frozen, not a state"
                          if first else None))
        ax.axvline(t_diverged, color="red", lw=1)
    if t_lost_depth is not None and np.isfinite(t_lost_depth):
        ax.axvline(t_lost_depth, color="darkorange", lw=1.2, ls="--",
                   label=f"lost depth (t = {t_lost_depth:.1f} s)" if first else None)


def _events_title(title: str, t_diverged: float | None, t_lost_depth: float | None) -> str:
    """`title` with a line per event: the divergence time and the loss of depth (s)."""
    if t_diverged is not None and np.isfinite(t_diverged):
        title = (title + "\n" if title else "") + f"DIVERGED at t = {t_diverged:.2f} s (shaded after)"
    if t_lost_depth is not None and np.isfinite(t_lost_depth):
        title = (title + "\n" if title else "") + (f"LOST DEPTH at t = {t_lost_depth:.1f} s (|e_z| beyond "
                                                   "scenario.max_depth_error; dashed line)")
    return title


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
