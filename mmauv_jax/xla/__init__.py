"""XLA:CPU machinery: fusion barriers (stages), vectorisable transcendentals, XLA flags, host devices, the per-run constants loop."""
