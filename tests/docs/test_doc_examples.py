"""The README's and the user guide's examples run as written (issue 16), on short horizons.

In a scratch folder that looks like the repository root (sweeps/ and tests/data/ linked, and
runs/baseline_speed made by a short main job), the guide's blocks run in order: ```toml blocks
that start with `# file: NAME` are written to NAME, ```bash lines `mmauv ...` go through the CLI
with `--set scenario.t_end=20` (tune: its own 20 s config, with --method random), ```python
blocks are executed. The
README's python block then runs in the same folder. ```text blocks are not run (a multi-host
launch needs several processes).
"""
from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest

from mmauv_jax.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)
SHORT = ["--set", "scenario.t_end=20"]


def blocks(path: Path):
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(path.read_text())]


def run_cli(line: str) -> None:
    argv = shlex.split(line.replace("\\\n", " "))
    assert argv[0] == "mmauv", line
    argv = argv[1:]
    if argv[0] in ("simulate", "sweep") and "--check" not in argv:
        argv += SHORT
    if argv[0] == "tune":  # the gradient path compiles for ~1.5 min: tests/tune runs it; here the
        argv += ["--method", "random"]  # same command with the random-search baseline (seconds)
    assert main(argv) == 0, line


def run_python(code: str, where: str) -> None:
    exec(compile(code, where, "exec"), {"__name__": "__doc_example__"})


@pytest.fixture(scope="module")
def repo_like(tmp_path_factory):
    """A scratch 'repository root' with a short main job in runs/baseline_speed."""
    d = tmp_path_factory.mktemp("docs")
    (d / "sweeps").symlink_to(ROOT / "sweeps")
    (d / "tests").mkdir()
    (d / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    old = os.getcwd()
    os.chdir(d)
    try:
        assert main(["sweep", "sweeps/baseline_speed.toml", "--out", "runs/baseline_speed", *SHORT,
                     "--set", "sweep.axes.control.u_ref=[0.8, 1.0, 1.2, 1.4]"]) == 0
        yield d
    finally:
        os.chdir(old)


def test_the_guide_examples_run(repo_like, monkeypatch, capsys):
    monkeypatch.chdir(repo_like)
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    ran = {"toml": 0, "bash": 0, "python": 0}
    for lang, body in blocks(ROOT / "docs" / "guide.md"):
        if lang == "toml" and body.startswith("# file: "):
            name = body.split("\n", 1)[0][len("# file: "):].strip()
            Path(name).write_text(body)
        elif lang == "bash":
            for line in body.replace("\\\n", " ").splitlines():
                if line.strip():
                    run_cli(line.strip())
        elif lang == "python":
            run_python(body, "docs/guide.md")
        else:
            continue
        ran[lang] += 1
    assert ran["bash"] >= 5 and ran["python"] >= 4 and ran["toml"] >= 3, ran
    assert Path("runs/run5.png").is_file() and Path("runs/stuck/summary.parquet").is_file()


def test_the_readme_example_runs_after_the_first_command(repo_like, monkeypatch, capsys):
    monkeypatch.chdir(repo_like)
    readme = (ROOT / "README.md").read_text()
    first = readme.split("```bash\n", 1)[1].splitlines()[0]
    assert first.endswith("mmauv sweep sweeps/baseline_speed.toml --out runs/baseline_speed")
    code = [b for lang, b in blocks(ROOT / "README.md") if lang == "python"]
    assert len(code) == 1 and 'mm.load_sweep("runs/baseline_speed")' in code[0]
    run_python(code[0], "README.md")
    assert "max |e_z| = " in capsys.readouterr().out


def test_the_readme_figure_is_committed_and_small():
    png = ROOT / "docs" / "main_job.png"
    assert png.is_file() and png.stat().st_size < 200_000
    assert "(docs/main_job.png)" in (ROOT / "README.md").read_text()
