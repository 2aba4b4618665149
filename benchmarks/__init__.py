"""Benchmarks of mmauv_jax (scripts); a package so that the tests import serial_numpy."""
