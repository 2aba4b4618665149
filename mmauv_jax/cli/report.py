"""`mmauv report`: run the study configs of ./sweeps and write figures and report.md."""
from __future__ import annotations


def cmd_report(args) -> int:
    from mmauv_jax.studies.report import run_report
    from mmauv_jax.xla.host_devices import request_cpu_devices

    request_cpu_devices()  # each study's sweep is sharded over one device per core
    results = run_report(args.sweeps, args.analysis, args.out, args.only, args.quick, args.reuse)
    return 1 if any(r["error"] for r in results) else 0
