"""The files of a design run: designs.parquet, best.toml (and front/weight-N.toml),
history.parquet, grid.parquet, summary.json, design.png (`mmauv design` and the report)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np


def _toml(spec, row) -> dict:
    out: dict = {}
    for k in spec.keys:
        section, name = k.split(".", 1)
        out.setdefault(section, {})[name] = float(row[k])
    return out


def summary_dict(spec, res) -> dict:
    """summary.json's content (also used by the report's studies)."""
    front, ch = res.front, res.chosen
    row = front.loc[ch]
    w = float(row["weight"])
    grad = {"objective": float(row["total"]), "runs": res.runs["gradient_per_weight"],
            "design": {k: float(row[k]) for k in spec.keys}, "weight": w,
            "cost": float(row["cost"]), "mission": float(row["objective"]),
            "objective_held_out": float(row["objective_held_out"]),
            "feasible_held_out": bool(row.get("feasible_held_out", row["feasible"]))}
    out = {"weights": list(spec.cost_weights), "chosen_weight": w, "gradient_best": grad,
           "runs": res.runs, "wall_s": res.wall, "baseline": res.baseline,
           "scales": dict(zip(("ise", "overshoot", "dp_drag", "mma_work", "saturation"),
                              res.scales.tolist())),
           "front": front.to_dict(orient="records")}
    if res.check:
        c = next(c for c in res.check if c["weight"] == w)
        out["grid_best"] = {"objective": c["grid_objective"], "runs": c["grid_runs"],
                            "design": c["grid_design"], "weight": w,
                            "gains": spec.grid_gains.value if spec.gains else "none"}
        if c["compared"] == "fixed_gains":  # the gradient that searched what the grid searched
            out["gradient_fixed_gains"] = {"objective": c["gradient_objective"],
                                           "runs": c["gradient_runs"],
                                           "design": c["gradient_design"], "weight": w}
        out["check"] = res.check
        out["check_compared"] = res.check[0]["compared"]
        out["check_all_within_2pct"] = all(c["within_2pct"] for c in res.check)
        out["runs_ratio"] = res.check[0]["runs_ratio"]
    return out


def write_figure(spec, res, path: Path, title: str = "") -> Path:
    """design.png (2 x 2 panels): the front, its cost terms, its designs and the optimiser's
    history, along the cost weights; `title` is wrapped at 100 characters. Returns `path`."""
    import io as _io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mmauv_jax.output.io import atomic_write_bytes

    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    _front_panel(axes[0, 0], spec, res)
    _cost_panel(axes[0, 1], res)
    _designs_panel(axes[1, 0], spec, res)
    _history_panel(axes[1, 1], spec, res)
    if title:  # a long list of keys is wrapped, not cut at the figure's edges
        fig.suptitle("\n".join(textwrap.wrap(title, 100)))
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _front_panel(ax, spec, res) -> None:
    """Cost against the mission objective: the grid, the grid's best per weight, the gradient's
    front (training o, held-out s, one colour per weight) and the config's design."""
    import matplotlib.pyplot as plt

    f, g = res.front, res.grid
    fixed = res.fixed_gains_check
    if g is not None:
        how = ("gains tuned" if spec.gains and spec.grid_gains == "tuned" else
               "gains fixed" if spec.gains else "no gains")
        ax.scatter(g["cost"], g["objective"], s=8, c="0.7", label=f"grid ({len(g)} designs, {how})")
        for c in res.check:
            ax.plot(c["grid_cost"], c["grid_mission"], "kx", ms=9, mew=2)
        ax.plot([], [], "kx", ms=9, mew=2, label="grid's best at each weight")
    if fixed:
        ax.plot([c["gradient_cost"] for c in res.check], [c["gradient_mission"] for c in res.check],
                "+", color="C1", ms=11, mew=2, label="gradient, hardware alone at the grid's gains")
    ax.plot(f["cost"], f["objective"], "C3-", lw=1, label="front (gradient), training (o)")
    ax.plot(f["cost"], f["objective_held_out"], "C0--", lw=1, label="front, held-out (s)")
    if res.baseline.get("train"):
        ax.plot(res.baseline["cost"], res.baseline["train"]["objective"], "k*", ms=12,
                label="config's design (training)")
    # each weight its own colour (a legend, not labels: the points of neighbouring weights
    # can sit on top of each other)
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(f)))
    marks = []
    for (_, r), col in zip(f.iterrows(), colours):
        marks.append(ax.plot(r["cost"], r["objective"], "o", color=col, mec="k", mew=0.5,
                             ms=7)[0])
        ax.plot(r["cost"], r["objective_held_out"], "s", color=col, mec="k", mew=0.5, ms=6)
    _front_scale(ax, f, g)
    ax.set_xlabel("hardware cost (design.cost)")
    ax.set_ylabel("mission objective (normalised)")
    ax.set_title("Front: cost against performance", fontsize=10)
    ax.grid(True, alpha=0.3)
    first = ax.legend(fontsize=7, loc="upper left")
    ax.legend(marks, [f"w={w:g}" for w in f["weight"]], fontsize=7, title="cost weight",
              title_fontsize=7, loc="upper right", ncol=2 if len(f) > 4 else 1)
    ax.add_artist(first)


