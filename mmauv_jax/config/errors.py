"""`ConfigError`: the one error type for bad input (config files, `--set`, `Options`)."""
from __future__ import annotations


class ConfigError(ValueError):
    """A config value is unknown, of the wrong type or out of range."""
