"""`mmauv keys`: every config key with its default, unit and range."""
from __future__ import annotations


def cmd_keys(args) -> int:
    from mmauv_jax.config.loading import describe_fields

    print(describe_fields())
    return 0
