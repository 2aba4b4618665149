"""Sensor models (issue 18): noise statistics within sampling error, Gauss-Markov
autocorrelation, determinism per seed, independent batch lanes, the plant stays true, bad input."""
import dataclasses
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config import params as P
from mmauv_jax.config.errors import ConfigError
from mmauv_jax.config.options import default_options, model_switches
from mmauv_jax.control import sensors
from mmauv_jax.sim.rollout import simulate_batch
from mmauv_jax.sim.single import simulate_jit
from mmauv_jax.sim.trace import trace_dict

NOISE = {"sensors.depth_sigma": 0.2, "sensors.depth_bias": 0.3, "sensors.pitch_sigma_deg": 1.0,
         "scenario.t_dive": 1.0}


def _opts(values, t_end=20.0):
    """The full-rate program of `values`' switches; the tests share t_end = 20 s (one compile)."""
    return default_options(t_end=t_end, output_every_s=0.01, **model_switches(values))


def _params(values):
    return P.replace(P.default_params(), **values)


def test_depth_noise_mean_and_sigma_and_the_plant_stays_true():
    opts = _opts(NOISE)
    tr, m = simulate_jit(opts)(_params(NOISE))
    err = np.asarray(tr["z_meas"] - tr["z"])[:-1]  # the last sample only observes
    n = err.size
    assert abs(err.mean() - 0.3) < 4 * 0.2 / np.sqrt(n)
    assert abs(err.std() / 0.2 - 1) < 4 / np.sqrt(2 * n)
    # e_z in the trace and the metrics is the true error z_d - z
    np.testing.assert_array_equal(np.asarray(tr["e_z"]), np.asarray(tr["z_d"] - tr["z"]))


def test_pitch_rate_and_speed_readings_have_their_bias_and_noise():
    """Each reading is true + bias + white noise of its own sigma: the mean offset and the
    spread of theta, q and u over 20,000 steps (true values nonzero, drifts off)."""
    n = 20_000
    sp = types.SimpleNamespace(seed=jnp.asarray(9.0), drift_time_constant=1.0, depth_drift_sigma=0.0,
                               pitch_drift_sigma_deg=0.0, depth_bias=0.0, depth_sigma=0.0,
                               pitch_bias_deg=2.0, pitch_sigma_deg=0.5, q_sigma_deg=3.0, u_sigma=0.04)
    true = (1.0, 0.1, -0.02, 1.5)  # z m, theta rad, q rad/s, u m/s

    def body(s, k):
        meas, nxt = sensors.measure(sp, s, k, 0.01, *true, jnp.float64)
        return nxt, (meas.theta, meas.q, meas.u)

    out = jax.jit(lambda: jax.lax.scan(body, sensors.initial_state(jnp.zeros(())), jnp.arange(n)))()[1]
    th, q, u = (np.asarray(a) for a in out)
    for x, t, bias, sig in ((np.rad2deg(th), np.rad2deg(true[1]), 2.0, 0.5),
                            (np.rad2deg(q), np.rad2deg(true[2]), 0.0, 3.0), (u, true[3], 0.0, 0.04)):
        assert abs((x - t).mean() - bias) < 4 * sig / np.sqrt(n)
        assert abs((x - t).std() / sig - 1) < 4 / np.sqrt(2 * n)


def test_gauss_markov_drift_sigma_and_autocorrelation():
    dt, tc, sig, n = 0.01, 0.1, 0.5, 200_000
    sp = types.SimpleNamespace(seed=jnp.asarray(5.0), drift_time_constant=tc, depth_drift_sigma=sig,
                               pitch_drift_sigma_deg=0.0, depth_bias=0.0, depth_sigma=0.0,
                               pitch_bias_deg=0.0, pitch_sigma_deg=0.0, q_sigma_deg=0.0, u_sigma=0.0)

    def body(s, k):
        meas, nxt = sensors.measure(sp, s, k, dt, 0.0, 0.0, 0.0, 0.0, jnp.float64)
        return nxt, meas.z

    _, z = jax.jit(lambda: jax.lax.scan(body, sensors.initial_state(jnp.zeros(())), jnp.arange(n)))()
    z = np.asarray(z)[1000:]  # past the start at 0 (10 correlation times)
    lag = int(round(tc / dt))
    rho = np.corrcoef(z[:-lag], z[lag:])[0, 1]
    n_eff = z.size * dt / (2 * tc)  # independent samples of a process with correlation time tc
    assert abs(z.std() / sig - 1) < 4 / np.sqrt(2 * n_eff)
    assert abs(rho - np.exp(-1.0)) < 4 / np.sqrt(n_eff)
    assert abs(z.mean()) < 4 * sig / np.sqrt(n_eff)


