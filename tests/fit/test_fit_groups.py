"""The slots of a fit (`fit.groups.build_layout`) on made-up logs: a grouped slot starts at its
group's own value (moved inside the bounds) unless `init` is given, its prior is its start
unless `prior` is given, the prior weights follow the keys; a held-out log of an unseen group
keeps its own value (the start where `init` is given); an own value outside the bounds is
refused naming the key and the log."""
from types import SimpleNamespace

import numpy as np
import pytest

from mmauv_jax.config.errors import ConfigError
from mmauv_jax.fit.groups import build_layout
from mmauv_jax.fit.logs import Log
from mmauv_jax.fit.spec import FitParam
from mmauv_jax.tune.spec import GainSpec


def _param(key, init, lo, hi, per="all", prior=None, weight=0.0, explicit_init=False):
    g = GainSpec(key, init, lo, hi, "sigmoid", init)
    return FitParam(g, init if prior is None else prior, weight, per, explicit_init, prior is not None)


def _log(name, vehicle, **own):
    own = {f"vehicle.{k}": v for k, v in own.items()}
    return Log(name, np.arange(3.0), {}, {}, vehicle=vehicle, own=own)


SPEC = SimpleNamespace(params=(
    _param("vehicle.hd_a", 0.005, 0.001, 0.02, prior=0.004, weight=2.0),
    _param("vehicle.battery_zero_cm", 0.0, -1.5, 1.5, per="glider", weight=3.0),
    _param("vehicle.vbd_neutral_cc", 5.0, -100.0, 100.0, per="log", explicit_init=True),
))
TRAIN = [_log("A", "sg001", battery_zero_cm=0.4, vbd_neutral_cc=20.0),
         _log("B", "sg002", battery_zero_cm=1.5, vbd_neutral_cc=30.0),
         _log("C", "sg001", battery_zero_cm=0.9)]
HELD = [_log("H1", "sg002", vbd_neutral_cc=40.0), _log("H2", "sg003", battery_zero_cm=0.7)]


def test_grouped_slots_start_at_their_groups_own_value():
    lay = build_layout(SPEC, TRAIN, HELD)
    assert lay.names == ("vehicle.hd_a", "vehicle.battery_zero_cm@sg001",
                         "vehicle.battery_zero_cm@sg002",
                         "vehicle.vbd_neutral_cc@A", "vehicle.vbd_neutral_cc@B", "vehicle.vbd_neutral_cc@C")
    np.testing.assert_array_equal(lay.train_idx, [[0, 1, 3], [0, 2, 4], [0, 1, 5]])
    # sg001 from its first log A (not C); sg002's 1.5 sits on the bound: 0.1 % of 3 inside;
    # vbd_neutral_cc has `init`: every log starts there, whatever its own value
    np.testing.assert_allclose(lay.start, [0.005, 0.4, 1.497, 5.0, 5.0, 5.0], rtol=1e-12)
    np.testing.assert_allclose(lay.prior, [0.004, 0.4, 1.497, 5.0, 5.0, 5.0], rtol=1e-12)  # given, else start
    np.testing.assert_array_equal(lay.weight, [2.0, 3.0, 3.0, 0.0, 0.0, 0.0])
    assert lay.slots_of(1) == [1, 2] and lay.slots_of(2) == [3, 4, 5]


def test_held_out_logs_use_their_groups_slot_else_their_own_value():
    lay = build_layout(SPEC, TRAIN, HELD)
    np.testing.assert_array_equal(lay.held_idx, [[0, 2, -1], [0, -1, -1]])
    held = lay.held_values(np.arange(6.0) + 10.0)
    # H1: sg002's fitted zero; its vbd slot unfitted: the `init` 5.0 (not its own 40)
    # H2: a glider the fit never saw keeps its own zero 0.7
    np.testing.assert_allclose(held, [[10.0, 12.0, 5.0], [10.0, 0.7, 5.0]])


@pytest.mark.parametrize("own", [-1.6, 1.6])
def test_an_own_value_outside_the_bounds_is_refused(own):
    train = [_log("A", "sg001", battery_zero_cm=own)]
    with pytest.raises(ConfigError, match=rf"fit.params.vehicle.battery_zero_cm: the start of 'sg001' is its "
                                          rf"log's own value {own:g} \(log 'A'\), outside the bounds"):
        build_layout(SPEC, train)
