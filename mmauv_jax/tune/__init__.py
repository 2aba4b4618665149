"""Gain tuning: the [tune] table, the loss rollout, gradient descent and random search."""
