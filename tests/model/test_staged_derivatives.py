"""The written-out, staged derivative of the relative flow (eq 2.4): the same values as the plain
formula, bit for bit and in the same compiled program; the derivative equal to autodiff's (to
1e-13) and to central differences; the transposed derivative is a stage (a cond) in reverse mode."""
import re

import jax
import jax.numpy as jnp
import numpy as np

from mmauv_jax.model import hydrodynamics
from mmauv_jax.xla.stages import make_stage

RNG = np.random.default_rng(7)
N = 24


def _nu():
    x = RNG.normal(size=(3, N)) * np.array([[1.5], [0.3], [0.4]])
    x[:, 0] = 0.0  # at rest: U_r = 0
    x[:, 1] = (0.0, 0.3, 0.0)  # pure sideslip: |(u, w)| = 0, U_r > 0
    x[:, 2] = (1e-7, 0.2, -1e-7)  # |(u, w)|^2 below the guard
    return tuple(jnp.asarray(a) for a in x)


def _flow_plain(nu):
    return hydrodynamics._flow_parts(nu)[-1]


def _flow_staged(nu, k):
    return hydrodynamics.relative_flow(nu, make_stage(k >= 0))


def _rel(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    return max(float(jnp.max(jnp.abs(x - y)) / max(float(jnp.max(jnp.abs(y))), 1e-300))
               for x, y in zip(la, lb))


def _hlo(fn, *args):
    txt = jax.jit(fn, keep_unused=True).lower(*args).compile().as_text()
    txt = txt.split("\nFileNames")[0]  # the stack-frame tables name the Python functions
    return re.sub(r", metadata=\{[^}]*\}|, stack_frame_id=\d+", "", txt)


K0 = jnp.int32(0)


def test_values_and_forward_program_unchanged():
    nu = _nu()
    staged, plain = jax.jit(_flow_staged)(nu, K0), jax.jit(_flow_plain)(nu)
    for a, b in zip(staged, plain):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    # the custom derivative leaves the forward program as it was
    assert _hlo(lambda n, k: _flow_staged(n, k), nu, K0) == _hlo(lambda n, k: _flow_plain(n), nu, K0)


def test_flow_derivative_equals_autodiff():
    nu = _nu()
    t = tuple(jnp.asarray(RNG.normal(size=N)) for _ in range(3))
    ct = hydrodynamics.Flow(*(jnp.asarray(RNG.normal(size=N)) for _ in range(6)))
    jvp1 = jax.jit(lambda n, d, k: jax.jvp(lambda m: _flow_staged(m, k), (n,), (d,))[1])(nu, t, K0)
    jvp0 = jax.jvp(_flow_plain, (nu,), (t,))[1]
    assert _rel(jvp1, jvp0) < 1e-13
    vjp1 = jax.jit(lambda n, c, k: jax.vjp(lambda m: _flow_staged(m, k), n)[1](c))(nu, ct, K0)
    vjp0 = jax.vjp(_flow_plain, nu)[1](ct)
    assert _rel(vjp1, vjp0) < 1e-13
    # the guarded rows: zero derivative at rest, and only dU2, dcb, dsb in pure sideslip
    assert all(float(x[0]) == 0.0 for x in jvp1)
    assert float(jvp1.alpha[1]) == float(jvp1.ca[1]) == float(jvp1.sa[1]) == 0.0


def test_derivative_equals_central_differences():
    nu = _nu()
    w = hydrodynamics.Flow(*(jnp.asarray(RNG.normal(size=N)) for _ in range(6)))
    j = lambda n: sum(jnp.sum(a * b) for a, b in zip(_flow_staged(n, K0), w))  # noqa: E731
    g = jax.grad(j)(nu)
    h = 1e-6
    for i in range(3):
        for r in (3, 7, 11):  # regular rows (the guards are not differentiable at their edge)
            e = jnp.zeros(N).at[r].set(h)
            up = tuple(a + e if m == i else a for m, a in enumerate(nu))
            dn = tuple(a - e if m == i else a for m, a in enumerate(nu))
            fd = (j(up) - j(dn)) / (2 * h)
            assert abs(float(g[i][r]) - float(fd)) < 1e-7 * max(1.0, abs(float(fd)))


def test_transposed_derivative_is_a_stage():
    """Reverse mode evaluates the flow's adjoint as a cond (one unit XLA does not re-fuse);
    with `direct` there is none."""
    nu = _nu()
    ct = hydrodynamics.Flow(*(jnp.ones(N) for _ in range(6)))
    staged = jax.make_jaxpr(lambda n, k: jax.vjp(lambda m: _flow_staged(m, k), n)[1](ct))(nu, K0)
    plain = jax.make_jaxpr(lambda n: jax.vjp(hydrodynamics.relative_flow, n)[1](ct))(nu)
    assert "cond[" in str(staged) and "cond[" not in str(plain)
