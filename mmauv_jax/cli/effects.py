"""Warnings for the keys a command's config sets that have no effect (config/effects.py)."""
from __future__ import annotations

import sys


def warn_idle_keys(command: str, cfg, args, plan=None, options=None) -> None:
    """One 'mmauv COMMAND: warning: KEY = VALUE has no effect: WHY' line per idle key on stderr;
    with --strict a ConfigError (exit 2). `plan`: a sweep plan (its variants and axes);
    `options`: the Options the command runs instead of the config's (tuning: every model any
    scenario switches on)."""
    from mmauv_jax.config import effects

    if plan is None:
        keys, shown = cfg.explicit, cfg.values
        cases = [(options or cfg.options(), cfg.values)]
    else:
        swept = {a.base for a in plan.axes}
        keys, cases = effects.plan_keys(plan), effects.plan_cases(plan)
        shown = {k: v for k, v in cfg.values.items() if k not in swept}
    effects.check(keys, cases, shown, getattr(args, "strict", False),
                  lambda line: print(f"mmauv {command}: warning: {line}", file=sys.stderr))
