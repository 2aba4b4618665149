"""Each random stream of a run has its own key (model/random_streams.py): the Gauss-Markov current
and the pitch-rate / surge-speed drifts, both on in one run, are driven by independent draws."""
import jax
import jax.numpy as jnp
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
    a run without the Gauss-Markov current keeps its bits). The draws are jax.random.normal's of
    those keys: the same bits in float32; in float64 within 2 ulp (the erf_inv's logarithm is
    vectorised, xla/vmath.py); for a batch of seeds, each run's draws are its own seed's."""
    k = 37
    seeds = np.array([11.0, 3.0, 11.0, 2.0**31 - 1])
    for dtype, rtol in ((np.float32, 0.0), (np.float64, 4.5e-16)):
        for tag, n in ((random_streams.SENSORS, 6), (random_streams.IMU_DRIFT, 2)):
            got = np.array(random_streams.normals(jnp.asarray(seeds), k, n, tag, dtype))
            assert got.shape == (n, seeds.size) and got.dtype == dtype
            for i, s in enumerate(seeds):
                ref = jax.random.normal(random_streams.step_key(int(s), k, tag), (n,), dtype)
                np.testing.assert_allclose(got[:, i], np.asarray(ref), rtol=rtol, atol=0)
    # the same under vmap over the runs (as the tuning's forward-mode batches trace it)
    mapped = jax.vmap(lambda s: jnp.stack(random_streams.normals(s, k, 2, 1, np.float64)))(jnp.asarray(seeds))
    np.testing.assert_array_equal(np.asarray(mapped).T, np.array(random_streams.normals(
        jnp.asarray(seeds), k, 2, 1, np.float64)))


def test_draws_at_sigma_zero_are_skipped():
    """With scales, a draw whose scale is 0 in every run is 0 and is not computed (the stream's
    hash sits inside a cond), one whose scale is non-zero in any run is the draw itself."""
    seeds = jnp.arange(4.0)
    full = random_streams.normals(seeds, 5, 2, random_streams.CURRENT, np.float64)
    some = jnp.array([0.0, 0.0, 0.3, 0.0])
    got = random_streams.normals(seeds, 5, 2, random_streams.CURRENT, np.float64, (some, jnp.zeros(4)))
    np.testing.assert_array_equal(np.asarray(got[0]), np.asarray(full[0]))
    assert not np.any(np.asarray(got[1]))
    jaxpr = jax.make_jaxpr(lambda s, a, b: random_streams.normals(s, 5, 2, 2, np.float64, (a, b)))(
        seeds, some, some).jaxpr
    top = [e.primitive.name for e in jaxpr.eqns]
    assert "cond" in top and "threefry2x32" not in top
