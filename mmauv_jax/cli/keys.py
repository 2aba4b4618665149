"""`mmauv keys [--section NAME]`: every config key with its default, unit and range."""
from __future__ import annotations


def cmd_keys(args) -> int:
    from mmauv_jax.config import schema
    from mmauv_jax.config.loading import describe_fields

    section = getattr(args, "section", None)
    print(describe_fields(section))
    n = sum(1 for f in schema.FIELDS if section in (None, f.section))
    print(f"keys: {n} key(s){' in [' + section + ']' if section else ''}; set them in a TOML table "
          "of that name or with --set section.key=value")
    return 0
