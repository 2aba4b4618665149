"""`ConfigError`: the one error type for bad input (config files, `--set`, `Options`)."""
from __future__ import annotations

import contextlib
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A config value is unknown, of the wrong type or out of range."""


@contextlib.contextmanager
def naming_source(source: str | None):
    """Prefix a ConfigError raised inside with the config file(s) `source` ("a.toml: ...").

    Not for errors about the command line (`--set ...`), nor twice for one that names it already.
    """
    try:
        yield
    except ConfigError as exc:
        text = str(exc)
        if not source or text.startswith(("--set", f"{source}:")):
            raise
        raise ConfigError(f"{source}: {text}") from None


def show_value(value: Any, limit: int = 6) -> str:
    """A value as the user would write it, for messages: plain numbers and lists, never a NumPy
    repr (`array([...])`, `np.float64(...)`); a long list shortened with its length."""
    plain = value.tolist() if isinstance(value, (np.ndarray, np.generic)) else value
    if isinstance(plain, tuple):
        plain = list(plain)
    if isinstance(plain, list) and len(plain) > limit:
        head = ", ".join(repr(x) for x in plain[:3])
        tail = ", ".join(repr(x) for x in plain[-2:])
        return f"[{head}, ..., {tail}] ({len(plain)} values)"
    return repr(plain)


def show_bad(value: Any, bad: Any, of: str = "values") -> str:
    """The first value where `bad` (one flag per value of a sweep, or one flag) is true, and how many
    of them are bad: '-2.0 (1 of 2 values)'; the value itself for one flag."""
    bad = np.asarray(bad, dtype=bool)
    if bad.ndim == 0 or bad.size <= 1:
        return show_value(value)
    idx = np.unravel_index(int(np.argmax(bad)), bad.shape)
    arr = np.asarray(value)
    elem = arr[idx] if arr.shape[:bad.ndim] == bad.shape else value
    return f"{show_value(elem)} ({int(bad.sum())} of {bad.size} {of})"
