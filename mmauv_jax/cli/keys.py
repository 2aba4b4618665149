"""`mmauv keys [--section NAME] [--preset NAME]`: every config key with its default, unit and range,
or one vehicle preset's table of keys as TOML."""
from __future__ import annotations


def cmd_keys(args) -> int:
    from mmauv_jax.config import schema
    from mmauv_jax.config.loading import describe_fields

    preset = getattr(args, "preset", None)
    if preset is not None:
        from mmauv_jax.config import presets
        from mmauv_jax.config.options import check_choice

        name = check_choice("vehicle.preset", preset).value
        print(f"# vehicle.preset = {name!r}: copy into a config and edit (mmauv keys explains each key)")
        if presets.AUTOPILOT[name]:
            print("# [control] depth_law, heading_law: the preset's own autopilot (PVS's depth-heading\n"
                  "# autopilot, stern planes and rudder to scenario.depth_cmd and heading_cmd_deg), the\n"
                  "# default of a config that sets neither law and flies actuation \"dp\" on the\n"
                  "# \"depth_steps\" reference. For the thesis's laws (e.g. with a moving mass) set\n"
                  "# depth_law = \"pi_sat\" and heading_law = \"none\".")
        print(presets.preset_toml(name), end="")
        return 0
    section = getattr(args, "section", None)
    print(describe_fields(section))
    n = sum(1 for f in schema.FIELDS if section in (None, f.section))
    import shutil
    import textwrap

    print(textwrap.fill(f"keys: {n} key(s){' in [' + section + ']' if section else ''}; set them in "
                        "a TOML table of that name or with --set section.key=value",
                        shutil.get_terminal_size((100, 24)).columns, break_on_hyphens=False))
    return 0
