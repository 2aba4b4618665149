"""vehicle.munk_moment = false removes exactly the Munk moments -nu1 x (A11 nu1) from eq 2.42."""
import jax.numpy as jnp
import numpy as np

from mmauv_jax import load_config
from mmauv_jax.model import dynamics as dyn


def test_munk_switch_removes_only_the_added_mass_moment():
    params = load_config(None, ["vehicle.X_udot=10.0"]).params()
    on, off = dyn.plant_constants(params), dyn.plant_constants(params, munk_moment=False)
    nu1, nu2 = (1.0, 0.1, -0.2), (0.05, 0.1, -0.03)
    x = dyn.state_from_velocities(on, (0.2, 0.0, 0.0), nu1, nu2, 0.1, (0.0, 0.0, 0.0, 0.1, -0.2, 0.3))
    u = dyn.Controls((0.0, 0.0, 0.0), jnp.asarray(15.0), jnp.asarray(0.0))
    f_on = dyn.forces(on, x, dyn.measure(on, x), u).coriolis
    f_off = dyn.forces(off, x, dyn.measure(off, x), u).coriolis
    a = np.array([10.0, 95.54, 95.54])  # X_udot, Y_vdot, Z_wdot (Table 4.1, X_udot set to 10)
    v = np.array(nu1)
    munk = -np.cross(v, a * v)  # pitch: (Z_wdot - X_udot) u w
    np.testing.assert_allclose(np.array(f_on[:6]), np.array(f_off[:6]), rtol=0, atol=0)
    np.testing.assert_allclose(np.array(f_on[6:]) - np.array(f_off[6:]), munk, rtol=1e-12, atol=1e-12)
    assert abs(munk[1] - (95.54 - 10.0) * 1.0 * -0.2) < 1e-12
