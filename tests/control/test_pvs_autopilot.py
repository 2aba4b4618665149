"""PVS's depth-heading autopilot (control/pvs_autopilot.py) against PythonVehicleSimulator's own
outputs: the recorded inputs and states of tests/data/pvs_autopilot_law.npz (made by
tests/data/make_pvs_fixture_autopilot.py) fed into our laws, float64."""
from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.control import pvs_autopilot as pa

FIXTURE = Path(__file__).parent.parent / "data" / "pvs_autopilot_law.npz"


@pytest.fixture(scope="module")
def law():
    d = np.load(FIXTURE)
    meta = json.loads(str(d["meta"]))
    cols = {n: d["law"][:, i] for i, n in enumerate(meta["law_columns"])}
    return meta, cols


def _state(cols, suffix):
    depth = pa.PvsDepthState(*(jnp.asarray(cols[n + suffix]) for n in ("z_d", "z_int", "theta_int")))
    heading = pa.PvsHeadingState(*(jnp.asarray(cols[n + suffix]) for n in ("psi_d", "r_d", "a_d", "e_psi_int")))
    return depth, heading


def test_fixture_names_its_source_and_has_a_manoeuvre(law):
    meta, cols = law
    assert meta["commit"] == "c717e073d7a839dcb5956cf20c595132f1fa249a"
    assert "make_pvs_fixture_autopilot.py" in meta["command"]
    # the vectors cover the dive and the turn: the stern planes and the rudder both move
    assert np.ptp(cols["delta_s_c"]) > 0.1 and np.ptp(cols["delta_r_c"]) > 0.01


def test_depth_law_reproduces_pvs_outputs_and_state_update(law):
    meta, cols = law
    depth, _ = _state(cols, "_before")
    after, _ = _state(cols, "_after")
    step = jax.vmap(lambda z, th, w, q, s: pa.depth_step(z, th, w, q, meta["z_cmd"], s, pa.PVS_GAINS,
                                                         meta["dt"]))
    delta_s, _, z_d, nxt = step(*(jnp.asarray(cols[c]) for c in ("eta2", "eta4", "nu2", "nu4")), depth)
    np.testing.assert_allclose(delta_s, cols["delta_s_c"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(z_d, cols["z_d_after"], rtol=1e-12, atol=1e-12)
    for ours, theirs in zip(nxt, after):
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-12)


def test_heading_law_reproduces_pvs_outputs_and_state_update(law):
    meta, cols = law
    _, heading = _state(cols, "_before")
    _, after = _state(cols, "_after")
    psi_cmd = math.radians(meta["psi_cmd_deg"])
    step = jax.vmap(lambda psi, r, s: pa.heading_step(psi, r, psi_cmd, s, pa.PVS_GAINS, meta["dt"]))
    delta_r, psi_d, nxt = step(jnp.asarray(cols["eta5"]), jnp.asarray(cols["nu5"]), heading)
    np.testing.assert_allclose(delta_r, cols["delta_r_c"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(psi_d, cols["psi_d_before"], rtol=0, atol=0)
    for ours, theirs in zip(nxt, after):
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-12)


def test_sliding_mode_switches_to_sign_outside_the_boundary_layer():
    """|sigma| > phi_b: the switching term is K_sigma sign(sigma), and delta is continuous at it."""
    g = pa.PVS_GAINS
    zero = jnp.zeros(())
    s = pa.PvsHeadingState(zero, zero, zero, zero)
    # e_r = r for psi = psi_d = 0: sigma = r
    d_in, _, _ = pa.heading_step(zero, 0.5 * g.phi_b, 0.0, s, g, 0.02)
    d_edge, _, _ = pa.heading_step(zero, g.phi_b, 0.0, s, g, 0.02)
    d_out, _, _ = pa.heading_step(zero, 3.0 * g.phi_b, 0.0, s, g, 0.02)
    lin = lambda r: ((g.t_nomoto * (-2 * g.lam * r)) - g.k_d * r) / g.k_nomoto  # noqa: E731
    np.testing.assert_allclose(d_in, lin(0.5 * g.phi_b) - g.k_sigma * 0.5 / g.k_nomoto, rtol=1e-14)
    np.testing.assert_allclose(d_edge, lin(g.phi_b) - g.k_sigma / g.k_nomoto, rtol=1e-14)
    np.testing.assert_allclose(d_out, lin(3 * g.phi_b) - g.k_sigma / g.k_nomoto, rtol=1e-14)


REMUS = ["vehicle.preset=remus100"]
BOTH = ["control.depth_law=pvs", "control.heading_law=pvs"]


@pytest.mark.parametrize("sets, key", [
    (REMUS + ["control.depth_law=pvs"], "control.heading_law"),
    (REMUS + ["control.heading_law=pvs"], "control.depth_law"),
    (REMUS + BOTH + ["scenario.reference=pitch_sine"], "scenario.reference"),
    (["vehicle.rudder=true"] + BOTH, "vehicle.preset"),  # the thesis vehicle, even with a rudder
    (BOTH, "control.heading_law"),  # the thesis vehicle has no rudder
    (REMUS + BOTH + ["scenario.depth_cmd=1e5"], "scenario.depth_cmd"),
    (REMUS + BOTH + ["control.pvs_t_z=0"], "control.pvs_t_z"),
])
def test_bad_pvs_autopilot_input_exits_2_naming_the_key(tmp_path, capsys, sets, key):
    from mmauv_jax.cli.main import main

    args = ["simulate", "--check"] + [a for s in sets for a in ("--set", s)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "error" in err and key in err and "Traceback" not in err


def test_gain_keys_default_to_pvs_values_and_reach_the_law():
    from mmauv_jax.config.params import default_params, replace

    cp = default_params().control
    assert pa.pvs_gains(cp) == pytest.approx(pa.PVS_GAINS)
    zero = jnp.zeros(())
    s = pa.PvsDepthState(zero, zero, zero)
    g2 = pa.pvs_gains(replace(default_params(), **{"control.pvs_k_w": 2.0 * pa.PVS_GAINS.k_w}).control)
    # only the heave feedback differs: delta_s = ... + K_w w
    d1 = pa.depth_step(zero, zero, 0.1, zero, 0.0, s, pa.PVS_GAINS, 0.02)[0]
    d2 = pa.depth_step(zero, zero, 0.1, zero, 0.0, s, g2, 0.02)[0]
    np.testing.assert_allclose(d2 - d1, pa.PVS_GAINS.k_w * 0.1, rtol=1e-12)
