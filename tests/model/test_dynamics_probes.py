"""The plant right-hand side against test vectors from an independent NumPy implementation.

tests/data/rhs_probes.json is a copy of ../shared/testdata/rhs_probes.json (made with the conventions
of DESIGN.md: Table 4.1-4.2 parameters, Cl_max = 1, thruster at CO, rail locking the mass in body
y/z, D = M(r) D* on all nine rows, no current). tests/data/rhs_probes_more.json is a copy of
../shared/testdata/rhs_probes_more.json, from the same implementation: an ocean current, post-stall
(alpha ~ 40 deg) and reverse-flow (alpha ~ 120 deg) angles of attack, and another vehicle (m_p = 4 kg,
m_v = 60 kg, CG aft and lower, neutrally buoyant); each of its probes lists the parameters that
differ from the defaults. Both have the variant with damping on the vehicle rows only.
nu' is compared to 1e-9 relative; the force parts one by one, so that a disagreement points at
its term.
"""
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mmauv_jax.config.loading import config_from_dict
from mmauv_jax.model import dynamics as dyn
from mmauv_jax.model import mass
from mmauv_jax.model import state as st

DATA = Path(__file__).parents[1] / "data"
PROBES = {f"{stem}-{i}": probe for stem in ("rhs_probes", "rhs_probes_more")
          for i, probe in enumerate(json.loads((DATA / f"{stem}.json").read_text())["probes"])}
# the names of rhs_probes_more.json's "params" as config keys
PARAM_KEYS = {"v_c_n": "environment.current_ned", "m_p": "vehicle.m_p", "m_v": "vehicle.m_v",
              "r_bg": "vehicle.r_bg", "neutral_buoyancy": "vehicle.neutral_buoyancy"}


def _params(probe):
    return config_from_dict({}).with_values(
        {PARAM_KEYS[k]: v for k, v in probe.get("params", {}).items()}).params()


def _setup(probe, vehicle_rows_only=False):
    c = dyn.plant_constants(_params(probe), vehicle_rows_only)
    i = probe["input"]
    nu, eta = i["nu"], i["eta"]
    x = dyn.state_from_velocities(c, tuple(nu[0:3]), tuple(nu[3:6]), tuple(nu[6:9]), i["r"][0], eta)
    x = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), x)
    u = dyn.Controls(tuple(i["tau_p"]), i["F_u"], i["delta"])
    return c, x, u


def _close(a, b, rtol=1e-9, atol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.max(np.abs(b)), 1.0)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=atol + rtol * scale)


@pytest.mark.parametrize("k", list(PROBES))
def test_momenta_and_mass_matrix(k):
    probe = PROBES[k]
    c, x, _ = _setup(probe)
    _close(st.momenta(x), probe["P"])
    vp = _params(probe).vehicle
    m = mass.mass_matrix(vp.m_v, vp.m_p, jnp.asarray(probe["input"]["r"]), vp.r_bg, c.added1, c.added2,
                         c.inertia)
    _close(m, probe["M"])
    # the structured solve inverts the full matrix
    vel = mass.velocities(c, st.momenta(x), x.r_px)
    _close(np.concatenate([vel.v_bp, vel.nu1, vel.nu2]), probe["input"]["nu"])


@pytest.mark.parametrize("k", list(PROBES))
def test_force_parts(k):
    probe = PROBES[k]
    c, x, u = _setup(probe)
    fr = dyn.plant_rhs(c, x, u).forces
    parts = probe["force_parts"]
    _close(fr.coriolis, parts["C"])
    _close(fr.restoring, parts["G"])
    _close(fr.damping, parts["D"])
    _close(fr.env, parts["env"])
    _close(fr.dp, parts["dp"])
    _close(fr.thrust, parts["thrust"])
    _close(fr.tau_p, parts["tau_p"])


@pytest.mark.parametrize("k", list(PROBES))
@pytest.mark.parametrize("rows", [False, True])
def test_state_derivative(k, rows):
    probe = PROBES[k]
    c, x, u = _setup(probe, rows)
    rates = dyn.plant_rhs(c, x, u)
    # the probe's state carries r_bp (3); ours carries r_bp,x only: r_bp' = v_bp on the rail
    xd18 = np.concatenate([np.asarray(st.momenta(rates.xdot), float), np.asarray(rates.vel.v_bp, float),
                           np.asarray(st.eta(rates.xdot), float)])
    _close(xd18, probe["xdot_vehicle_rows_damping" if rows else "xdot"])


@pytest.mark.parametrize("k", list(PROBES))
def test_velocity_derivative(k):
    probe = PROBES[k]
    c, x, u = _setup(probe)
    rates = dyn.plant_rhs(c, x, u)
    nud = mass.velocity_rates(c, x, rates.vel, st.momenta(rates.xdot))
    _close(nud, probe["nu_dot"])
    # the rail holds the mass: no acceleration across it
    assert abs(float(nud[1])) < 1e-12 and abs(float(nud[2])) < 1e-12
