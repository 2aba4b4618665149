"""The fit's errors by phase of the flight (`fit.phases`) on a made-up dive: a 200 m V over
2000 s with two battery moves (one forward, one back, one too small to count), each grid sample
in the first phase that applies (surface, apogee, after a move, steady), and the rms of the
start, the fit and the baseline pooled over the valid samples of each phase."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from mmauv_jax.fit.logs import Grid, Log
from mmauv_jax.fit.phases import PHASES, phase_errors, phase_of_samples
from mmauv_jax.fit.spec import CHANNELS

T = np.arange(0.0, 2001.0, 10.0)
PITCH, ZDOT = list(CHANNELS).index("pitch_deg"), list(CHANNELS).index("zdot")


def _dive(name="d1", t=T, deep_at=1000.0):
    depth = np.where(t <= deep_at, t, 2 * deep_at - t) / 5.0  # 200 m at 1000 s; 20 m at 100 s, 1900 s
    bx = np.where(t < 400, 0.0, 0.5)  # forward at 400 s
    bx = np.where(t < 1250, bx, 0.3)  # back at 1250 s (inside the apogee's 700 .. 1300 s)
    bx = np.where(t < 1700, bx, 0.35)  # 0.05 cm: not a move
    return Log(name, t, {"depth_m": depth, "pitch_deg": np.full(t.shape, -20.0),
                         "zdot": np.full(t.shape, 0.1)}, {}, {"battery_x_cm": bx})


def _want():
    want = np.zeros(len(T), int)
    want[(T >= 400) & (T <= 520)] = 1  # 120 s after the move, both ends
    want[(T >= 1250) & (T <= 1370)] = 1
    want[np.abs(T - 1000) <= 300] = 2
    want[(T < 100) | (T > 1900)] = 3  # shallower than 20 m
    return want


def test_each_sample_falls_in_the_first_phase_that_applies():
    np.testing.assert_array_equal(phase_of_samples(_dive(), T), _want())
    # a shallow dive is all surface, its apogee included
    t = np.arange(0.0, 101.0, 10.0)
    np.testing.assert_array_equal(phase_of_samples(_dive(t=t, deep_at=50.0), t), np.full(len(t), 3))
    no_inputs = Log("x", T, {"depth_m": T}, {})
    np.testing.assert_array_equal(phase_of_samples(no_inputs, T), np.full(len(T), -1))


def _result():
    lg, phase = _dive(), _want()
    n, c = len(T), len(CHANNELS)
    mask = np.zeros((1, c, n))
    mask[0, [PITCH, ZDOT]] = 1.0
    mask[0, :, (T >= 200) & (T <= 300)] = 0.0  # 11 steady samples not logged ...
    target = np.zeros((1, c, n))
    target[0, PITCH], target[0, ZDOT] = -20.0, 0.1
    before = np.zeros((1, c, n))
    before[0, PITCH], before[0, ZDOT] = 2.0, 0.02
    after = np.zeros((1, c, n))
    after[0, PITCH], after[0, ZDOT] = phase + 1.0, 0.01 * (phase + 1.0)
    before[mask == 0] = after[mask == 0] = 100.0  # ... with residuals that must not count
    pitch_b = target[0, PITCH] + 0.5
    pitch_b[T == 600] = np.nan  # a sample the baseline does not predict
    base = {"grid": {"d1": {"pitch_deg": pitch_b, "zdot": target[0, ZDOT] - 0.03}}}
    part = {"logs": ["d1"], "grid": Grid(T, target * mask, mask, 1),
            "before": SimpleNamespace(resid=before), "after": SimpleNamespace(resid=after)}
    return SimpleNamespace(held_out=part, train={}, logs={"held_out": [lg], "train": []}), base, phase


def test_phase_errors_are_rms_over_the_valid_samples_of_each_phase():
    result, base, phase = _result()
    out = phase_errors(result, "held_out", base)
    assert list(out) == list(PHASES)
    logged = (T < 200) | (T > 300)
    for p_i, ph in enumerate(PHASES):
        assert out[ph]["samples"] == int(np.sum((phase == p_i) & logged)), ph
        assert out[ph]["pitch_deg"]["before"] == pytest.approx(2.0, rel=1e-12)
        assert out[ph]["pitch_deg"]["after"] == pytest.approx(p_i + 1.0, rel=1e-12)
        assert out[ph]["pitch_deg"]["baseline"] == pytest.approx(0.5, rel=1e-12)  # NaN left out
        assert out[ph]["zdot"]["after"] == pytest.approx(0.01 * (p_i + 1.0), rel=1e-12)
        assert out[ph]["zdot"]["baseline"] == pytest.approx(0.03, rel=1e-12)
    assert out["steady"]["samples"] == int(np.sum(phase == 0)) - 11
    assert phase_errors(result, "held_out", base, only={"another"}) == {}
    assert phase_errors(result, "train", base) == {}
    no_base = phase_errors(result, "held_out", None)
    assert math.isnan(no_base["apogee"]["pitch_deg"]["baseline"])
    assert no_base["apogee"]["pitch_deg"]["after"] == out["apogee"]["pitch_deg"]["after"]
