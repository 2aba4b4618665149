"""The plant state: 16 named scalars, the momenta P (eq 2.28-2.29), the mass's rail position r_bp,x
and the pose eta (eq 2.36).

A module of its own (not in dynamics.py) because the mass model, the right-hand side, the
controller, the rollout and the studies all read the state: they import its names, not the
physics. The field order is the leaf order of every compiled program; only this module reads the
state by position (`mass_momentum`, `vehicle_momentum`, `angular_momentum`, `momenta`, `eta`,
`from_parts`). Every field is () for one run and (B,) in a batch (`rollout.simulate_batch`).
"""
from __future__ import annotations

from typing import NamedTuple

import jax


class PlantState(NamedTuple):
    """State x of the plant. Its time derivative (`dynamics.Rates.xdot`) is a PlantState too,
    each field in the unit below per second."""

    P_px: jax.Array  # () per run, kg m/s: momentum of the point mass P_p, {b}, x
    P_py: jax.Array  # () per run, kg m/s
    P_pz: jax.Array  # () per run, kg m/s
    P_vx: jax.Array  # () per run, kg m/s: momentum of hull, mass and added mass P_v, {b}, x
    P_vy: jax.Array  # () per run, kg m/s
    P_vz: jax.Array  # () per run, kg m/s
    H_x: jax.Array  # () per run, kg m^2/s: angular momentum H about CO, {b}, x
    H_y: jax.Array  # () per run, kg m^2/s
    H_z: jax.Array  # () per run, kg m^2/s
    r_px: jax.Array  # () per run, m: position of the mass on the rail, r_bp,x
    x_n: jax.Array  # () per run, m: north position of CO
    y_n: jax.Array  # () per run, m: east
    z: jax.Array  # () per run, m: depth (down positive)
    phi: jax.Array  # () per run, rad: roll
    theta: jax.Array  # () per run, rad: pitch
    psi: jax.Array  # () per run, rad: yaw


def mass_momentum(x: PlantState) -> tuple:
    """P_p, a 3-tuple, kg m/s."""
    return x[0:3]


def vehicle_momentum(x: PlantState) -> tuple:
    """P_v, a 3-tuple, kg m/s."""
    return x[3:6]


def angular_momentum(x: PlantState) -> tuple:
    """H, a 3-tuple, kg m^2/s."""
    return x[6:9]


def momenta(x: PlantState) -> tuple:
    """P = (P_p, P_v, H), the 9-tuple of eq 2.28."""
    return x[0:9]


def eta(x: PlantState) -> tuple:
    """eta = (x_n, y_n, z, phi, theta, psi), a 6-tuple, m and rad."""
    return x[10:16]


def from_parts(P, r_px, eta6) -> PlantState:
    """The state of the 9 momenta P, the rail position and the 6 pose components."""
    return PlantState(*P, r_px, *eta6)


def tree_axpy(a, x, y):
    """y + a x, leaf by leaf (x and y of the same tree, e.g. a PlantState and its rate)."""
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)
