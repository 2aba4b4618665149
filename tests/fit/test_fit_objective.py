"""The fit's loss: the reverse-mode gradient through `sim.checkpointed` (the grid residuals as a
per-step integrand) equals the forward-mode one through the sampled channels, and both equal
central differences; the sums equal the residuals of the sampled channels; the heading wraps."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.loading import load_config
from mmauv_jax.fit.objective import FitProblem, loss_sums, residuals, sampled_channels
from mmauv_jax.tune.spec import GainSpec

CFG = ["vehicle.preset=remus100", "scenario.reference=step_input", "scenario.dt=0.05",
       "scenario.t_end=10", "scenario.output_every_s=0.5", "scenario.integrator=semi_implicit_euler"]


def test_reverse_equals_forward_and_central_differences():
    cfg = load_config(None, CFG)
    p, o = cfg.params(), cfg.options()
    sim, _ = sampled_channels(p, o, 10, 20, 5)
    rng = np.random.default_rng(0)
    tgt = np.asarray(sim) + rng.normal(0.0, 0.3, np.shape(sim))
    msk = (rng.uniform(size=tgt.shape) > 0.2).astype(float)
    r = np.asarray(residuals(sim, tgt))
    sums, _ = loss_sums(p, o, 10, jnp.asarray(tgt), jnp.asarray(msk))
    np.testing.assert_allclose(np.asarray(sums), (msk * r * r).sum(1), rtol=1e-12)
    g = GainSpec("vehicle.zeta_pitch", 0.6, 0.1, 3.0, "log", 0.8)
    y = np.array([[g.to_unbounded(0.6)]])
    pb = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[None], p)
    w = np.array([1.0, 2.0, 100.0, 1.0, 0.5])
    out = {m: FitProblem(o, [g], 10, 20, 5, m).value_and_grad(y, pb, tgt[None], msk[None], w)
           for m in ("reverse", "forward")}
    np.testing.assert_allclose(out["reverse"][0], out["forward"][0], rtol=1e-12)
    np.testing.assert_allclose(out["reverse"][3], out["forward"][3], rtol=1e-9)
    prob = FitProblem(o, [g], 10, 20, 5, "forward")
    h = 1e-5
    jp = prob.evaluate(np.array([[g.to_gain(y[0, 0] + h)]]), pb, tgt[None], msk[None], w)[0]
    jm = prob.evaluate(np.array([[g.to_gain(y[0, 0] - h)]]), pb, tgt[None], msk[None], w)[0]
    np.testing.assert_allclose(out["reverse"][3][0, 0], (jp - jm)[0] / (2 * h), rtol=1e-5)
    assert abs(out["reverse"][3][0, 0]) > 1.0  # the parameter matters


def test_heading_residual_wraps():
    sim = np.zeros((5, 3))
    tgt = np.zeros((5, 3))
    sim[4] = [359.0, 10.0, -170.0]
    tgt[4] = [1.0, 350.0, 170.0]
    np.testing.assert_allclose(np.asarray(residuals(sim, tgt))[4], [-2.0, 20.0, 20.0])
