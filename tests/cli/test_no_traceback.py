"""No input ends in a traceback: every key with nan, inf, huge, subnormal, string, list and empty
list values through the real CLI (`mmauv simulate --check`, validation only) exits 2 naming the
key, or 0 (a valid config); the six inputs that used to raise run through `mmauv simulate` as is."""
from __future__ import annotations

import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config import schema

VALUES = ("nan", "inf", "-inf", "1e308", "-1e308", "1e-320", '"abc"', "[1, 2]", "[]", "[[1, 2, 3]]",
          "true")
KEYS = [f.key for f in schema.FIELDS] + list(schema.ALIASES)


@pytest.mark.filterwarnings("error::RuntimeWarning")  # an overflow is a bad value let through
@pytest.mark.parametrize("key", KEYS)
def test_every_key_with_odd_values_exits_0_or_2_naming_the_key(key, capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    for value in VALUES:
        rc = main(["simulate", "--check", "--set", f"{key}={value}", "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert rc in (0, 2), (key, value, rc, err)
        if rc == 2:
            assert err.startswith("mmauv simulate: error: ") and key in err, (key, value, err)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("override, message", [
    ("scenario.t_end=[1, 2]", "scenario.t_end = [1, 2] has the wrong type: expected one number in "
                              "[1e-05, 1e+07] s"),
    ("scenario.dt=[]", "scenario.dt = [] has the wrong type: expected one number in [1e-05, 0.05] s"),
    ("scenario.output_every_s=[1, 2]", "scenario.output_every_s = [1, 2] has the wrong type: expected "
                                       "one number"),
    ("scenario.dt=1e-320", "scenario.dt = 1e-320 is out of range: allowed [1e-05, 0.05] s"),
    ("vehicle.m_v=1e-320", "vehicle.m_v = 1e-320 is out of range: allowed [0.001, 100000] kg"),
    ("vehicle.length=1e-320", "vehicle.length = 1e-320 is out of range: allowed [0.001, 100] m"),
    ("vehicle.m_p=[1, 2]", "vehicle.m_p = [1, 2] has the wrong type: expected a number in [1e-09, 10000] "
                           "kg, one value (to run several values, make vehicle.m_p an axis in [sweep.axes])"),
    ("vehicle.m_p=abc", "vehicle.m_p = 'abc' has the wrong type: expected a number in [1e-09, 10000] kg"),
    ("control.actuation=MMA", "(did you mean 'mma'?)"),
])
def test_the_inputs_that_raised_exit_2_with_the_message(override, message, capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    assert main(["simulate", "--set", override, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mmauv simulate: error: ") and message in err, err
    assert not (tmp_path / "o").exists()
