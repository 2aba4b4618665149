"""The float32 path (`scenario.dtype = "float32"`): computed in float32 throughout, and equal to
the float64 run to 1e-4 of each channel's range over a 60 s dive (float32 rounding, eps 6e-8,
accumulated over 6000 steps)."""
import jax
import numpy as np

from mmauv_jax import load_config, simulate_jit

SHORT = ["scenario.t_end=60", "scenario.t_dive=5", "scenario.t_rise=40", "scenario.output_every_s=1"]
CHANNELS = ["x_n", "z", "e_z", "theta_deg", "u", "w", "q", "r_px", "delta_dp_deg", "z_int"]
RTOL = 1e-4


def _run(dtype):
    cfg = load_config(None, SHORT + [f'scenario.dtype="{dtype}"'])
    return jax.device_get(simulate_jit(cfg.options())(cfg.params()))


def test_float32_run_agrees_with_float64():
    t64, m64 = _run("float64")
    t32, m32 = _run("float32")
    floats = [v for v in jax.tree_util.tree_leaves((t32, m32)) if np.asarray(v).dtype.kind == "f"]
    assert floats and {np.asarray(v).dtype for v in floats} == {np.dtype(np.float32)}
    assert not m32["diverged"] and not m64["diverged"]
    for ch in CHANNELS:
        a, b = np.asarray(t32[ch], np.float64), np.asarray(t64[ch])
        scale = np.max(np.abs(b))
        err = np.max(np.abs(a - b))
        assert err <= RTOL * scale, f"{ch}: float32 differs by {err:.3g} (range {scale:.3g})"
    # and it is a float32 run, not float64 in disguise
    assert np.max(np.abs(np.asarray(t32["theta_deg"], np.float64) - t64["theta_deg"])) > 1e-9
    for k in ("rms_e_z", "max_abs_e_z", "final_z", "mean_thrust"):
        assert abs(float(m32[k]) - float(m64[k])) <= RTOL * abs(float(m64[k])), k
