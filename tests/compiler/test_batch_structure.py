"""Structure of the compiled batched simulate (`batch.BatchedSimulate`): its while loops and the
kernels outside them. A failure here is a compile-time or speed regression, not wrong physics.
"""
import re

import pytest

from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params, replace
from mmauv_jax.sim.batch import BatchedSimulate, stack_params, varying_flags, varying_leaves
from mmauv_jax.xla import hlo_ops

pytestmark = pytest.mark.compiler_structure

OPTS = default_options(t_end=4.0, output_every_s=0.5)
ENTRY_KERNEL_BOUND = 60


def changed(detail):
    return f"compile structure changed: {detail}. This is a speed regression, not wrong physics."


@pytest.fixture(scope="module")
def batch():
    p = default_params()
    return stack_params([replace(p, **{"control.u_ref": 1.0 + 0.1 * i, "vehicle.m_p": 1.0 + 0.2 * (i % 4)})
                         for i in range(11)])


def _loops_and_entry_fusions(text):
    """(per while loop of the module, how many loops its body holds; fusion kernels of the
    entry computation, i.e. outside every loop)."""
    comps = hlo_ops.computations(text)
    bodies = {m.group(1) for lines in comps.values() for line in lines
              for m in [re.search(r" while\(.*body=%?([\w.\-]+)", line)] if m}
    entry = re.search(r"^ENTRY %?([\w.\-]+) ", text, re.M).group(1)
    fusions = sum(" fusion(" in line for line in comps[entry])
    return sorted(hlo_ops.counts(comps, b)["while"] for b in bodies), fusions


@pytest.mark.parametrize("varying", [None, "sweep"])
def test_compiled_block_loops_and_kernels_outside_them(batch, varying):
    """An outer loop over samples holding the inner loop over steps, and one loop over the runs
    for their constants (xla.consts_loop.consts_by_run): nothing wraps simulate. Outside the loops at
    most ENTRY_KERNEL_BOUND kernels: each one outside a loop is its own LLVM module, so their
    count drives XLA's compile time."""
    flags = varying_flags(varying_leaves(batch)) if varying else None
    text = BatchedSimulate(OPTS, 1, chunk=4, varying=flags).compile(batch).as_text()
    loops, fusions = _loops_and_entry_fusions(text)
    # step loop, loop over runs; sample loop (holds the step loop)
    assert loops == [0, 0, 1], changed(
        f"while loops holding {loops} loops each, expected [0, 0, 1] (step loop, loop over the runs' "
        "constants, sample loop around the step loop)")
    assert fusions <= ENTRY_KERNEL_BOUND, changed(
        f"{fusions} kernels outside the loops (bound {ENTRY_KERNEL_BOUND}): the per-run constants "
        "left their loop over the runs")
