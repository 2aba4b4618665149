"""Every run of a batch equals the same run simulated alone (lane by lane, in runs that fill
several vectors and a remainder), and `simulate_batch` equals `jax.vmap(simulate)`."""
import jax
import numpy as np

import mmauv_jax as mm
from mmauv_jax.sim.batch import batched_simulate, stack_params


def test_each_lane_of_a_batch_equals_its_single_run():
    # failsafe runs (MMA only, planes stuck from t = 0) at 67 stuck angles: theta_max of the mass
    # (an atan per run) sets each trajectory; 67 runs fill several vectors and a remainder
    cfg = mm.load_config(None, ["control.actuation=mma", "failure.stuck_from_s=0", "scenario.t_end=40"])
    angles = np.linspace(-30.0, 30.0, 67)
    runs = [cfg.with_values({"failure.stuck_dp_deg": float(a)}) for a in angles]
    opts = cfg.options()
    _, batch = batched_simulate(opts, 1)(stack_params([r.params() for r in runs]))
    single = mm.simulate_jit(opts)
    for i, r in enumerate(runs):
        _, m = single(r.params())
        for k in ("rms_e_z", "max_abs_theta_deg", "final_z"):
            assert abs(float(batch[k][i]) - float(m[k])) <= 1e-9 * (1 + abs(float(m[k]))), (
                f"run {i} (stuck {angles[i]:g} deg): batched {k} = {float(batch[k][i])}, alone {float(m[k])}")


def test_simulate_batch_equals_vmap_of_simulate():
    # rollout.simulate_batch runs the time loop on (B,) arrays instead of batching a traced
    # scan; every leaf varies per run (the 3-vectors too), both damping variants (the flag that
    # crosses the vmaps as None), Euler and RK4. Equal to rounding, not bit for bit: its per-run
    # constants are scalar code in one loop over the runs (xla.consts_loop.consts_by_run), where XLA
    # may round a few of them differently from the vmapped (B,) kernels
    import functools

    from mmauv_jax.sim.rollout import simulate, simulate_batch
    from mmauv_jax.sim.trace import trace_dict

    rng = np.random.default_rng(7)
    base = mm.default_params()

    def vary(x):
        x = np.asarray(x)
        xb = np.broadcast_to(x, (3,) + x.shape)
        return xb * (1.0 + 0.01 * rng.standard_normal(xb.shape)) if x.dtype.kind == "f" else xb

    params_b = jax.tree_util.tree_map(vary, base)
    for changes in ({"integrator": "euler", "damping_rows": "vehicle"},
                    {"integrator": "rk4", "damping_rows": "all"}):
        opts = mm.default_options(t_end=3.0, output_every_s=0.5, **changes)
        ref = jax.jit(jax.vmap(functools.partial(simulate, opts=opts)))(params_b)
        samples, metrics = jax.jit(functools.partial(simulate_batch, opts=opts))(params_b)
        got = (trace_dict(samples), metrics)
        assert jax.tree_util.tree_structure(got) == jax.tree_util.tree_structure(ref)
        for (path, r), g in zip(jax.tree_util.tree_leaves_with_path(ref), jax.tree_util.tree_leaves(got)):
            assert g.shape == r.shape and g.dtype == r.dtype, (changes, jax.tree_util.keystr(path))
            np.testing.assert_allclose(np.asarray(g), np.asarray(r), rtol=1e-13, atol=1e-13,
                                       err_msg=f"{changes} {jax.tree_util.keystr(path)}")