def test_same_seed_same_bits_and_batch_lanes_are_independent():
    vals = dict(NOISE, **{"sensors.depth_bias": 0.0})
    opts = _opts(vals)  # the program of the test above (the bias is a value)
    run = simulate_jit(opts)
    a, _ = run(_params(dict(vals, **{"sensors.seed": 3})))
    b, _ = run(_params(dict(vals, **{"sensors.seed": 3})))
    c, _ = run(_params(dict(vals, **{"sensors.seed": 4})))
    np.testing.assert_array_equal(np.asarray(a["z_meas"]), np.asarray(b["z_meas"]))
    assert np.any(np.asarray(a["z_meas"]) != np.asarray(c["z_meas"]))
    # a batch of seeds 3 and 4: each lane's noise is the lone run's, the lanes' noise uncorrelated
    pb = jax.tree_util.tree_map(lambda x, y: jnp.stack([x, y]), _params(dict(vals, **{"sensors.seed": 3})),
                                _params(dict(vals, **{"sensors.seed": 4})))
    samples, _ = jax.jit(lambda p: simulate_batch(p, opts))(pb)
    tb = {k: np.asarray(v) for k, v in trace_dict(np.asarray(samples)).items()}
    noise = tb["z_meas"] - tb["z"]
    for lane, lone in ((0, a), (1, c)):
        np.testing.assert_allclose(noise[lane], np.asarray(lone["z_meas"] - lone["z"]), atol=1e-9)
    n = noise.shape[1] - 1
    assert abs(np.corrcoef(noise[0, :-1], noise[1, :-1])[0, 1]) < 4 / np.sqrt(n)


def test_noise_off_is_the_ideal_program():
    """No sensor value set: the switch is off and z_meas is the true depth."""
    assert not model_switches(P.default_values())["sensor_noise"]
    # 20 s: the default program that other tests (test_effects, test_tune) compile too
    tr, _ = simulate_jit(default_options(t_end=20.0))(P.default_params())
    np.testing.assert_array_equal(np.asarray(tr["z_meas"]), np.asarray(tr["z"]))


BAD = [
    ("sensors.depth_sigma=-0.1", "sensors.depth_sigma = -0.1 is out of range: allowed [0, 100] m"),
    ("sensors.pitch_sigma_deg=-1", "sensors.pitch_sigma_deg = -1 is out of range: allowed [0, 45] deg"),
    ("sensors.q_sigma_deg=-1", "sensors.q_sigma_deg = -1 is out of range: allowed [0, 100] deg/s"),
    ("sensors.u_sigma=-1", "sensors.u_sigma = -1 is out of range: allowed [0, 10] m/s"),
    ("sensors.seed=1.5", "sensors.seed = 1.5 is not a whole number: allowed an integer in [0, 2147483647]"),
    ("sensors.seed=-1", "sensors.seed = -1 is out of range: allowed an integer in [0, 2147483647]"),
    ("sensors.drift_time_constant=0", "sensors.drift_time_constant = 0 is out of range: allowed (0, 1e+07] s"),
    ("sensors.q_drift_sigma_deg=-0.1", "sensors.q_drift_sigma_deg = -0.1 is out of range: allowed [0, 100] deg/s"),
    ("sensors.q_drift_sigma_deg=101", "sensors.q_drift_sigma_deg = 101 is out of range: allowed [0, 100] deg/s"),
    ("sensors.u_drift_sigma=-0.1", "sensors.u_drift_sigma = -0.1 is out of range: allowed [0, 10] m/s"),
    ("sensors.u_drift_sigma=11", "sensors.u_drift_sigma = 11 is out of range: allowed [0, 10] m/s"),
]


