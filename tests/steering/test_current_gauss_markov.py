"""Slowly varying current (model/currents.gauss_markov_step): first-order Gauss-Markov speed and
direction from the run's seed."""
import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params, replace
from mmauv_jax.model.currents import gauss_markov_step, initial_state
from mmauv_jax.sim.single import simulate_jit


def test_gauss_markov_statistics():
    """Stationary sigma and autocorrelation exp(-tau/T) of the speed and direction deviations
    (T = 2 s, 2000 T sampled every 0.05 s: the lag-T autocorrelation's sampling sd is ~0.017);
    the current is the configured one with its speed and
    direction shifted by the deviations."""
    ep = replace(default_params(), **{"environment.current_speed_sigma": 0.1,
                                      "environment.current_dir_sigma_deg": 20.0,
                                      "environment.current_time_constant": 2.0}).environment
    cur0 = (jnp.float64(0.3), jnp.float64(0.0), jnp.float64(0.0))

    def body(s, k):
        cur, nxt = gauss_markov_step(ep, jnp.float64(3.0), s, k, 0.05, cur0, jnp.float64)
        return nxt, (s.speed, s.direction, cur[0], cur[1])

    _, out = jax.lax.scan(body, initial_state(jnp.float64(0.0)), jnp.arange(80000))
    sp, di, vn, ve = (np.asarray(a) for a in out)
    np.testing.assert_allclose(vn, (0.3 + sp) * np.cos(di), atol=1e-12)
    np.testing.assert_allclose(ve, (0.3 + sp) * np.sin(di), atol=1e-12)
    sp, di = sp[200:], di[200:]
    assert abs(sp.std() - 0.1) < 0.015 and abs(np.rad2deg(di.std()) - 20.0) < 3.0
    lag = 40  # T / dt
    assert abs(np.corrcoef(sp[:-lag], sp[lag:])[0, 1] - np.exp(-1.0)) < 0.1


def test_seeded_current_moves_the_vehicle_reproducibly():
    """Same seed, same bits; another seed, another track; both differ from the constant current."""
    base = {"scenario.z_step": 0.0, "environment.current_ned": np.array([0.0, 0.1, 0.0]),
            "environment.current_speed_sigma": 0.05, "environment.current_dir_sigma_deg": 30.0,
            "environment.current_time_constant": 20.0}
    # the heading-PID program of tests/steering/test_steering.py (t_end = 120 s), with and
    # without the Gauss-Markov current
    runs = {gm: simulate_jit(default_options(t_end=120.0, rudder=True, heading_law="pid", current_gm=gm))
            for gm in (True, False)}
    y = lambda gm, seed: np.asarray(runs[gm](replace(default_params(), **base, **{"sensors.seed": seed}))[0]["y_n"])  # noqa: E731
    a = y(True, 1.0)
    assert np.array_equal(a, y(True, 1.0))
    assert np.max(np.abs(a - y(True, 2.0))) > 1e-3 and np.max(np.abs(a - y(False, 1.0))) > 1e-3
