"""Co-design studies: `mmauv design` on the study's own config ([design] table), with the front,
the brute-force grid check and what the chosen design buys against the config's (thesis) hardware."""
import sys
from pathlib import Path

from mmauv_jax.config.loading import load_config


def _cfg(path, study, quick):
    return load_config(str(path), list(study.get("quick", [])) if quick else [])


def validate_study(study, source):
    """The [design] table checked before any compute (ConfigError naming the key)."""
    from mmauv_jax.design.spec import parse_design

    here = Path(__file__).resolve().parent.parent / "sweeps" / source
    if here.is_file():
        parse_design(_cfg(here, study, False))
        parse_design(_cfg(here, study, True))


def analyse(ctx):
    from mmauv_jax.design.front import run_design
    from mmauv_jax.design.outputs import write_outputs
    from mmauv_jax.design.spec import parse_design

    cfg = _cfg(ctx.path, ctx.study, ctx.quick)
    spec = parse_design(cfg)
    for line in spec.warnings:  # a [design] key with no effect
        print(f"report: warning: {Path(ctx.path).name}: {line}", file=sys.stderr)
    res = run_design(cfg, spec)
    s = write_outputs(cfg, spec, res, Path(ctx.out_dir), [Path(ctx.path).name],
                      title=ctx.study["title"])
    f = res.front
    keys = list(spec.keys)
    short = [k.split(".", 1)[1] for k in keys]
    front_rows = [[r["weight"]] + [r[k] for k in keys] + [r["cost"], r["objective"], r["objective_held_out"],
                                                         bool(r.get("feasible_held_out", r["feasible"]))]
                  for _, r in f.iterrows()]
    tables = [("Front (exact model; objective: training mission objective, normalised)",
               ["weight"] + short + ["cost", "objective", "objective held-out", "all constraints held-out"],
               front_rows)]
    fixed = res.fixed_gains_check
    if res.check:
        head = ["weight", "grid's best", "gradient" + (" (hardware alone, grid's gains)" if fixed else ""),
                "gap [%]", "within 2 %", "grid runs", "gradient runs", "fewer runs"]
        if fixed:
            head += ["co-design (gains tuned too)", "co-design gap [%]"]
        tables.append(("Brute-force check: the grid's best against the gradient's design at each weight "
                       "(design objective, exact, training runs)", head,
                       [[c["weight"], c["grid_objective"], c["gradient_objective"], c["gap_pct"],
                         c["within_2pct"], c["grid_runs"], c["gradient_runs"], f"{c['runs_ratio']:.1f}x"]
                        + ([c["co_design_objective"], c["co_design_gap_pct"]] if fixed else [])
                        for c in res.check]))
    b = res.baseline
    row = f.loc[res.chosen]
    sent = [f"{len(f)} cost weights x {spec.restarts} restarts optimised in one batched value-and-grad "
            f"per iteration ({spec.iterations} iterations, {res.runs['gradient']} simulated runs in all, "
            f"{res.wall['gradient']:.0f} s with the first compile)."]
    if res.check:
        gaps = [c["gap_pct"] for c in res.check]
        n_ok = sum(c["within_2pct"] for c in res.check)
        if not spec.gains:
            same = "the gradient and the grid search the same sizes"
        elif fixed:
            same = ("the grid keeps the gains at their start, and so does the compared gradient run, which "
                    "moves the hardware alone with the same objective and weights")
        else:
            same = "each grid design has its own gains, tuned by the same step rule; compared with the co-design"
        worse = [c for c in res.check if not c["within_2pct"]]
        better = [c for c in res.check if c["gap_pct"] < -2.0]
        sent.append(f"Grid check: the gradient's design is within 2 % of the grid's best (or below it) at "
                    f"{n_ok} of {len(res.check)} weights (gaps {', '.join(f'{g:+.2f}' for g in gaps)} %; "
                    f"{same}) with {res.check[0]['gradient_runs']} simulated runs per weight against the "
                    f"grid's {res.check[0]['grid_runs']} ({res.check[0]['runs_ratio']:.1f}x fewer); "
                    f"{int(res.grid['feasible'].sum())} of {len(res.grid)} grid designs meet every hard "
                    "constraint on the training runs."
                    + (f" At {len(better)} weights the gradient is more than 2 % below the grid's best: the "
                       "grid is coarse (its points miss the optimum between them)." if better else "")
                    + (f" At {len(worse)} weights the gradient is more than 2 % above the grid's best: the "
                       "check fails there." if worse else ""))
        if fixed:
            co = [c["co_design_gap_pct"] for c in res.check]
            sent.append("Tuning the gains with the sizes (the front) buys "
                        f"{', '.join(f'{g:+.1f}' for g in co)} % against the grid's best at its fixed gains.")
        drop = res.history.groupby("iteration")["dropped_runs"].sum()
        if len(drop) and int(drop.iloc[0]) == spec.restarts * len(spec.cost_weights) * (
                len(spec.train) + len(spec.failsafe_train)):
            sent.append("Every run's gradient was dropped (diverged in the optimiser's model or not "
                        "finite): only the hardware cost moved the design, so the front is not a result.")
    feas = f["feasible_held_out"] if "feasible_held_out" in f else f["feasible"]
    sent.append(f"{int(feas.sum())} of {len(f)} front points respect every hard constraint on the held-out runs "
                f"(no divergence, actuator limits, failsafe; {int(f['feasible'].sum())} on the training runs); "
                "the chosen design is picked among them"
                + (" (none does: best.toml is the lowest training objective, and violates a constraint)."
                   if not bool(feas.sum()) else "."))
    if b.get("train"):
        ho = "holdout" if "holdout" in b else "train"
        sent.append(
            f"Against the config's hardware ({', '.join(f'{k}={v:.3g}' for k, v in zip(short, b['design'].values()))}; "
            f"cost {b['cost']:.3g}, held-out objective {b[ho]['objective']:.3g}, constraints "
            f"{'held' if b[ho]['feasible'] else 'violated'}), the chosen design (weight {row['weight']:g}: "
            f"{', '.join(f'{k}={row[kk]:.3g}' for k, kk in zip(short, keys))}) costs {row['cost']:.3g} "
            f"({100 * (row['cost'] - b['cost']) / b['cost']:+.0f} %) for a held-out objective of "
            f"{row['objective_held_out']:.3g} ({100 * (row['objective_held_out'] - b[ho]['objective']) / b[ho]['objective']:+.0f} %).")
    return dict(figures=[(Path(ctx.out_dir) / "design.png",
                          "Front of cost against the mission objective, cost terms and sizes along it, "
                          "the grid's best marked (x)")],
                tables=tables, sentences=sent, summary=s)
