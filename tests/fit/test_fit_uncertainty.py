"""The fit's uncertainty (`fit.optimise.uncertainty`) on a linear model, where the covariance of
weighted least squares is known in closed form: one channel gives s^2 (J^T J)^-1 whatever its
weight; two channels give the sandwich A^-1 B A^-1; a prior shrinks it; a slot no sample sees
is reported inert; and over many noise draws the estimates scatter by the reported sigma."""
from types import SimpleNamespace

import numpy as np

from mmauv_jax.fit.groups import Layout
from mmauv_jax.fit.optimise import LogEval, uncertainty
from mmauv_jax.fit.spec import CHANNELS

C = len(CHANNELS)
PITCH, ZDOT = list(CHANNELS).index("pitch_deg"), list(CHANNELS).index("zdot")


def _layout(n_logs, n_par, weight=None, prior=None):
    f = np.arange(n_par)
    return Layout(param=f, group=(None,) * n_par, start=np.zeros(n_par),
                  prior=np.zeros(n_par) if prior is None else np.asarray(prior, float),
                  weight=np.zeros(n_par) if weight is None else np.asarray(weight, float),
                  train_idx=np.tile(f, (n_logs, 1)), held_idx=np.zeros((0, n_par), int),
                  held_own=np.zeros((0, n_par)), names=tuple(f"vehicle.k{i}" for i in f))


def _problem(jac, mask):
    """A fake FitProblem whose simulated channels are linear in the parameters: d sim / d x = jac
    (L, C, N, P) everywhere."""
    prob = SimpleNamespace(jacobian=lambda values, params_b: jac)
    return prob, SimpleNamespace(params=None, grid=SimpleNamespace(mask=mask))


def _eval(resid, mask):
    r = resid * mask
    return LogEval(rms=[], sse=(r**2).sum(axis=2), resid=r, sim=np.zeros_like(r),
                   diverged=np.zeros(r.shape[0], bool))


def _setup(rng, n_logs=3, n=40, n_par=2, channels=(PITCH,)):
    jac = np.zeros((n_logs, C, n, n_par))
    mask = np.zeros((n_logs, C, n))
    for k in channels:
        jac[:, k] = rng.standard_normal((n_logs, n, n_par))
        mask[:, k] = 1.0
    mask[0, :, :5] = 0.0  # a few samples without a logged value
    return jac, mask


def test_one_channel_gives_s2_inverse_jtj_whatever_its_weight():
    rng = np.random.default_rng(1)
    jac, mask = _setup(rng)
    resid = 0.3 * rng.standard_normal(mask.shape)
    prob, batch = _problem(jac, mask)
    ev, lay = _eval(resid, mask), _layout(3, 2)
    sel = mask[:, PITCH] > 0
    J = jac[:, PITCH][sel]
    s2 = float((resid[:, PITCH][sel] ** 2).sum()) / (sel.sum() - 2)  # RSS / (N - P)
    want = np.sqrt(s2 * np.diag(np.linalg.inv(J.T @ J)))
    for w in (1.0, 1e4):
        w_norm = np.zeros(C)
        w_norm[PITCH] = w / sel.sum()
        sigma, corr, s_c, inert = uncertainty(prob, batch, np.zeros(2), ev, lay, w_norm)
        np.testing.assert_allclose(sigma, want, rtol=1e-12)
        assert abs(s_c["pitch_deg"] - np.sqrt(s2)) < 1e-12 and inert == []
        np.testing.assert_allclose(np.diag(corr), 1.0, rtol=1e-12)


def test_two_channels_give_the_sandwich_and_a_prior_shrinks_it():
    rng = np.random.default_rng(2)
    jac, mask = _setup(rng, channels=(PITCH, ZDOT))
    resid = rng.standard_normal(mask.shape) * np.where(np.arange(C) == ZDOT, 0.01, 1.0)[None, :, None]
    prob, batch = _problem(jac, mask)
    ev = _eval(resid, mask)
    w_norm = np.zeros(C)
    w_norm[PITCH], w_norm[ZDOT] = 1.0 / 115, 1e4 / 115
    A, B = np.zeros((2, 2)), np.zeros((2, 2))
    for k in (PITCH, ZDOT):
        sel = mask[:, k] > 0
        J, rss = jac[:, k][sel], float((resid[:, k][sel] ** 2).sum())
        A += w_norm[k] * J.T @ J
        B += w_norm[k] ** 2 * rss / (sel.sum() - 2) * J.T @ J
    for prior_w in (0.0, 50.0):
        sigma, *_ = uncertainty(prob, batch, np.zeros(2), ev, _layout(3, 2, weight=[prior_w] * 2), w_norm)
        Ai = np.linalg.inv(A + prior_w * np.eye(2))
        np.testing.assert_allclose(sigma, np.sqrt(np.diag(Ai @ B @ Ai)), rtol=1e-12)
        if prior_w == 0.0:
            free = sigma
    assert np.all(sigma < free)  # the prior's information narrows every parameter


def test_a_parameter_no_sample_sees_is_inert():
    rng = np.random.default_rng(3)
    jac, mask = _setup(rng, n_par=3)
    jac[..., 2] = 0.0
    prob, batch = _problem(jac, mask)
    w_norm = np.zeros(C)
    w_norm[PITCH] = 1.0
    *_, inert = uncertainty(prob, batch, np.zeros(3), _eval(rng.standard_normal(mask.shape), mask),
                            _layout(3, 3), w_norm)
    assert inert == ["vehicle.k2"]


def test_sigma_is_the_scatter_of_the_estimates_over_noise_draws():
    """Least squares on 400 noisy copies of one linear experiment: the estimates' standard
    deviation matches the sigma reported for one copy to within sampling error."""
    rng = np.random.default_rng(4)
    jac, mask = _setup(rng, n=60)
    prob, batch = _problem(jac, mask)
    sel = mask[:, PITCH] > 0
    J = jac[:, PITCH][sel]
    w_norm = np.zeros(C)
    w_norm[PITCH] = 1.0 / sel.sum()
    est, sig = [], []
    for _ in range(400):
        noise = 0.5 * rng.standard_normal(mask.shape)
        x_hat = np.linalg.lstsq(J, noise[:, PITCH][sel], rcond=None)[0]  # truth 0: y = J x + noise
        resid = np.zeros(mask.shape)
        resid[:, PITCH][sel] = J @ x_hat - noise[:, PITCH][sel]
        est.append(x_hat)
        sig.append(uncertainty(prob, batch, x_hat, _eval(resid, mask), _layout(3, 2), w_norm)[0])
    ratio = np.std(est, axis=0) / np.mean(sig, axis=0)
    assert np.all(np.abs(ratio - 1.0) < 0.12), ratio  # sd of an sd from 400 draws: ~3.5 %