def _front_scale(ax, f, g) -> None:
    """A log objective axis when the objectives span more than 30x; the grid's designs more
    than 3 decades above the front cut off (and counted), so that the front stays readable."""
    ys = np.concatenate([f["objective"].to_numpy(float), g["objective"].to_numpy(float)
                         if g is not None else []])
    ys = ys[np.isfinite(ys) & (ys > 0)]
    if len(ys) and ys.max() > 30 * ys.min():
        ax.set_yscale("log")  # the grid's poor designs sit decades above the front
        near = np.concatenate([f[c].to_numpy(float) for c in ("objective", "objective_held_out")])
        near = near[np.isfinite(near) & (near > 0)]
        if len(near) and ys.max() > 1e3 * near.max():  # keep the front readable: 3 decades above it
            ax.set_ylim(0.5 * ys.min(), 1e3 * near.max())
            ax.text(0.99, 0.01, f"{int(np.sum(ys > 1e3 * near.max()))} grid designs above the axis",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.4")


def _cost_panel(ax, res) -> None:
    """The front's cost terms (design.cost), stacked, per cost weight."""
    f = res.front
    x = np.arange(len(f))
    bottom = np.zeros(len(f))
    for i, name in enumerate(res.cost_names):
        v = f[f"cost.{name}"].to_numpy(float)
        ax.bar(x, v, bottom=bottom, label=name, color=f"C{i}")
        bottom += v
    ax.set_xticks(x, [f"{w:g}" for w in f["weight"]])
    ax.set_xlabel("cost weight")
    ax.set_ylabel("cost term")
    ax.set_title("Cost terms along the front", fontsize=10)
    ax.legend(fontsize=7)


def _designs_panel(ax, spec, res) -> None:
    """Each designed key's place in its bounds, (value - lo) / (hi - lo), along the front; the
    grid's best (x) and, with fixed grid gains, the gradient at those gains (+)."""
    f = res.front
    fixed = res.fixed_gains_check
    for i, gs in enumerate(spec.params):
        lo, hi = gs.lo, gs.hi
        u = (f[gs.key].to_numpy(float) - lo) / (hi - lo)
        ax.plot(f["weight"], u, "o-", color=f"C{i}", label=f"{gs.key} [{lo:g}, {hi:g}]")
        if i < len(spec.hardware) and res.check:
            gv = [(c["grid_design"][gs.key] - lo) / (hi - lo) for c in res.check]
            ax.plot([c["weight"] for c in res.check], gv, "x", color=f"C{i}", ms=8)
            if fixed:
                fv = [(c["gradient_design"][gs.key] - lo) / (hi - lo) for c in res.check]
                ax.plot([c["weight"] for c in res.check], fv, "+", color=f"C{i}", ms=9)
    pos = np.asarray(f["weight"], float)
    pos = pos[pos > 0]
    if len(pos) and pos.max() > 30 * pos.min():  # log-spaced weights (0 on a linear stretch)
        ax.set_xscale("symlog", linthresh=pos.min())
    ax.set_xlabel("cost weight")
    ax.set_ylabel("(value - lo) / (hi - lo)")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title("Designs along the front (x: the grid's best" + (
        "; +: the gradient at the grid's gains)" if fixed else ")"), fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)


def _history_panel(ax, spec, res) -> None:
    """The best objective so far per iteration, every weight and restart (co-design solid; the
    hardware alone at the grid's gains dashed, restart 0), the grid's best per weight dotted."""
    h = res.history
    fixed = res.fixed_gains_check
    for (search, w, r), d in h.groupby(["search", "weight", "restart"]):
        co = search == "co_design"
        if not co and r:
            continue
        ax.plot(d["iteration"], d["objective"].cummin(), "-" if co else "--", lw=1,
                color=f"C{list(spec.cost_weights).index(w) % 10}", alpha=1.0 if r == 0 else 0.5,
                label=f"w={w:g}" if r == 0 and co else None)
    if fixed:
        ax.plot([], [], "k--", lw=1, label="hardware alone at the grid's gains (restart 0)")
    for c in res.check:
        ax.axhline(c["grid_objective"], ls=":", lw=1,
                   color=f"C{list(spec.cost_weights).index(c['weight']) % 10}")
    best = h["objective"].to_numpy(float)
    best = best[np.isfinite(best) & (best > 0)]
    if len(best) and best.max() > 30 * best.min():
        ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("best objective so far\n(optimiser's model; dotted: grid's best, exact)", fontsize=9)
    ax.set_title("Every weight and restart in one batched call per iteration", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)


def write_outputs(cfg, spec, res, out: Path, sources=(), title: str = "") -> dict:
    from mmauv_jax.output import io

    summary = summary_dict(spec, res)
    summary.update({"config": cfg.to_toml_dict(), "versions": io.versions()})
    meta = {"config": cfg.to_toml_dict(), **io.versions()}
    io.write_parquet(res.front, out / "designs.parquet", meta)
    io.write_parquet(res.history, out / "history.parquet", meta)
    if res.grid is not None:
        io.write_parquet(res.grid, out / "grid.parquet", meta)
    head = (f"# written by `mmauv design` from {' '.join(sources)}: the chosen design (cost weight "
            f"{res.front.loc[res.chosen, 'weight']:g}).\n# Only the designed keys: use it after "
            "any config, e.g. mmauv simulate CONFIG.toml best.toml\n")
    io.atomic_write_bytes(out / "best.toml", (head + io.dumps_toml(_toml(spec, res.front.loc[res.chosen]))).encode())
    (out / "front").mkdir(exist_ok=True)
    for i, r in res.front.iterrows():
        io.atomic_write_bytes(out / "front" / f"weight-{i}.toml",
                              (f"# cost weight {r['weight']:g}\n" + io.dumps_toml(_toml(spec, r))).encode())
    io.write_json(summary, out / "summary.json")
    write_figure(spec, res, out / "design.png", title)
    return summary
