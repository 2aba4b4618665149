"""The `mmauv` command: simulate, sweep, tune, design, fit, report, and helpers (import, keys, merge).

Every command takes an optional TOML config and `--set key=value` overrides; the config is
validated before any compute, and a bad one exits with code 2 and a message naming the key.
"""
from __future__ import annotations

import argparse
import os
import sys

from mmauv_jax.config.loading import ConfigError

EPILOG = """start here:
  mmauv sweep sweeps/baseline_speed.toml --out runs/baseline_speed   (the main job, README.md)
  mmauv simulate --set control.u_ref=2 --out runs/one                 (one run of the baseline)
  mmauv keys                                                          (every config key)
  mmauv COMMAND --help                                                (a command's options)
Config format, worked examples and every metric: docs/guide.md in the repository."""


def _add_config_args(p: argparse.ArgumentParser, config_required: bool = False,
                     plan: str = "") -> None:
    merged = "; several files are merged in order, a later file's values replacing earlier ones"
    if config_required:
        p.add_argument("config", nargs="+", help="TOML config file(s)" + merged)
    else:
        p.add_argument("config", nargs="*", default=[],
                       help="TOML config file(s) (default: the Table 4 baseline manoeuvre)" + merged)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set control.u_ref=2 (repeatable)")
    p.add_argument("--check", action="store_true",
                   help=f"validate the config{plan} and exit: no compute, nothing written")
    _add_strict(p)


def _add_strict(p: argparse.ArgumentParser) -> None:
    p.add_argument("--strict", action="store_true",
                   help="a key set that has no effect in this configuration is an error (exit 2), "
                        "not a warning")


def _add_force(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--force", action="store_true",
                   help=f"write into an --out folder that is not empty, replacing {what} "
                        "(without it an existing folder is refused)")