@pytest.mark.parametrize("override,needle", BAD)
def test_bad_sensor_values_exit_2_before_compute(override, needle, tmp_path, capsys):
    assert main(["simulate", "--set", override, "--out", str(tmp_path / "o")]) == 2
    assert f"mmauv simulate: error: {needle}" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_gauss_markov_bias_of_the_pitch_rate_and_surge_sensors():
    """q and u drifts (Options.imu_drift): stationary sigma and autocorrelation exp(-1) at one
    correlation time; the other sensors' draws are the same bits as without it."""
    dt, tc, n = 0.01, 0.1, 200_000
    sig_q_deg, sig_u = 2.0, 0.3
    sp = types.SimpleNamespace(seed=jnp.asarray(5.0), drift_time_constant=tc, depth_drift_sigma=0.5,
                               pitch_drift_sigma_deg=0.0, depth_bias=0.0, depth_sigma=0.1,
                               pitch_bias_deg=0.0, pitch_sigma_deg=0.0, q_sigma_deg=0.0, u_sigma=0.0,
                               q_drift_sigma_deg=sig_q_deg, u_drift_sigma=sig_u)

    def run(imu):
        def body(s, k):
            meas, nxt = sensors.measure(sp, s, k, dt, 0.0, 0.0, 0.0, 0.0, jnp.float64)
            return nxt, (meas.z, meas.q, meas.u)

        init = sensors.initial_state(jnp.zeros(()), imu)
        return [np.asarray(a) for a in jax.jit(lambda: jax.lax.scan(body, init, jnp.arange(n)))()[1]]

    z, q, u = run(True)
    z_off, q_off, u_off = run(False)
    np.testing.assert_array_equal(z, z_off)  # depth noise and drift: the same bits
    assert np.all(q_off == 0) and np.all(u_off == 0)  # no q/u noise set and no drift state
    lag = int(round(tc / dt))
    n_eff = (n - 1000) * dt / (2 * tc)
    for x, sig in ((np.rad2deg(q), sig_q_deg), (u, sig_u)):
        x = x[1000:]
        assert abs(x.std() / sig - 1) < 4 / np.sqrt(2 * n_eff)
        assert abs(np.corrcoef(x[:-lag], x[lag:])[0, 1] - np.exp(-1.0)) < 4 / np.sqrt(n_eff)
    assert abs(np.corrcoef(q[1000:], u[1000:])[0, 1]) < 4 / np.sqrt(n_eff)  # independent drives


def test_imu_drift_switch_follows_its_keys_and_keeps_other_runs_bit_identical():
    """The q/u drift keys switch Options.imu_drift (and sensor_noise) on; a noisy run without
    them is bit-identical whether or not the batch's program carries the drift (sigma 0)."""
    assert not model_switches(P.default_values())["imu_drift"]
    sw = model_switches({"sensors.u_drift_sigma": 0.1})
    assert sw["imu_drift"] and sw["sensor_noise"]
    vals = dict(NOISE, **{"sensors.pitch_sigma_deg": 0.0, "sensors.q_sigma_deg": 0.5})
    opts = _opts(vals)  # the noisy program of the tests above
    assert not opts.imu_drift
    a, _ = simulate_jit(opts)(_params(vals))
    with_drift = simulate_jit(dataclasses.replace(opts, imu_drift=True))  # one compile
    b, _ = with_drift(_params(vals))
    for ch in ("z", "z_meas", "theta_deg", "delta_dp_deg"):
        np.testing.assert_array_equal(np.asarray(a[ch]), np.asarray(b[ch]), err_msg=ch)
    drift = dict(vals, **{"sensors.u_drift_sigma": 0.2})  # the surge PI reads u
    c, _ = with_drift(_params(drift))
    assert np.any(np.asarray(c["thrust_N"]) != np.asarray(a["thrust_N"]))
    with pytest.raises(ConfigError, match="Options.imu_drift"):
        default_options(imu_drift=True)
