"""Closed-loop stability map: linearise the sampled-data step at a trim, over surge speed.

The closed loop (plant + controllers, one step of `rollout.step`) is a map s_{k+1} = F(s_k) on
the state s = (P, r_bp,x, z, phi, theta, controller states); the north/east position and the yaw
angle are left out (they feed nothing back without a current), and so is the depth integrator
z_int when it feeds nothing back (kappa = 0 or a law without integral action): with a
proportional law it integrates the trim's depth offset for ever, so no fixed point would exist. A trim is a fixed point of F
during the holding phase (z_ref = 0), found by Newton's method on F(s) - s with the Jacobian
from `jax.jacfwd`, started from a simulated settle and continued along u_ref. The discrete
eigenvalues lambda of dF/ds give continuous-time exponents sigma = log(lambda) / dt; the largest
real part says whether the trim is stable, and its eigenvector says which mode goes unstable.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from mmauv_jax.config.loading import Config
from mmauv_jax.config.options import Options, Reference
from mmauv_jax.config.params import params_from_values
from mmauv_jax.control.controller import ControllerState
from mmauv_jax.control.depth import LAWS_WITH_INTEGRATOR
from mmauv_jax.model import mass
from mmauv_jax.model import state as st
from mmauv_jax.model.state import PlantState
from mmauv_jax.sim import rollout

# the study's names (its `mode` column) of PlantState's fields, in their order
PLANT_NAMES = ("P_p,x", "P_p,y", "P_p,z", "P_v,x", "P_v,y", "P_v,z", "H_x", "H_y", "H_z",
               "r_bp,x", "x_n", "y_n", "z", "phi", "theta", "psi")
_PLANT_LABEL = dict(zip(PlantState._fields, PLANT_NAMES))
# the heading loop's, actuator, sensor, manoeuvre and REMUS actuator states, the pvs
# autopilot's and the glide cycle's (None without them) are not part of the linearised
# pitch/heave map
CTRL_NAMES = tuple(n for n in ControllerState._fields
                   if n not in ("heading", "act", "sens", "man", "remus", "pvs", "glide"))
_KEEP = tuple(f for f in PlantState._fields if f not in ("x_n", "y_n", "psi"))


def _ctrl_keep(with_zint: bool) -> tuple:
    return tuple(n for n in CTRL_NAMES if n != "z_int" or with_zint)


def state_names(with_zint: bool) -> tuple:
    """Names of the reduced state's components."""
    return tuple(_PLANT_LABEL[f] for f in _KEEP) + _ctrl_keep(with_zint)


def _split(carry: rollout.Carry, with_zint: bool):
    return jnp.stack([getattr(carry.x, f) for f in _KEEP]
                     + [getattr(carry.cs, n) for n in _ctrl_keep(with_zint)])


def _merge(s, template: rollout.Carry, with_zint: bool) -> rollout.Carry:
    x = template.x._replace(**{f: s[j] for j, f in enumerate(_KEEP)})
    cs = template.cs._replace(**{n: s[len(_KEEP) + k] for k, n in enumerate(_ctrl_keep(with_zint))})
    return template._replace(x=x, cs=cs)


def _template(params, opts: Options):
    consts = rollout.prepare(params, opts)
    return consts, rollout.initial_carry(params, consts, opts)


def closed_loop_step(s, params, opts: Options, with_zint: bool):
    """F(s): one closed-loop step (controller at t = 0 of a z_ref = 0 hold) from reduced state s."""
    consts, template = _template(params, opts)
    nxt, _ = rollout.step(_merge(s, template, with_zint), params, consts, opts)
    return _split(nxt, with_zint)


def rest_state(params, opts: Options, with_zint: bool):
    """The reduced state of a vehicle at rest at the start of a run."""
    return _split(_template(params, opts)[1], with_zint)


def surge_speed(s, params, opts: Options, with_zint: bool):
    consts, template = _template(params, opts)
    x = _merge(s, template, with_zint).x
    return mass.velocities(consts.plant, st.momenta(x), x.r_px).nu1[0]


@functools.partial(jax.jit, static_argnums=(2, 3))
def settle(s0, params, opts: Options, with_zint: bool, n_steps):
    """(s after n_steps closed-loop steps from s0, |F(s) - s| there). n_steps is a runtime
    value: one program serves every settling time."""
    # n_steps + 1 steps keeping the last two states: the step appears once in the program
    def body(i, st):
        return st[1], closed_loop_step(st[1], params, opts, with_zint)

    s, nxt = jax.lax.fori_loop(0, n_steps + 1, body, (s0, s0))
    return s, jnp.linalg.norm(nxt - s)


@functools.partial(jax.jit, static_argnums=(2, 3, 4))
def newton_trim(s0, params, opts: Options, with_zint: bool, iters: int = 40):
    """Fixed point of F by Newton's method on F(s) - s.

    Returns (s, |F(s) - s|, dF/ds at s): the step Jacobian at the trim comes with the solve, so
    the map compiles one forward-mode program per actuation mode, not two.
    """
    F = lambda s: closed_loop_step(s, params, opts, with_zint)  # noqa: E731
    jac = jax.jacfwd(F)
    eye = jnp.eye(s0.shape[0], dtype=s0.dtype)

    def body(i, s):
        ds = jnp.linalg.lstsq(jac(s) - eye, s - F(s))[0]
        return s + ds

    s = jax.lax.fori_loop(0, iters, body, s0)
    return s, jnp.linalg.norm(F(s) - s), jac(s)


LATERAL = ("P_p,y", "P_v,y", "H_x", "H_z", "phi")


