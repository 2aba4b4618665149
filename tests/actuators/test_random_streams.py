"""Each random stream of a run has its own key (model/random_streams.py): the Gauss-Markov current
and the pitch-rate / surge-speed drifts, both on in one run, are driven by independent draws."""
import jax
import numpy as np

from mmauv_jax.config import params as P
from mmauv_jax.config.options import default_options, model_switches
from mmauv_jax.model import random_streams
from mmauv_jax.sim import rollout

BOTH = {"environment.current_ned": np.array([0.2, 0.0, 0.0]), "environment.current_speed_sigma": 0.1,
        "environment.current_dir_sigma_deg": 10.0, "environment.current_time_constant": 0.5,
        "sensors.q_drift_sigma_deg": 1.0, "sensors.u_drift_sigma": 0.05,
        "sensors.drift_time_constant": 0.5, "sensors.seed": 7, "scenario.z_step": 0.0}


def test_tags_are_distinct():
    tags = list(random_streams.TAGS.values())
    assert len(set(tags)) == len(tags)


def _drives(n_steps=3000):
    """The standard normals that drove the current's speed and the q / u drifts at each step of
    one run with both models on, recovered from the carried states: w = (x_k+1 - phi x_k) / gain."""
    opts = default_options(t_end=n_steps * 0.01, **model_switches(BOTH))
    assert opts.current_gm and opts.imu_drift
    p = P.replace(P.default_params(), **BOTH)

    def run(p):
        consts = rollout.prepare(p, opts)

        def body(cr, _):
            nxt, _ = rollout.step(cr, p, consts, opts)
            return nxt, (cr.env.speed, cr.env.direction, cr.cs.sens.drift_q, cr.cs.sens.drift_u)

        return jax.lax.scan(body, rollout.initial_carry(p, consts, opts), None, length=n_steps)[1]

    phi = np.exp(-0.01 / 0.5)
    gain = np.sqrt(1.0 - phi * phi)
    out = [np.asarray(a) for a in jax.jit(run)(p)]
    sig = (0.1, np.deg2rad(10.0), np.deg2rad(1.0), 0.05)
    return [(x[1:] - phi * x[:-1]) / (gain * s) for x, s in zip(out, sig)]


def test_current_and_imu_drift_draw_independent_numbers():
    """With both models on in one run, the current's drives and the drifts' drives are standard
    normals (unit variance) and uncorrelated with each other (a shared key made them equal)."""
    w_speed, w_dir, w_q, w_u = _drives()
    n = w_speed.size
    for w in (w_speed, w_dir, w_q, w_u):
        assert abs(w.std() - 1.0) < 4 / np.sqrt(2 * n)
    for a in (w_speed, w_dir):
        for b in (w_q, w_u):
            assert not np.allclose(a, b)
            assert abs(np.corrcoef(a, b)[0, 1]) < 4 / np.sqrt(n)


def test_sensor_streams_keep_their_keys():
    """The sensors' streams are the keys they had before the current got its own: the step key
    fold_in(key(seed), k) for the six sensor draws, fold_in(step key, 1) for the q / u drifts (so
    a run without the Gauss-Markov current keeps its bits)."""
    seed, k = np.float64(11.0), 37
    step = jax.random.fold_in(jax.random.key(11), k)
    for tag, key, n in ((random_streams.SENSORS, step, 6), (random_streams.IMU_DRIFT, jax.random.fold_in(step, 1), 2)):
        got = np.array(random_streams.normals(seed, k, n, tag, np.float64))
        np.testing.assert_array_equal(got, np.asarray(jax.random.normal(key, (n,), np.float64)))
