"""Test setup: the CLI's JAX configuration (XLA:CPU options, float64) before any computation,
Agg backend, a small CPU footprint."""
import os

os.environ.setdefault("MPLBACKEND", "Agg")

import mmauv_jax  # noqa: E402

mmauv_jax.configure_jax()  # importing changes nothing; this sets what the CLI sets