@dataclasses.dataclass(frozen=True)
class Linearisation:
    max_real: float  # largest real part of log(lambda)/dt of the longitudinal block, 1/s
    frequency: float  # imaginary part of that exponent, rad/s
    mode: str  # the three state names with the largest share of its eigenvector
    lateral_max_real: float  # the same for the lateral block (sway, roll, yaw), 1/s
    lateral_mode: str
    residual: float  # |F(s) - s| at the trim
    trim_theta_deg: float


def _dominant(J, names, dt):
    lam, vec = np.linalg.eig(np.asarray(J))
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma = np.log(lam.astype(complex)) / dt
    k = int(np.argmax(np.where(np.isfinite(sigma.real), sigma.real, -np.inf)))
    v = np.abs(vec[:, k])
    top = np.argsort(-v)[:3]
    return float(sigma[k].real), float(abs(sigma[k].imag)), ", ".join(names[i] for i in top)


def linearise(J, s, names, dt: float, residual: float) -> Linearisation:
    """Exponents of the step Jacobian J at the trim s, longitudinal and lateral blocks apart.

    At a symmetric trim (no roll, sway or yaw rate) the linearisation decouples into the
    longitudinal block (surge, heave, pitch, mass, depth, controllers) and the lateral block
    (sway, roll, yaw), which no controller acts on.
    """
    J = np.asarray(J)
    lat = [i for i, n in enumerate(names) if n in LATERAL]
    lon = [i for i, n in enumerate(names) if n not in LATERAL]
    re, im, mode = _dominant(J[np.ix_(lon, lon)], [names[i] for i in lon], dt)
    re_l, _, mode_l = _dominant(J[np.ix_(lat, lat)], [names[i] for i in lat], dt)
    return Linearisation(re, im, mode, re_l, mode_l, float(residual),
                         float(np.degrees(s[names.index("theta")])))


def stability_map(cfg: Config, u_values: Sequence[float], actuations: Sequence[str] = ("dp", "combined"),
                  settle_s: float = 200.0) -> pd.DataFrame:
    """Largest closed-loop exponent over u_ref for each actuation mode (holding at z_ref = 0).

    Returns one row per (actuation, u_ref): max_real [1/s], frequency [rad/s], mode, residual of
    the trim, trim pitch, and `trim_found` (Newton converged to a fixed point).
    """
    rows = []
    for actuation in actuations:
        s_prev, u_prev = None, None
        for u in u_values:
            params, opts, zi = _setup(cfg, actuation, float(u))
            names = state_names(zi)
            theta_i = names.index("theta")

            def solve(guess, params=params, opts=opts, zi=zi, theta_i=theta_i):
                if guess is None or not bool(jnp.all(jnp.isfinite(guess))):
                    return None
                s, res, jac = newton_trim(guess, params, opts, zi)
                ok = (bool(jnp.isfinite(res)) and float(res) < 1e-9 * (1.0 + float(jnp.linalg.norm(guess)))
                      and abs(float(s[theta_i])) < np.deg2rad(80.0))
                return (s, float(res), jac) if ok else None

            start, moved = settle(rest_state(params, opts, zi), params, opts, zi, int(round(settle_s / opts.dt)))
            settled = bool(jnp.all(jnp.isfinite(start))) and float(moved) < 1e-3
            # from the settled run where the trim is stable, else continued from the last trim
            found = solve(start) if settled else None
            if found is None and s_prev is not None:
                guess = s_prev
                for u_mid in np.linspace(u_prev, float(u), 9)[1:]:
                    p_mid, o_mid, _ = _setup(cfg, actuation, float(u_mid))
                    sol = solve(guess, p_mid, o_mid)
                    if sol is None:
                        break
                    guess = sol[0]
                found = solve(guess)
            if found is None:
                rows.append(dict(actuation=actuation, u_ref=float(u), trim_found=False,
                                 max_real=np.nan, frequency=np.nan, mode="",
                                 lateral_max_real=np.nan, lateral_mode="", residual=np.nan,
                                 trim_theta_deg=np.nan, trim_u=np.nan))
                continue
            s, res, jac = found
            s_prev, u_prev = s, float(u)
            lin = linearise(jac, s, names, opts.dt, res)
            rows.append(dict(actuation=actuation, u_ref=float(u), trim_found=True,
                             max_real=lin.max_real, frequency=lin.frequency, mode=lin.mode,
                             lateral_max_real=lin.lateral_max_real, lateral_mode=lin.lateral_mode,
                             residual=lin.residual, trim_theta_deg=lin.trim_theta_deg,
                             trim_u=float(surge_speed(s, params, opts, zi))))
    return pd.DataFrame(rows)


def _setup(cfg: Config, actuation: str, u: float):
    """Params (without divergence bounds: a frozen run would be a false fixed point), options
    and whether z_int is part of the state, for a z_ref = 0 hold at u_ref = u."""
    values = dict(cfg.values)
    values.update({"control.actuation": actuation, "control.u_ref": u, "scenario.z_step": 0.0})
    c2 = dataclasses.replace(cfg, values=values)
    opts = c2.options()
    resolved = dict(c2.resolved(), **{"scenario.max_speed": np.inf, "scenario.max_rate": np.inf,
                                      "scenario.max_pitch_deg": np.inf})
    params = params_from_values(resolved, opts.jnp_dtype)
    zi = (opts.depth_law in LAWS_WITH_INTEGRATOR and opts.reference == Reference.DEPTH_STEPS
          and float(resolved["control.kappa"]) > 0)
    return params, opts, zi
