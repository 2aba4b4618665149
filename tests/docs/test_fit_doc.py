"""docs/fit.md's example runs as written (in a scratch folder with the package data linked),
shortened: one Adam iteration and one Gauss-Newton step on 200 s of the dive."""
from __future__ import annotations

import json
import os
import re
import shlex
from pathlib import Path

from mmauv_jax.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)
SHORT = ["--set", "fit.iterations=1", "--set", "fit.polish=1", "--set", "fit.window=[200.0, 400.0]"]


def test_the_fit_doc_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    (tmp_path / "mmauv_jax").symlink_to(ROOT / "mmauv_jax")
    ran = 0
    for lang, body in BLOCK.findall((ROOT / "docs" / "fit.md").read_text()):
        if lang == "toml" and body.startswith("# file: "):
            Path(body.split("\n", 1)[0][len("# file: "):].strip()).write_text(body)
        elif lang == "bash":
            for line in body.splitlines():
                argv = shlex.split(line)
                assert argv[0] == "mmauv", line
                if argv[1] == "fit":
                    argv += SHORT
                assert main(argv[1:]) == 0, line
                ran += 1
    assert ran == 3
    s = json.loads((tmp_path / "runs/fit_dives/summary.json").read_text())
    assert set(s["params"]) == {"vehicle.hd_a", "vehicle.battery_zero_cm"}
    assert set(s["held_out"]) == {"d012"}
    assert {"rms_pitch_deg", "rms_depth_m", "rms_zdot"} <= set(s["held_out"]["d012"]["after"])
    assert s["held_out"]["d012"]["baseline"]["rms_pitch_deg"] > 0
    assert os.path.getsize(tmp_path / "runs/fit_dives/fit.png") > 10_000