def _lazy(module: str, func: str):
    def run(args):
        import importlib

        return getattr(importlib.import_module(f"mmauv_jax.{module}"), func)(args)

    return run


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="mmauv", description=__doc__.splitlines()[0], epilog=EPILOG,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", help="one run: trace.parquet, summary.json, simulate.png",
                       description="One run (default: the Table 4 baseline manoeuvre, 600 s): writes "
                                   "trace.parquet, summary.json and simulate.png to --out. Example: "
                                   "mmauv simulate --set control.u_ref=2 --set scenario.t_end=120")
    _add_config_args(p)
    p.add_argument("--out", default="out/simulate", help="output folder (default out/simulate)")
    _add_force(p, "trace.parquet, summary.json and simulate.png")
    p.set_defaults(func=_lazy("cli.simulate", "cmd_simulate"))

    p = sub.add_parser("sweep", help="a parameter sweep from the config's [sweep] table",
                       description="Every run of the config's [sweep.axes] in compiled batches: "
                                   "summary.parquet (one row per run), traces.parquet, config.toml "
                                   "and the figures of [output] in --out. Example: mmauv sweep "
                                   "sweeps/baseline_speed.toml --out runs/baseline_speed")
    _add_config_args(p, config_required=True, plan=" and the sweep plan (runs, variants)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="runs per compiled chunk (default: [sweep] chunk, else 1024)")
    p.add_argument("--resume", action="store_true", help="finish an interrupted sweep in --out")
    _add_force(p, "the sweep's files (chunks/, summary and traces, config.toml, sweep.json, figures)")
    p.add_argument("--devices", type=int, default=None, metavar="K",
                   help="shard runs over K local devices (default: all, one per CPU core)")
    p.add_argument("--yes", action="store_true", help="allow sweeps over 10 million runs")
    p.add_argument("--no-figure", action="store_true", help="skip the sweep figures")
    p.set_defaults(func=_lazy("cli.sweep", "cmd_sweep"))

    p = sub.add_parser("merge", help="combine the chunk files of a multi-host sweep",
                       description="Assemble summary.parquet, traces.parquet and the figures of a "
                                   "sweep from its chunk files (a multi-host sweep without a shared "
                                   "file system: docs/guide.md, 'A multi-host run').")
    p.add_argument("out", help="the sweep's --out folder, with every host's chunk files in out/chunks")
    p.add_argument("--force", action="store_true",
                   help="assemble again over a summary.parquet / traces.parquet already there")
    p.set_defaults(func=_lazy("cli.sweep", "cmd_merge"))

    p = sub.add_parser("tune", help="tune controller gains with jax.grad (or random search)",
                       description="Tune the gains of the config's [tune] table: history.parquet, "
                                   "tuned.toml (only the tuned gains: add it after any config), "
                                   "summary.json and tune.png in --out. Example: mmauv tune "
                                   "tests/data/tune_tiny.toml --out runs/tune")
    _add_config_args(p, config_required=True, plan=" and the [tune] table")
    p.add_argument("--out", required=True, help="output folder")
    _add_force(p, "history.parquet, tuned.toml, summary.json and tune.png")
    p.add_argument("--method", choices=("grad", "random"), default="grad",
                   help="grad: Adam on the gradient through the full horizon (default); random: "
                        "random search over the same gain bounds at the same budget (a baseline)")
    p.set_defaults(func=_lazy("cli.tune", "cmd_tune"))

    p = sub.add_parser("design", help="choose hardware sizes and gains together by gradient",
                       description="Optimise the hardware keys and gains of the config's [design] "
                                   "table for every cost weight at once (a cost-performance front), "
                                   "check it against a brute-force grid: designs.parquet, best.toml, "
                                   "design.png and summary.json in --out. Example: mmauv design "
                                   "sweeps/design_thesis.toml --out runs/design")
    _add_config_args(p, config_required=True, plan=" and the [design] table")
    p.add_argument("--out", required=True, help="output folder (refused if it exists and is not "
                                                "empty, unless --force)")
    p.add_argument("--force", action="store_true",
                   help="replace the files `mmauv design` writes in an existing --out")
    p.set_defaults(func=_lazy("cli.design", "cmd_design"))

    p = sub.add_parser("fit", help="identify vehicle parameters from replay logs by gradient",
                       description="Fit the parameters of the config's [fit] table to replay logs "
                                   "(every log one run of one batched replay; docs/fit.md): "
                                   "fitted.toml (only the fitted keys: add it after any config), "
                                   "history.parquet, summary.json and fit.png in --out.")
    _add_config_args(p, config_required=True, plan=", the [fit] table and the logs")
    p.add_argument("--out", required=True, help="output folder (refused if it exists and is not "
                                                "empty, unless --force)")
    p.add_argument("--force", action="store_true", help="write into an existing, non-empty --out")
    p.set_defaults(func=_lazy("cli.fit", "cmd_fit"))

    p = sub.add_parser("report", help="run the study configs and write figures and report.md",
                       description="Run the thesis studies (every sweeps/*.toml with a [study] "
                                   "table) and write their figures, tables and report.md, which "
                                   "compares each claim of the thesis with our value.")
    p.add_argument("--out", default="report", help="output folder (default ./report)")
    _add_force(p, "report.md and the folders of the studies it runs")
    p.add_argument("--only", nargs="+", default=None, metavar="NAME",
                   help="studies to run: config names in --sweeps without .toml, e.g. i6_stability")
    p.add_argument("--quick", action="store_true", help="reduced grids and horizons (for tests)")
    _add_strict(p)
    p.add_argument("--reuse", action="store_true",
                   help="keep each study's finished sweep in --out (summary.parquet) and redo only "
                        "its figures, tables and analysis; a study whose config changed needs its "
                        "folder removed first")
    p.add_argument("--sweeps", default="sweeps",
                   help="folder of study configs (default ./sweeps: run from the repository root, "
                        "or point it at the repository's sweeps/)")
    p.add_argument("--analysis", default="analysis",
                   help="folder of study analysis code (default ./analysis)")
    p.set_defaults(func=_lazy("cli.report", "cmd_report"))

    p = sub.add_parser("import", help="convert vehicle logs into replay files (Seaglider .eng/.log)",
                       description="Convert a vehicle's logs into a replay file (docs/replay.md).")
    kinds = p.add_subparsers(dest="kind", required=True)
    q = kinds.add_parser("seaglider", help="a Seaglider dive: DIVE.eng and DIVE.log",
                         description="A Seaglider dive (.eng and .log) into a replay file in SI units, "
                                     "the log's parameters as metadata. Example: mmauv import seaglider "
                                     "p1950041.eng p1950041.log --out dive41.parquet")
    q.add_argument("eng", help="the dive's .eng file")
    q.add_argument("log", help="the dive's .log file")
    q.add_argument("--out", required=True, help="the replay file to write (.parquet or .csv)")
    q.set_defaults(func=_lazy("output.seaglider", "cmd_import"))

    p = sub.add_parser("keys", help="list every config key with its default, unit and range")
    p.add_argument("--section", default=None, metavar="NAME",
                   help="only the keys of one table, e.g. vehicle, control, scenario")
    p.add_argument("--preset", default=None, metavar="NAME",
                   help="print a vehicle preset's table of keys as TOML to copy into a config "
                        "(vehicle.preset: lovdal2021, remus100, remus100_physical)")
    p.set_defaults(func=_lazy("cli.keys", "cmd_keys"))
    return ap


def enable_compilation_cache() -> str | None:
    """Persist compiled programs across `mmauv` runs (JAX's compilation cache).

    Compiling the batched simulate takes seconds per variant (benchmarks/RESULTS.md); a sweep,
    study or tuning run with the same options would compile the same program again; with the
    cache, a repeated configuration loads it instead. The cache is keyed by the program, the XLA
    flags and the jax version, so a stale entry is never used. Location: $MMAUV_CACHE_DIR, default
    ~/.cache/mmauv_jax/xla; MMAUV_CACHE_DIR=off disables it. An explicit
    JAX_COMPILATION_CACHE_DIR is left as the user set it.
    """
    import jax

    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    where = os.environ.get("MMAUV_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache",
                                                           "mmauv_jax", "xla"))
    if where.lower() in ("off", "0", "none", ""):
        return None
    jax.config.update("jax_compilation_cache_dir", where)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return where


def main(argv=None) -> int:
    from mmauv_jax.xla.setup import configure_jax

    # first, before jax starts its backend: the XLA:CPU options and float64; each command then
    # asks for its CPU devices (sweep, report: one per core; tune: tune.devices)
    configure_jax(x64=True, xla_flags=True)
    ap = build_parser()
    args = ap.parse_args(argv)
    enable_compilation_cache()
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"mmauv {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `mmauv keys | head`: the reader left, nothing to report
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"mmauv {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
