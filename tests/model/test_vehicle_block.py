"""The structured inverse of the 6x6 vehicle block of M (eq 2.34) against a dense inverse."""
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.params import default_params
from mmauv_jax.model import mass


def test_vehicle_block_inverse_equals_dense_inverse():
    vp = default_params().vehicle
    r_bg = jnp.asarray([0.03, -0.02, 0.05])  # off-axis CG: every block of K is full
    inertia = mass.box_inertia(vp.m_v, vp.length, vp.width, vp.height)
    added1 = (vp.X_udot, vp.Y_vdot, vp.Z_wdot)
    added2 = (vp.K_pdot, vp.M_qdot, vp.N_rdot)
    k = np.asarray(mass.vehicle_block(vp.m_v, r_bg, added1, added2, inertia))
    q11, q12, q21, q22 = mass.vehicle_block_inverse(vp.m_v, tuple(r_bg), added1, added2, inertia)
    blocks = np.block([[np.array(q11, float), np.array(q12, float)],
                       [np.array(q21, float), np.array(q22, float)]])
    np.testing.assert_allclose(blocks, np.linalg.inv(k), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(blocks @ k, np.eye(6), atol=1e-12)
