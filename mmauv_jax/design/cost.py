"""The hardware cost model of `[design.cost]` (DESIGN.md, "Design: hardware and gains together").

Each term is one of `spec.COST_FORMS`, in the units its coefficient gives it (e.g. kg):

* ``power``     c prod_k |x_k|^p_k   (e.g. moving mass m_p; motor mass ~ force x speed, a power)
* ``quadratic`` c sum_k ((x_k - x0_k) / s_k)^2   (a known optimum, a preferred size)
* ``energy``    c P_mean, P_mean the mission runs' mean actuator power: (dive-plane drag energy
                + MMA work) / t_end, W (the terms of tune.objective.step_terms), so c in cost per W

The first two depend on the sizes only (analytic, differentiated with the simulated objective);
`energy` depends on the runs and is added per run (design.objective).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mmauv_jax.design.spec import DesignSpec


def term_values(spec: DesignSpec, values, xp=np):
    """The analytic cost terms (hardware only, `energy` terms 0) at design values `values`
    (D,) in the order of `spec.keys`; returns an array (n_terms,) (`xp` numpy or jax.numpy)."""
    index = {k: i for i, k in enumerate(spec.keys)}

    def x(k):
        return values[index[k]] if k in index else spec.constants[k]

    out = []
    for t in spec.cost:
        if t.form == "power":
            v = t.coef
            for k, p in zip(t.keys, t.values):
                v = v * xp.abs(x(k)) ** p
        elif t.form == "quadratic":
            v = t.coef * sum(((x(k) - c) / s) ** 2 for k, c, s in zip(t.keys, t.values, t.scales))
        else:  # energy: priced per run from the mission terms
            v = 0.0 * values[0]
        out.append(v)
    return xp.stack(out) if out else xp.zeros((0,))


def hardware_cost(spec: DesignSpec, values, xp=np):
    """Sum of the analytic cost terms at `values` (D,)."""
    tv = term_values(spec, values, xp)
    return xp.sum(tv) if len(spec.cost) else 0.0 * values[0]


def energy_coef(spec: DesignSpec) -> float:
    """Sum of the coefficients of the `energy` terms (cost per W of mean actuator power)."""
    return float(sum(t.coef for t in spec.cost if t.form == "energy"))


def term_names(spec: DesignSpec) -> Sequence[str]:
    return [t.name for t in spec.cost]
