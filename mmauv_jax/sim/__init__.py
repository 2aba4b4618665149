"""Simulation: the sampled-data step, integrators, the time loop, online metrics and batching."""
