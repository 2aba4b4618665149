"""Op counts of compiled XLA HLO text (`jax.jit(f).lower(...).compile().as_text()`).

Used by benchmarks/throughput.py (ops per step in the table) and the compiler-structure tests
(tests/compiler/).
"""
from __future__ import annotations

import collections
import re

TRANSCENDENTAL = ("sine", "cosine", "tan", "atan2", "sqrt", "rsqrt", "cbrt", "exponential",
                  "exponential-minus-one", "log", "log-plus-one", "power", "tanh", "logistic",
                  "erf")
_OP = re.compile(r"=\s.*?\s([a-z][a-z0-9\-]*)\(")
_CALLS = re.compile(r"(?:calls|to_apply|body|condition|branch_computations)=(\{[^}]*\}|%?[\w.\-]+)")


def computations(text: str) -> dict:
    """Computation name -> its instruction lines."""
    comps, cur = {}, None
    for line in text.splitlines():
        m = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
        if m and not line.startswith(" "):
            cur = m.group(1)
            comps[cur] = []
        elif cur is not None and line.strip() == "}":
            cur = None
        elif cur is not None:
            comps[cur].append(line)
    return comps


def counts(comps: dict, name: str, seen=()) -> collections.Counter:
    """Op counts of computation `name` and of everything it calls (fusions, branches, loops)."""
    total = collections.Counter()
    for line in comps[name]:
        m = _OP.search(line)
        if m:
            total[m.group(1)] += 1
        for cm in _CALLS.finditer(line):
            for callee in cm.group(1).strip("{}").split(","):
                callee = callee.strip().lstrip("%")
                if callee in comps and callee not in seen:
                    total += counts(comps, callee, seen + (name,))
    return total


def module_counts(text: str) -> collections.Counter:
    """Op counts over every computation of the module (each instruction once)."""
    total = collections.Counter()
    for lines in computations(text).values():
        for line in lines:
            m = _OP.search(line)
            if m:
                total[m.group(1)] += 1
    return total


def _step_loop_body(comps: dict) -> str | None:
    """Name of the time-step loop's body: the innermost while body with the most multiplies."""
    bodies = {m.group(1) for lines in comps.values() for line in lines if " while(" in line
              for m in [re.search(r"body=%?([\w.\-]+)", line)] if m}
    inner = [b for b in bodies if not counts(comps, b)["while"]]
    return max(inner, key=lambda b: counts(comps, b)["multiply"], default=None)


def step_loop_counts(text: str) -> collections.Counter:
    """Op counts of the time-step loop: the innermost while body with the most multiplies."""
    comps = computations(text)
    body = _step_loop_body(comps)
    return collections.Counter() if body is None else counts(comps, body)


def transcendentals(c: collections.Counter) -> dict:
    return {k: c[k] for k in TRANSCENDENTAL if c[k]}


def step_loop_carry_copies(text: str) -> int:
    """Copies of loop-carried arrays per iteration of the time-step loop (`step_loop_counts`'s
    loop): XLA inserts one where an old value is still read after the new one is written."""
    comps = computations(text)
    lines = comps[_step_loop_body(comps)]
    param = next(re.match(r"\s*(%[\w.\-]+) = ", line).group(1) for line in lines if " parameter(0)" in line)
    carried = {m.group(1) for line in lines
               for m in [re.match(r"\s*(%[\w.\-]+) = .* get-tuple-element\((%[\w.\-]+)\)", line)]
               if m and m.group(2) == param}
    return sum(1 for line in lines
               for m in [re.search(r"\scopy\((%[\w.\-]+)\)", line)] if m and m.group(1) in carried)
