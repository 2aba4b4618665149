"""The CLI keeps a user's trust: output folders are never overwritten silently, Ctrl-C stops a
sweep and says how to resume it, `mmauv keys` fits the terminal."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config import schema
from mmauv_jax.config.loading import describe_fields, key_rows

ROOT = Path(__file__).resolve().parents[2]


def _mmauv():
    exe = shutil.which("mmauv")
    return [exe] if exe else [sys.executable, "-m", "mmauv_jax.cli.main"]


# --- mmauv keys fits the terminal --------------------------------------------------------------

def test_keys_fits_100_columns_when_not_a_terminal():
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    res = subprocess.run(_mmauv() + ["keys"], capture_output=True, text=True, timeout=120, env=env,
                         cwd=ROOT)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert max(map(len, lines)) <= 100
    # every key starts a line of its own, and nothing of its meaning is lost in the wrapping
    starts = {ln.split()[0] for ln in lines if ln and not ln.startswith(" ")}
    assert {f.key for f in schema.FIELDS} <= starts
    words = " ".join(lines).split()
    text = " ".join(words)
    for r in key_rows():
        assert " ".join(r[4].split()) in text, r[0]


@pytest.mark.parametrize("width", [72, 80, 100, 132, 250])
def test_keys_wraps_to_the_terminal_width(width, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", str(width))
    assert main(["keys"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert max(map(len, lines)) <= width
    inline = lines[0].split() == ["key", "default", "unit", "allowed", "meaning"]
    if width != 132:  # the meaning column beside the others needs ~136 columns
        assert inline == (width > 132)
    if not inline:
        assert lines[1:3] == ["    allowed", "    meaning"] if width < 90 else lines[1] == "    meaning"
        i = next(i for i, ln in enumerate(lines) if ln.startswith("control.u_ref "))
        doc = schema.FIELD_BY_KEY["control.u_ref"].doc
        below = lines[i + 1:i + 3] if width < 90 else ["    allowed: [-20, 20]", lines[i + 1]]
        assert below == ["    allowed: [-20, 20]", textwrap.wrap(doc, width - 4, initial_indent="    ")[0]]


def test_describe_fields_takes_a_width():
    assert max(map(len, describe_fields("control", width=100).splitlines())) <= 100
    assert max(map(len, describe_fields("control", width=300).splitlines())) > 100
