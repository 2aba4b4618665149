"""Mass model: box inertia (eq 2.24-2.27), M(r_bp) (eq 2.16-2.22), momenta P = M nu (eq 2.28-2.29)
and velocities nu = M^-1 P (eq 2.34) by a structured solve.

The mass rides a rail along x_b (DESIGN.md), so the velocities come from the constant 6x6
vehicle system K (factored once per parameter set, `velocity_solve_constants`) instead of a 9x9
solve:
    [[m_v I + A11, -m_v S(r_bg)], [m_v S(r_bg), I_b + A22]] [nu1; nu2] = [P_v - P_p; H - r x P_p],
    v_bp = P_p / m_p - nu1 + r x nu2.
Vectors and matrices are tuples of scalars (nested for matrices): under vmap each entry is a
contiguous (B,) array.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp

from mmauv_jax.model.kinematics import add, cross, cross_x, scale, sub
from mmauv_jax.model.state import PlantState, mass_momentum
from mmauv_jax.xla.stages import Stage, direct

if TYPE_CHECKING:  # annotations only: dynamics (which defines Plant) imports this module
    from mmauv_jax.model.dynamics import Plant


def box_inertia(m_v, length, width, height):
    """(I_xx, I_yy, I_zz) of eq 2.25-2.27 as printed (I_xx uses b^2 + l^2)."""
    return (
        m_v * (width**2 + length**2) / 12.0,
        m_v * (length**2 + height**2) / 12.0,
        m_v * (height**2 + width**2) / 12.0,
    )


def skew(v):
    """S(v) of eq 2.5 as a 3x3 array (only used outside the time loop)."""
    return jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]], dtype=v.dtype)


def vehicle_block(m_v, r_bg, added1, added2, inertia):
    """The constant 6x6 matrix K of the structured solve (eq 2.17 without the mass; module
    docstring)."""
    dtype = r_bg.dtype
    eye = jnp.eye(3, dtype=dtype)
    s = skew(r_bg)
    a11 = m_v * eye + jnp.diag(jnp.stack(added1))
    a22 = jnp.diag(jnp.stack(inertia)) + jnp.diag(jnp.stack(added2))
    return jnp.block([[a11, -m_v * s], [m_v * s, a22]])


def mass_matrix(m_v, m_p, r_bp, r_bg, added1, added2, inertia):
    """Full 9x9 M(r_bp) of eq 2.17 (for tests and analysis, never in the time loop)."""
    dtype = r_bg.dtype
    eye = jnp.eye(3, dtype=dtype)
    sp, sg = skew(r_bp), skew(r_bg)
    a11 = jnp.diag(jnp.stack(added1))
    a22 = jnp.diag(jnp.stack(added2))
    ib = jnp.diag(jnp.stack(inertia))
    return jnp.block([
        [m_p * eye, m_p * eye, -m_p * sp],
        [m_p * eye, (m_v + m_p) * eye + a11, -m_p * sp - m_v * sg],
        [m_p * sp, m_p * sp + m_v * sg, ib - m_p * sp @ sp + a22],
    ])


def _mat_mul(a, b):
    """Product of two nested-tuple matrices (n x k)(k x m)."""
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0])))
                 for i in range(len(a)))


def _mat_sub(a, b):
    return tuple(tuple(x - y for x, y in zip(ra, rb)) for ra, rb in zip(a, b))


def _mat3_inv(a):
    """3x3 inverse by the adjugate (nested tuples)."""
    c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1]
    c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2]
    c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0]
    inv_det = 1.0 / (a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02)
    return (
        (c00 * inv_det, (a[0][2] * a[2][1] - a[0][1] * a[2][2]) * inv_det,
         (a[0][1] * a[1][2] - a[0][2] * a[1][1]) * inv_det),
        (c01 * inv_det, (a[0][0] * a[2][2] - a[0][2] * a[2][0]) * inv_det,
         (a[0][2] * a[1][0] - a[0][0] * a[1][2]) * inv_det),
        (c02 * inv_det, (a[0][1] * a[2][0] - a[0][0] * a[2][1]) * inv_det,
         (a[0][0] * a[1][1] - a[0][1] * a[1][0]) * inv_det),
    )


def _skew_tuple(v):
    """S(v) of eq 2.5 as nested tuples (v x w = S(v) w)."""
    return ((0.0, -v[2], v[1]), (v[2], 0.0, -v[0]), (-v[1], v[0], 0.0))


def vehicle_block_inverse(m_v, r_bg, added1, added2, inertia, stage: Stage = direct):
    """K^-1 of the constant 6x6 K = [[A, -m_v S], [m_v S, J]] (eq 2.17 without the mass; module
    docstring), nested tuples.

    A = m_v I + diag(added1) and J = diag(inertia + added2) are diagonal, so the block inverse
    needs only the 3x3 Schur complement Sc = J + m_v^2 S A^-1 S (S = S(r_bg)):
    K^-1 = [[A^-1 - m_v^2 A^-1 S Sc^-1 S A^-1, m_v A^-1 S Sc^-1], [-m_v Sc^-1 S A^-1, Sc^-1]].
    Written out on scalars: a few fused kernels, where `jnp.linalg.inv` of a batch of (6, 6)
    matrices compiled an LU loop and its triangular solves (compile time), and indexing its
    (B, 6, 6) result in the time loop read strided memory (run time).
    `stage` (stages.make_stage) evaluates each product once: every entry of K^-1 and of the
    rail compliance is a chain through S A^-1 S, Sc^-1 and the off-diagonal blocks, which XLA
    otherwise copies into the fusion of each of the 63 entries.
    """
    a_inv = tuple(1.0 / (m_v + a) for a in added1)
    s = _skew_tuple(r_bg)
    a_inv_s = tuple(tuple(a_inv[i] * s[i][j] for j in range(3)) for i in range(3))  # A^-1 S
    s_a_inv = tuple(tuple(s[i][j] * a_inv[j] for j in range(3)) for i in range(3))  # S A^-1
    sas = stage(lambda: _mat_mul(s, a_inv_s))
    sc = tuple(tuple((inertia[i] + added2[i] if i == j else 0.0) + m_v * m_v * sas[i][j]
                     for j in range(3)) for i in range(3))
    q22 = stage(lambda: _mat3_inv(sc))
    q12, q21 = stage(lambda: (
        tuple(tuple(m_v * x for x in row) for row in _mat_mul(a_inv_s, q22)),
        tuple(tuple(-m_v * x for x in row) for row in _mat_mul(q22, s_a_inv))))
    corr = stage(lambda: _mat_mul(q12, s_a_inv))  # m_v A^-1 S Sc^-1 S A^-1
    q11 = tuple(tuple((a_inv[i] if i == j else 0.0) - m_v * corr[i][j] for j in range(3))
                for i in range(3))
    return q11, q12, q21, q22


def velocity_solve_constants(m_v, m_p, r_bg, added1, added2, inertia, stage: Stage = direct):
    """(K^-1 as a 6x6 nested tuple, (B0, B1, B2)) for eq 2.34 by the structured solve: the rail
    compliance is B(r_x) = B0 + r_x B1 + r_x^2 B2 (3x3 nested tuples). `stage` is passed to
    `vehicle_block_inverse`."""
    q11, q12, q21, q22 = vehicle_block_inverse(m_v, r_bg, added1, added2, inertia, stage)
    kinv = tuple(a + b for a, b in zip(q11, q12)) + tuple(a + b for a, b in zip(q21, q22))
    # B(r) = I/m_p + [I, -S(r)] K^-1 [I; S(r)] with S(r) = r_x E, E = S(e_x)
    e = _skew_tuple((1.0, 0.0, 0.0))
    b0 = tuple(tuple((1.0 / m_p if i == j else 0.0) + q11[i][j] for j in range(3))
               for i in range(3))
    b1 = _mat_sub(_mat_mul(q12, e), _mat_mul(e, q21))
    b2 = tuple(tuple(-x for x in row) for row in _mat_mul(_mat_mul(e, q22), e))
    return kinv, (b0, b1, b2)


def _kinv_apply(k, a):
    return tuple(sum(k[i][j] * a[j] for j in range(6)) for i in range(6))


def rail_compliance(c: Plant, r_x):
    """B(r_x) = d v_bp / d P_p of eq 2.34 (inverse effective mass of the point mass), 3x3 nested
    tuple."""
    b0, b1, b2 = c.bpoly
    r2 = r_x * r_x
    return tuple(tuple(b0[i][j] + r_x * b1[i][j] + r2 * b2[i][j] for j in range(3)) for i in range(3))


class Velocities(NamedTuple):
    """nu of eq 2.34, split as in eq 2.28: each a 3-tuple of () per run."""

    v_bp: tuple  # point-mass velocity relative to the hull, {b}, m/s
    nu1: tuple  # (u, v, w), m/s
    nu2: tuple  # (p, q, r), rad/s


def velocities(c: Plant, P, r_x) -> Velocities:
    """nu = M(r_bp)^-1 P (eq 2.34) by the structured solve; P is a 9-tuple."""
    pp, pv, h = P[0:3], P[3:6], P[6:9]
    rhs = sub(pv, pp) + sub(h, cross_x(r_x, pp))
    nuv = _kinv_apply(c.kinv, rhs)
    nu1, nu2 = nuv[0:3], nuv[3:6]
    v_bp = add(sub(scale(c.inv_m_p, pp), nu1), cross_x(r_x, nu2))
    return Velocities(v_bp, nu1, nu2)


def momenta(c: Plant, v_bp, nu1, nu2, r_x):
    """P = M(r_bp) nu (eq 2.28), written out by blocks of eq 2.17; returns a 9-tuple."""
    m_p, m_v = c.m_p, c.m_v
    pp = scale(m_p, sub(add(v_bp, nu1), cross_x(r_x, nu2)))
    pv = add(pp, scale(m_v, nu1), tuple(a * n for a, n in zip(c.added1, nu1)),
             scale(-m_v, cross(c.r_bg, nu2)))
    h = add(cross_x(r_x, pp), scale(m_v, cross(c.r_bg, nu1)),
            tuple((i + a) * n for i, a, n in zip(c.inertia, c.added2, nu2)))
    return pp + pv + h


def velocity_rates(c: Plant, x: PlantState, vel: Velocities, Pdot):
    """nu' = d/dt M(r)^-1 P for a given P' (eq 2.34 differentiated, with r' = (v_bp,x, 0, 0))."""
    r_x = x.r_px
    pp = mass_momentum(x)
    ppd, pvd, hd = Pdot[0:3], Pdot[3:6], Pdot[6:9]
    rd = vel.v_bp[0]
    rhs = sub(pvd, ppd) + sub(hd, add(cross_x(rd, pp), cross_x(r_x, ppd)))
    nuvd = _kinv_apply(c.kinv, rhs)
    nu1d, nu2d = nuvd[0:3], nuvd[3:6]
    vd = add(sub(scale(c.inv_m_p, ppd), nu1d), cross_x(rd, vel.nu2), cross_x(r_x, nu2d))
    return vd + nu1d + nu2d
