"""Importing mmauv_jax changes nothing in JAX's configuration; `configure_jax` does; a float64
run with JAX's 64-bit mode off is a ConfigError, not a silent float32 run (fresh processes: the
test process itself runs configured, by conftest.py)."""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from mmauv_jax.config.loading import config_from_dict
from mmauv_jax.sim.single import run_single
from mmauv_jax.xla.flags import BACKEND_OPTIONS, with_defaults
from mmauv_jax.xla.setup import X64_MESSAGE

ROOT = Path(__file__).resolve().parents[2]
USER_FLAGS = "--xla_force_host_platform_device_count=1"  # the user's own XLA_FLAGS


def _run(code: str, *args: str, flags: str = USER_FLAGS) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("JAX_ENABLE_X64", "MMAUV_XLA_DEFAULTS", "JAX_NUM_CPU_DEVICES")}
    env.update(XLA_FLAGS=flags, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


IMPORT_ALL = """
    import importlib, json, os, pkgutil
    import jax
    from jax._src import xla_bridge
    import mmauv_jax
    names = [m.name for m in pkgutil.walk_packages(mmauv_jax.__path__, "mmauv_jax.")
             if m.name != "mmauv_jax.cli.__main__"]  # that one runs the CLI
    for name in names:
        importlib.import_module(name)
    out = {"modules": names, "x64": jax.config.jax_enable_x64, "flags": os.environ.get("XLA_FLAGS"),
           "started": xla_bridge.backends_are_initialized()}
    mmauv_jax.configure_jax()
    out.update(x64_after=jax.config.jax_enable_x64, flags_after=os.environ.get("XLA_FLAGS"),
               started_after=xla_bridge.backends_are_initialized())
    print(json.dumps(out))
"""


def test_import_changes_nothing_and_configure_jax_sets_flags_and_x64():
    got = _run(IMPORT_ALL)
    assert "mmauv_jax.sim.batch" in got["modules"] and len(got["modules"]) > 30
    # every module imported: x64 still off, XLA_FLAGS as the user set it, no backend started
    assert got["x64"] is False
    assert got["flags"] == USER_FLAGS
    assert got["started"] is False
    # then the one call: the options added to the user's flags, 64-bit mode on, still no backend
    assert got["x64_after"] is True
    assert got["flags_after"] == with_defaults(USER_FLAGS) != USER_FLAGS
    assert all(setting in got["flags_after"] for _name, setting in BACKEND_OPTIONS)
    assert got["started_after"] is False


def test_the_cli_configures_jax_first():
    got = _run("""
        import contextlib, io, json, os
        import jax
        from jax._src import xla_bridge
        from mmauv_jax.cli.main import main
        with contextlib.redirect_stdout(io.StringIO()):
            code = main(["keys"])
        print(json.dumps({"code": code, "flags": os.environ.get("XLA_FLAGS"),
                          "x64": jax.config.jax_enable_x64,
                          "started": xla_bridge.backends_are_initialized()}))
    """)
    assert got == {"code": 0, "flags": with_defaults(USER_FLAGS), "x64": True, "started": False}


def test_configure_jax_after_the_first_computation_warns_and_leaves_the_flags():
    got = _run("""
        import json, os, warnings
        import jax, jax.numpy as jnp
        jnp.zeros(3).block_until_ready()  # the backend starts here
        import mmauv_jax
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mmauv_jax.configure_jax(cpu_devices=3)
        print(json.dumps({"warnings": [str(w.message) for w in caught
                                       if issubclass(w.category, RuntimeWarning)],
                          "flags": os.environ.get("XLA_FLAGS"), "x64": jax.config.jax_enable_x64,
                          "devices": len(jax.devices("cpu"))}))
    """, flags="")
    flags_warning, devices_warning = got["warnings"]
    assert "already started" in flags_warning and "XLA_FLAGS is left unchanged" in flags_warning
    assert "cpu_devices = 3" in devices_warning and "1 CPU device(s)" in devices_warning
    assert got["flags"] == "" and got["devices"] == 1
    assert got["x64"] is True  # 64-bit mode can still be turned on


FLOAT64_OFF = """
    import json, sys, tempfile
    from pathlib import Path
    import jax, jax.numpy as jnp
    import mmauv_jax as mm
    from mmauv_jax.config.loading import ConfigError, config_from_dict, load_config
    from mmauv_jax.sim import batch, rollout, single
    from mmauv_jax.sweep.run import run_sweep
    from mmauv_jax.tune import objective, optimise

    raw = json.loads(sys.argv[1])
    opts = mm.default_options(t_end=1.0, output_every_s=0.5)  # scenario.dtype = "float64"
    p = mm.default_params(jnp.float32)
    pb = batch.stack_params([p, p])
    out_dir = Path(tempfile.mkdtemp()) / "sweep"
    entry_points = {
        "simulate": lambda: rollout.simulate(p, opts),
        "jit(simulate)": lambda: jax.jit(rollout.simulate, static_argnums=1)(p, opts),
        "simulate_batch": lambda: rollout.simulate_batch(pb, opts),
        "batched_simulate": lambda: batch.batched_simulate(opts, 1),
        "simulate_jit": lambda: single.simulate_jit(opts),
        "run_single": lambda: mm.run_single(config_from_dict(raw)),
        "rollout_terms": lambda: objective.rollout_terms(p, opts),
        "run_tune": lambda: optimise.run_tune(load_config("tests/data/tune_tiny.toml"), progress=False),
        "run_sweep": lambda: run_sweep(config_from_dict(
            {**raw, "sweep": {"axes": {"control.u_ref": [1.0, 2.0]}}}), out_dir, progress=False),
    }
    errors = {}
    for name, call in entry_points.items():
        try:
            call()
            errors[name] = None
        except ConfigError as exc:
            errors[name] = str(exc)
    f32 = config_from_dict({**raw, "scenario": {**raw["scenario"], "dtype": "float32"}})
    trace, metrics = mm.run_single(f32)
    _, raw_metrics = single.simulate_jit(f32.options())(f32.params())
    print(json.dumps({"errors": errors, "sweep_dir_made": out_dir.exists(), "metrics": metrics,
                      "dtype": str(raw_metrics["final_z"].dtype),
                      "finite": bool(trace.notna().all().all())}))
"""


def test_float64_without_x64_is_a_config_error_and_float32_runs():
    raw = {"scenario": {"t_end": 20.0, "t_dive": 2.0, "t_rise": 12.0, "z_step": 2.0}}
    got = _run(FLOAT64_OFF, json.dumps(raw))
    assert X64_MESSAGE == ("scenario.dtype = 'float64' needs JAX's 64-bit mode: call "
                           "mmauv_jax.configure_jax() before the first computation, or set "
                           "scenario.dtype = 'float32'")
    for name, msg in got["errors"].items():
        assert msg == X64_MESSAGE, (name, msg)
    assert not got["sweep_dir_made"]  # refused before anything was written
    # float32 runs (in float32) and agrees with float64 (this process) to float32 rounding
    assert got["dtype"] == "float32" and got["finite"]
    ref = run_single(config_from_dict(raw))[1]
    m32 = got["metrics"]
    assert not m32["diverged"] and ref["max_abs_e_z"] > 0.1  # the vehicle dives
    for k in ("final_z", "max_abs_e_z", "max_abs_theta_deg", "rms_e_z"):
        np.testing.assert_allclose(m32[k], ref[k], rtol=1e-3, atol=1e-3, err_msg=k)
