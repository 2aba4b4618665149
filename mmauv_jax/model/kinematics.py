"""Rotations and vector helpers on 3-tuples of scalars (eq 2.2, 2.3, 2.9).

The step is written component-wise: a 3-vector is a tuple of three scalars (or of three (B,)
arrays under vmap). This keeps XLA from building tiny matrices and lets it fuse the whole step
(DESIGN.md "Numerics and speed"). The `stage` arguments are `xla.stages.make_stage` fusion
barriers: units that XLA computes once and does not re-fuse into every consumer.
"""
from __future__ import annotations

from typing import NamedTuple

from mmauv_jax.xla.stages import Stage, direct
from mmauv_jax.xla.vmath import sin_cos_many

Vec3 = tuple  # (x, y, z) of scalars


def cross(a: Vec3, b: Vec3) -> Vec3:
    """a x b = S(a) b (Fossen's Smtrx)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def cross_x(a, b: Vec3) -> Vec3:
    """(a, 0, 0) x b for a vector along x_b (the rail): (0, -a b_z, a b_y).

    The x-component is the Python literal 0.0, which XLA folds out of the sums it enters; a
    traced zero (0 * a) would cost a multiply per use, since x * 0 cannot be folded in floating
    point. Callers only add or subtract it.
    """
    return (0.0, -a * b[2], a * b[1])


def add(*vs: Vec3) -> Vec3:
    return tuple(sum(c) for c in zip(*vs))


def sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s, a: Vec3) -> Vec3:
    return (s * a[0], s * a[1], s * a[2])


def dot(a: Vec3, b: Vec3):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class Attitude(NamedTuple):
    """Sines and cosines of the Euler angles, computed once per evaluation."""

    sphi: object
    cphi: object
    sth: object
    cth: object
    spsi: object
    cpsi: object


def attitude(phi, theta, psi, stage: Stage = direct) -> Attitude:
    """Trig of (phi, theta, psi); `stage` (see `make_stage`) evaluates the three sin/cos
    polynomials as one unit."""
    (sphi, cphi), (sth, cth), (spsi, cpsi) = sin_cos_many((phi, theta, psi), stage)
    return Attitude(sphi, cphi, sth, cth, spsi, cpsi)


def body_to_ned(a: Attitude, v: Vec3) -> Vec3:
    """R_b^n v (eq 2.2, zyx convention)."""
    r11 = a.cpsi * a.cth
    r12 = -a.spsi * a.cphi + a.cpsi * a.sth * a.sphi
    r13 = a.spsi * a.sphi + a.cpsi * a.cphi * a.sth
    r21 = a.spsi * a.cth
    r22 = a.cpsi * a.cphi + a.sphi * a.sth * a.spsi
    r23 = -a.cpsi * a.sphi + a.sth * a.spsi * a.cphi
    r31 = -a.sth
    r32 = a.cth * a.sphi
    r33 = a.cth * a.cphi
    return (
        r11 * v[0] + r12 * v[1] + r13 * v[2],
        r21 * v[0] + r22 * v[1] + r23 * v[2],
        r31 * v[0] + r32 * v[1] + r33 * v[2],
    )


def ned_to_body(a: Attitude, v: Vec3) -> Vec3:
    """R_n^b v = (R_b^n)^T v (eq 2.3)."""
    r11 = a.cpsi * a.cth
    r12 = -a.spsi * a.cphi + a.cpsi * a.sth * a.sphi
    r13 = a.spsi * a.sphi + a.cpsi * a.cphi * a.sth
    r21 = a.spsi * a.cth
    r22 = a.cpsi * a.cphi + a.sphi * a.sth * a.spsi
    r23 = -a.cpsi * a.sphi + a.sth * a.spsi * a.cphi
    r31 = -a.sth
    r32 = a.cth * a.sphi
    r33 = a.cth * a.cphi
    return (
        r11 * v[0] + r21 * v[1] + r31 * v[2],
        r12 * v[0] + r22 * v[1] + r32 * v[2],
        r13 * v[0] + r23 * v[1] + r33 * v[2],
    )


def gravity_direction_body(a: Attitude) -> Vec3:
    """R_n^b [0, 0, 1]: the NED down axis seen in {b}."""
    return (-a.sth, a.cth * a.sphi, a.cth * a.cphi)


def euler_rates(a: Attitude, w: Vec3) -> Vec3:
    """T(Theta) nu_2: Euler angle rates from body rates (zyx, eq 2.9)."""
    p, q, r = w
    inv_cth = 1.0 / a.cth  # one division serves tan(theta) and 1/cos(theta)
    s = a.sphi * q + a.cphi * r
    phidot = p + s * (a.sth * inv_cth)
    thetadot = a.cphi * q - a.sphi * r
    psidot = s * inv_cth
    return (phidot, thetadot, psidot)
