"""The step's transcendental work in the compiled (batched) simulate. A failure here is a speed
regression, not wrong physics: the values are checked elsewhere (tests/xla/test_vmath.py).

* libm calls: XLA:CPU lowers float64 sine, cosine, tan and atan2 to scalar libm calls; the step
  computes them with `mmauv_jax.xla.vmath` (polynomials in plain arithmetic), so none of those
  ops may appear in the time-step loop.
* duplication: XLA:CPU fuses an elementwise producer into every consumer kernel, so without
  `stages.make_stage` one sin(theta) is evaluated once per consumer. Each `vmath.sin_cos` leaves
  exactly one `floor` (its quadrant) per evaluation, so the floor count is the number of sin/cos
  evaluations per step: phi, theta, psi (3), tan of the mass reference (1), sin/cos of theta_d in
  the explicit plane law (1). The multiply count bounds everything else.

The remaining transcendentals are square roots: |(u, w)| and 1/U_r (sqrt, rsqrt) for the
relative flow, sqrt(1 - x^2) of the asin in theta_max, and U_r of the trace channel (in the
branch that records a sample, once per output_every_s). In the whole module, libm trig is
left only in the per-run constants (two atan2: theta_max of the mass and the phase of eq 3.33),
and the step exists once: the samples are the step's own observations (`rollout._time_loop`), so
the module has the step's 5 sin/cos evaluations and no second copy of measurement and controller.
"""
import functools

import jax
import jax.numpy as jnp
import pytest

from mmauv_jax.config.options import default_options
from mmauv_jax.config.params import default_params
from mmauv_jax.sim.rollout import simulate_batch
from mmauv_jax.xla import hlo_ops

pytestmark = pytest.mark.compiler_structure

STEP_BOUND = {"sqrt": 3, "rsqrt": 1}  # the only transcendentals left in the step loop
SIN_COS_PER_STEP = 5
STEP_MULTIPLY_BOUND = 780
# whole module: the step (5 sin/cos) and the per-run constants
MODULE_BOUND = {"atan2": 2, "sqrt": 9, "rsqrt": 2}


def changed(detail):
    return f"compile structure changed: {detail}. This is a speed regression, not wrong physics."


@pytest.fixture(scope="module")
def compiled_text():
    opts = default_options(t_end=2.0)
    params = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (4,) + x.shape), default_params())
    fn = jax.jit(functools.partial(simulate_batch, opts=opts))  # what batch.py compiles
    return fn.lower(params).compile().as_text()


@pytest.fixture(scope="module")
def step_counts(compiled_text):
    return hlo_ops.step_loop_counts(compiled_text)


def test_step_loop_has_no_libm_transcendentals(step_counts):
    found = hlo_ops.transcendentals(step_counts)
    assert step_counts["multiply"] > 100, changed("time-step loop not found in the compiled simulate")
    extra = set(found) - set(STEP_BOUND)
    assert not extra, changed(f"libm transcendentals in the step loop (use mmauv_jax.xla.vmath): {found}")
    for op, bound in STEP_BOUND.items():
        assert step_counts[op] <= bound, changed(f"step loop has {step_counts[op]} {op} ops (bound {bound})")


def test_step_loop_evaluates_each_sin_cos_once(step_counts):
    assert step_counts["floor"] == SIN_COS_PER_STEP, changed(
        f"{step_counts['floor']} sin/cos evaluations per step, expected {SIN_COS_PER_STEP}: "
        "a stage was removed (duplication) or simplified away")
    assert step_counts["multiply"] <= STEP_MULTIPLY_BOUND, changed(
        f"{step_counts['multiply']} multiplies per step (bound {STEP_MULTIPLY_BOUND}): duplicated work?")


def test_module_transcendentals_only_in_the_per_run_constants(compiled_text):
    counts = hlo_ops.module_counts(compiled_text)
    found = hlo_ops.transcendentals(counts)
    extra = set(found) - set(MODULE_BOUND)
    assert not extra, changed(f"unexpected transcendentals in the module: {found}")
    for op, bound in MODULE_BOUND.items():
        assert counts[op] <= bound, changed(f"module has {counts[op]} {op} ops (bound {bound}): {found}")
    assert counts["floor"] == SIN_COS_PER_STEP, changed(
        f"{counts['floor']} sin/cos evaluations in the module: a second copy of the step?")
    assert counts["while"] == 3, changed(f"{counts['while']} loops: expected the sample and step scans "
                                         "and the loop over runs of the per-run constants")
