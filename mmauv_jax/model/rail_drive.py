"""Rail speed limit of the moving-mass drive: |v_bp,x| <= v_p,max.

A velocity clamp applied after each step, like the end stops (`dynamics.end_stop`): where the
mass would move faster than v_max, an internal impulse on the mass (P_v and H unchanged) sets
v_bp,x to +-v_max and leaves v_bp,y/z as they are (J_yz = -B_yz^-1 B_yz,x J_x,
J_x = dv / (B_xx - B_x,yz B_yz^-1 B_yz,x), as the end stop). It models a speed-governed drive
(lead screw, back-EMF-limited motor): the limit holds exactly on every step (DESIGN.md).

`smooth` (tuning only, DESIGN.md choice 17): the clamp becomes `soft_clip`, a softplus corner
of width SOFT_WIDTH v_max, so that a speed-limited mass still passes a gradient; a clamp applied
every step must be the identity well below the limit (the smooth saturation of eq 4.39 would
damp the mass at every speed), which the softplus form is to exp(-(v_max - |v|)/width).
"""
from __future__ import annotations

import jax.numpy as jnp

from mmauv_jax.model import mass
from mmauv_jax.model import state as st
from mmauv_jax.model.state import PlantState
from mmauv_jax.xla.stages import Stage, direct

SOFT_WIDTH = 0.02  # of v_max: the corner of `soft_clip`


def soft_clip(v, v_max):
    """v - w softplus((v - v_max)/w) + w softplus((-v - v_max)/w), w = SOFT_WIDTH v_max: a clip
    to [-v_max, v_max] with smooth corners (the identity where v_max is inf), m/s."""
    finite = jnp.isfinite(v_max)
    lim = jnp.where(finite, v_max, 1.0)  # finite operands in both branches: finite gradients
    w = SOFT_WIDTH * lim
    soft = v - w * jnp.logaddexp(0.0, (v - lim) / w) + w * jnp.logaddexp(0.0, (-v - lim) / w)
    return jnp.where(finite, soft, v)


def speed_clamp(c, x: PlantState, v_max, stage: Stage = direct, smooth: bool = False) -> PlantState:
    """x with the mass's rail velocity clamped to [-v_max, v_max] by an internal impulse
    (`soft_clip` with `smooth`)."""
    vel = mass.velocities(c, st.momenta(x), x.r_px)
    vx = vel.v_bp[0]
    dv = (soft_clip(vx, v_max) if smooth else jnp.clip(vx, -v_max, v_max)) - vx

    def impulse():
        b = mass.rail_compliance(c, x.r_px)
        inv_det = 1.0 / (b[1][1] * b[2][2] - b[1][2] * b[2][1])
        sy = (b[2][2] * b[1][0] - b[1][2] * b[2][0]) * inv_det
        sz = (-b[2][1] * b[1][0] + b[1][1] * b[2][0]) * inv_det
        beff = b[0][0] - b[0][1] * sy - b[0][2] * sz
        jx = dv / beff
        return jx, sy * jx, sz * jx

    jx, jy, jz = stage(impulse)
    return x._replace(P_px=x.P_px + jx, P_py=x.P_py - jy, P_pz=x.P_pz - jz)
