"""`batch.BatchedSimulate`: a batch larger than one compiled call is cut into padded blocks.

The blocks are calls of ONE compiled function (no loop around `simulate` inside it; the
structure of that function: tests/compiler/test_batch_structure.py), and the result must not
depend on the blocking: every run equals the same run in one big call.
"""
import jax
import numpy as np
import pytest

from mmauv_jax.config.loading import ConfigError
from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params, replace
from mmauv_jax.sim.batch import (
    BatchedSimulate,
    block_rows,
    device_mesh,
    pad_batch,
    pad_rows,
    stack_params,
    varying_flags,
    varying_leaves,
)
from mmauv_jax.sim.trace import TRACE_CHANNELS, trace_dict

OPTS = default_options(t_end=4.0, output_every_s=0.5)


@pytest.fixture(scope="module")
def batch():
    p = default_params()
    runs = [replace(p, **{"control.u_ref": 1.0 + 0.1 * i, "vehicle.m_p": 1.0 + 0.2 * (i % 4)})
            for i in range(11)]
    return stack_params(runs)


@pytest.fixture(scope="module")
def one_call(batch):
    """(trace dict, metrics) of the batch in one compiled call: the reference of the blockings."""
    samples, metrics = BatchedSimulate(OPTS, 1, chunk=256)(batch)
    return trace_dict(samples), metrics


def test_blocks_are_padded_calls_of_one_compiled_function(batch, one_call):
    fn = BatchedSimulate(OPTS, 1, chunk=4)
    assert fn.block_rows(11) == (4, 3)
    blocks = list(fn.blocks(batch))
    assert [b.control.u_ref.shape[0] for b in blocks] == [4, 4, 4]
    # the padding repeats the last run (batch.pad_rows, the one rule)
    np.testing.assert_array_equal(np.asarray(blocks[2].control.u_ref[3]), batch.control.u_ref[10])
    samples, metrics = fn(batch)
    assert fn.jitted._cache_size() == 1
    assert metrics["final_z"].shape == (11,)
    assert samples.shape == (11, len(TRACE_CHANNELS), OPTS.n_samples + 1)
    trace = trace_dict(samples)
    assert trace["z"].shape == (11, OPTS.n_samples + 1)

    ref_trace, ref_metrics = one_call
    for k, v in ref_metrics.items():
        np.testing.assert_allclose(np.asarray(metrics[k]), np.asarray(v), rtol=1e-12, atol=1e-12,
                                   err_msg=k)
    for k, v in ref_trace.items():
        np.testing.assert_allclose(np.asarray(trace[k]), np.asarray(v), rtol=1e-12, atol=1e-12,
                                   err_msg=k)
    # and the runs differ (the comparison is not of eleven copies of one run)
    assert np.ptp(np.asarray(metrics["max_abs_theta_deg"])) > 0.1


def test_pad_batch_repeats_the_last_run_up_to_a_multiple(batch):
    padded, b = pad_batch(batch, 4)
    assert b == 11 and padded.control.u_ref.shape == (12,) and padded.vehicle.m_p.shape == (12,)
    np.testing.assert_array_equal(padded.control.u_ref[:11], batch.control.u_ref)
    assert padded.control.u_ref[11] == batch.control.u_ref[10]
    assert pad_batch(batch, 11)[0].control.u_ref.shape == (11,)  # a multiple already: as it is
    np.testing.assert_array_equal(pad_rows(np.arange(3), 2), [0, 1, 2, 2])


def test_device_mesh_names_the_key_when_devices_are_missing():
    n = len(jax.local_devices())
    assert device_mesh(n).devices.shape == (n,) and device_mesh(n).axis_names == ("runs",)
    with pytest.raises(ConfigError, match=rf"tune.devices = {n + 1}: only {n} local device\(s\)"):
        device_mesh(n + 1, "tune.devices")


def test_block_arithmetic():
    assert block_rows(5, 1, 8) == (5, 1)
    assert block_rows(5, 2, 16) == (6, 1)  # padded to a multiple of the devices
    assert block_rows(16, 2, 16) == (16, 1)
    assert block_rows(17, 2, 16) == (16, 2)  # two calls, the second padded
    with pytest.raises(ValueError, match="empty batch"):
        block_rows(0, 1, 8)


def test_chunk_must_be_positive():
    with pytest.raises(ValueError, match="chunk = 0: must be >= 1"):
        BatchedSimulate(OPTS, 1, chunk=0)


def _names(params):
    return [jax.tree_util.keystr(k) for k, _ in jax.tree_util.tree_flatten_with_path(params)[0]]


def test_leaves_that_do_not_vary_enter_the_call_once(batch, one_call):
    flags = varying_leaves(batch)  # u_ref and m_p vary; z0 is always marked
    assert {n for n, f in zip(_names(batch), flags) if f} == {
        ".control.u_ref", ".vehicle.m_p", ".scenario.z0"}
    fn = BatchedSimulate(OPTS, 1, chunk=4, varying=flags)
    blk = next(fn.blocks(batch))
    assert blk.control.u_ref.shape == (4,) and blk.scenario.z0.shape == (4,)
    assert blk.vehicle.m_v.shape == () and blk.vehicle.r_bg.shape == (3,)
    samples, metrics = fn(batch)
    assert fn.jitted._cache_size() == 1 and metrics["final_z"].shape == (11,)
    trace = trace_dict(samples)
    ref_trace, ref_metrics = one_call
    # equal to rounding: XLA folds the shared constants differently
    for got, ref in ((metrics, ref_metrics), (trace, ref_trace)):
        for k, v in ref.items():
            np.testing.assert_allclose(np.asarray(got[k]), np.asarray(v), rtol=1e-12, atol=1e-12,
                                       err_msg=k)


def test_a_leaf_marked_as_not_varying_must_not_vary(batch):
    flags = varying_flags([n == ".control.u_ref" for n in _names(batch)])  # m_p varies too
    with pytest.raises(ValueError, match=r"params\.vehicle\.m_p differs between runs but is "
                                         "marked as not varying"):
        next(BatchedSimulate(OPTS, 1, varying=flags).blocks(batch))
    n_leaves = len(jax.tree_util.tree_leaves(default_params()))  # grows as keys are added
    with pytest.raises(ValueError, match=f"varying: 3 flags for the {n_leaves} leaves of Params"):
        varying_flags([True, False, True])


def test_varying_leaves_over_chunks_compares_every_chunk_with_the_first_run(batch):
    # u_ref is constant inside each of these two chunks but differs between them
    p = default_params()
    a = stack_params([replace(p, **{"control.u_ref": 1.0})] * 3)
    b = stack_params([replace(p, **{"control.u_ref": 2.0})] * 2)
    one = {n for n, f in zip(_names(a), varying_leaves(a)) if f}
    both = {n for n, f in zip(_names(a), varying_leaves(a, b)) if f}
    assert one == {".scenario.z0"} and both == {".scenario.z0", ".control.u_ref"}
