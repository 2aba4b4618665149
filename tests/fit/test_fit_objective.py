"""The fit's residuals: the heading wraps. (The reverse-mode gradient against the forward mode and
central differences is checked on the REMUS recovery's batch, test_fit_recovery.py: one compile.)"""
from __future__ import annotations

import numpy as np

from mmauv_jax.fit.objective import residuals


def test_heading_residual_wraps():
    sim = np.zeros((5, 3))
    tgt = np.zeros((5, 3))
    sim[4] = [359.0, 10.0, -170.0]
    tgt[4] = [1.0, 350.0, 170.0]
    np.testing.assert_allclose(np.asarray(residuals(sim, tgt))[4], [-2.0, 20.0, 20.0])
