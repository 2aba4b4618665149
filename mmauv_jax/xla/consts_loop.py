"""Per-run constants of a batch as ONE loop over the runs of scalar code, instead of a vmap.

`dependent_outputs` finds which outputs of a per-run function depend on the leaves that vary
between runs; `consts_by_run` evaluates that function's jaxpr in a `lax.scan` over the runs, the
varying outputs stacked (B,), the others left scalars for the whole batch.
`rollout.simulate_batch` uses both for `prepare` (plant and controller constants).
"""
from __future__ import annotations

import jax
import jax.extend.core as jax_core
import jax.numpy as jnp


def dependent_outputs(fn, example, varying):
    """(fn's closed jaxpr at `example`, fn's output tree, per output leaf whether it depends on
    a leaf of `example` marked in `varying` (flat, in leaf order)): a dataflow pass over the
    jaxpr (conservative: an equation's outputs depend on all its inputs)."""
    closed, out_shape = jax.make_jaxpr(fn, return_shape=True)(example)
    dep = {v: bool(b) for v, b in zip(closed.jaxpr.invars, varying)}
    for eqn in closed.jaxpr.eqns:
        d = any(dep.get(v, False) for v in eqn.invars if not isinstance(v, jax_core.Literal))
        for v in eqn.outvars:
            dep[v] = d
    return closed, jax.tree_util.tree_structure(out_shape), [
        not isinstance(v, jax_core.Literal) and dep.get(v, False) for v in closed.jaxpr.outvars]


def consts_by_run(closed, c_dep, leaves, varying) -> list:
    """The output leaves of `closed` (a jaxpr of flat inputs (run index, *leaves), e.g. from
    `dependent_outputs`) evaluated in a loop over the runs. The outputs that depend on a varying
    leaf (c_dep) are stacked per run, (B,); the others come out of the loop once, as scalars
    (its carry: equal in every run, the value of the last). `leaves` are the batch's inputs,
    (B, ...) where `varying`, else one value for all runs.

    Why a loop over runs of scalar code, not a vmap: vmapped, each of the ~140 constants was its
    own (B,)-wide kernel outside the time loop, each a separate LLVM module compiled one after
    the other; the loop is ONE kernel. The shared leaves enter the loop through a select on the
    run index, so that XLA does not hoist the shared constants out of it (loop-invariant code
    motion), back into one kernel each. Results equal the vmap's to rounding: XLA rounds a few
    constants of the scalar code differently (1 ulp, e.g. I_yy, theta_max_mma;
    tests/sim/test_batch_lanes.py).
    """
    prep_flat = jax_core.jaxpr_as_fun(closed)
    outvars = closed.jaxpr.outvars
    # literal outputs are known at trace time (c_dep is False for them); the others are shared
    shared_out = [not d and not isinstance(v, jax_core.Literal) for v, d in zip(outvars, c_dep)]
    rows_b = [x for x, v in zip(leaves, varying) if v]

    def one_run(shared, xs):
        i, rows = xs
        it = iter(rows)
        # always x; tests/compiler/test_batch_structure.py guards that XLA does not see through it
        args = [next(it) if v else jnp.where(i >= 0, x, jnp.zeros_like(x))
                for x, v in zip(leaves, varying)]
        outs = prep_flat(i, *args)
        return ([o for o, sh in zip(outs, shared_out) if sh],
                [o for o, d in zip(outs, c_dep) if d])

    init = [jnp.zeros(a.shape, a.dtype) for a, sh in zip(closed.out_avals, shared_out) if sh]
    shared, per_run = jax.lax.scan(
        one_run, init, (jnp.arange(rows_b[0].shape[0], dtype=jnp.int32), rows_b))
    shared, per_run = iter(shared), iter(per_run)
    return [next(per_run) if d else next(shared) if sh else v.val
            for v, d, sh in zip(outvars, c_dep, shared_out)]
