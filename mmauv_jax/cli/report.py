"""`mmauv report`: run the study configs of ./sweeps and write figures and report.md."""
from __future__ import annotations

from pathlib import Path


def check_folders(sweeps: str, analysis: str) -> None:
    """ConfigError saying where it looked and how to point it when there are no study configs
    (`mmauv report` run outside the repository: sweeps/ and analysis/ are not installed)."""
    from mmauv_jax.config.loading import ConfigError
    from mmauv_jax.studies.report import discover

    where = Path(sweeps).resolve()
    if not where.is_dir() or not discover(where):
        what = "does not exist" if not where.is_dir() else "holds no study config (a TOML with a [study] table)"
        raise ConfigError(
            f"looked for study configs in {where}, which {what}; the studies ship with the "
            "repository (sweeps/ and analysis/), not with the installed package: run `mmauv report` "
            "from the repository root, or point it there with --sweeps REPO/sweeps --analysis "
            "REPO/analysis")


def cmd_report(args) -> int:
    from mmauv_jax.cli.outdir import prepare_out_dir
    from mmauv_jax.studies.report import discover, run_report
    from mmauv_jax.xla.host_devices import request_cpu_devices

    check_folders(args.sweeps, args.analysis)
    studies = discover(Path(args.sweeps))
    runs = [n for n in args.only if n in studies] if args.only else list(studies)  # run_report checks --only
    prepare_out_dir(args.out, getattr(args, "force", False), resume=args.reuse, command="report",
                    owned=("report.md", "report.md.tmp", *runs), resume_flag="--reuse")
    request_cpu_devices()  # each study's sweep is sharded over one device per core
    results = run_report(args.sweeps, args.analysis, args.out, args.only, args.quick, args.reuse,
                         strict=getattr(args, "strict", False))
    failed = [r["name"] for r in results if r["error"]]
    print(f"report: wrote {len(results)} stud{'y' if len(results) == 1 else 'ies'} to "
          f"{Path(args.out) / 'report.md'}" + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0
