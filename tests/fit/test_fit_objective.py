"""The fit's loss: the reverse-mode gradient through `sim.checkpointed` (the grid residuals as a
per-step integrand) equals the forward-mode one through the sampled channels, and both equal
central differences; the sums equal the residuals of the sampled channels; the heading wraps."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.loading import load_config
from mmauv_jax.fit.objective import FitProblem, residuals
from mmauv_jax.tune.spec import GainSpec

CFG = ["vehicle.preset=remus100", "scenario.reference=step_input", "scenario.dt=0.05",
       "scenario.t_end=10", "scenario.output_every_s=0.5", "scenario.integrator=semi_implicit_euler"]


def test_reverse_equals_forward_and_central_differences():
    """Two compiled programs: reverse mode through `loss_sums` (the residuals as an integrand of
    the checkpointed rollout) and forward mode through `sampled_channels` (which also evaluates)."""
    cfg = load_config(None, CFG)
    p, o = cfg.params(), cfg.options()
    g = GainSpec("vehicle.zeta_pitch", 0.6, 0.1, 3.0, "log", 0.8)
    pb = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[None], p)
    w = np.array([1.0, 2.0, 100.0, 1.0, 0.5])
    fwd, rev = FitProblem(o, [g], 10, 20, 5, "forward"), FitProblem(o, [g], 10, 20, 5, "reverse")
    sim = fwd.evaluate(np.array([[0.8]]), pb, np.zeros((1, 5, 20)), np.ones((1, 5, 20)), w)[3]
    rng = np.random.default_rng(0)
    tgt = sim + rng.normal(0.0, 0.3, sim.shape)  # a log made from another parameter value
    msk = (rng.uniform(size=tgt.shape) > 0.2).astype(float)
    y = np.array([[g.to_unbounded(0.6)]])
    out = {"reverse": rev.value_and_grad(y, pb, tgt, msk, w),
           "forward": fwd.value_and_grad(y, pb, tgt, msk, w)}
    # the integrand's sums at the grid steps equal the sampled channels' residual sums
    np.testing.assert_allclose(out["reverse"][1], out["forward"][1], rtol=1e-12)
    np.testing.assert_allclose(out["reverse"][0], out["forward"][0], rtol=1e-12)
    np.testing.assert_allclose(out["reverse"][3], out["forward"][3], rtol=1e-9)
    h = 1e-5
    jp = fwd.evaluate(np.array([[g.to_gain(y[0, 0] + h)]]), pb, tgt, msk, w)[0]
    jm = fwd.evaluate(np.array([[g.to_gain(y[0, 0] - h)]]), pb, tgt, msk, w)[0]
    np.testing.assert_allclose(out["reverse"][3][0, 0], (jp - jm)[0] / (2 * h), rtol=1e-5)
    assert abs(out["reverse"][3][0, 0]) > 1.0  # the parameter matters
    # the Jacobian of the channels (Gauss-Newton, uncertainty) by the same forward program
    jac = fwd.jacobian(np.array([[g.to_gain(y[0, 0])]]), pb)
    sp = fwd.evaluate(np.array([[g.to_gain(y[0, 0] + h)]]), pb, tgt, msk, w)[3]
    sm = fwd.evaluate(np.array([[g.to_gain(y[0, 0] - h)]]), pb, tgt, msk, w)[3]
    dx = g.to_gain(y[0, 0] + h) - g.to_gain(y[0, 0] - h)
    np.testing.assert_allclose(jac[0, ..., 0], (sp - sm)[0] / dx, rtol=1e-4, atol=1e-8)


def test_heading_residual_wraps():
    sim = np.zeros((5, 3))
    tgt = np.zeros((5, 3))
    sim[4] = [359.0, 10.0, -170.0]
    tgt[4] = [1.0, 350.0, 170.0]
    np.testing.assert_allclose(np.asarray(residuals(sim, tgt))[4], [-2.0, 20.0, 20.0])
