"""The README's and the user guide's examples run as written (issue 16), on short horizons.

In a scratch folder that looks like the repository root (sweeps/ and tests/data/ linked, and
runs/baseline_speed made by a short main job), the guide's blocks run in order: ```toml blocks
that start with `# file: NAME` are written to NAME, ```bash lines `mmauv ...` go through the CLI
with `--set scenario.t_end=20` (tune: its own 20 s config, with --method random), ```python
blocks are executed. The
README's python block then runs in the same folder. ```text blocks are not run. The ```sh
blocks of the multi-host run are run by their own test: two processes on this machine joined by
jax.distributed stand for the two hosts, each with its own folder, then the merge.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from mmauv_jax.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)
SHORT = ["--set", "scenario.t_end=20"]
DESIGN_SHORT = [a for kv in ("scenario.t_end=20", "scenario.t_dive=2", "scenario.t_rise=12",
                             "design.iterations=2", "design.restarts=1", "design.grid_points=3",
                             "design.cost_weights=[1.0]", "design.constraints.failsafe.from_s=8.0",
                             'design.gradient="forward"', "scenario.dt=0.05",
                             "scenario.integrator=semi_implicit_euler") for a in ("--set", kv)]
# the short main job's speeds (x 2 actuations: 6 runs): those of the guide's sweep with the tuned
# gains, which then runs the same compiled program
MAIN_JOB_SPEEDS = "sweep.axes.control.u_ref=[0.8, 1.0, 1.2]"


def blocks(path: Path):
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(path.read_text())]


def run_cli(line: str) -> None:
    argv = shlex.split(line.replace("\\\n", " "))
    assert argv[0] == "mmauv", line
    argv = argv[1:]
    if argv[0] in ("simulate", "sweep") and "--check" not in argv:
        argv += SHORT
    if argv[0] == "design":  # a 20 s horizon, two iterations, a 3 x 3 grid, a small step (compiles fast)
        argv += DESIGN_SHORT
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
                     "--set", MAIN_JOB_SPEEDS]) == 0
        yield d
    finally:
        os.chdir(old)


def run_page(path: Path) -> dict:
    """Run a page's blocks in order (toml `# file:` written, bash through the CLI, python
    executed); the count of each kind run."""
    ran = {"toml": 0, "bash": 0, "python": 0}
    for lang, body in blocks(path):
        if lang == "toml" and body.startswith("# file: "):
            name = body.split("\n", 1)[0][len("# file: "):].strip()
            Path(name).write_text(body)
        elif lang == "bash":
            for line in body.replace("\\\n", " ").splitlines():
                if line.strip():
                    run_cli(line.strip())
        elif lang == "python":
            run_python(body, str(path.relative_to(ROOT)))
        else:
            continue
        ran[lang] += 1
    return ran


def test_the_guide_examples_run(repo_like, monkeypatch, capsys):
    monkeypatch.chdir(repo_like)
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    ran = run_page(ROOT / "docs" / "guide.md")
    assert ran["bash"] >= 5 and ran["python"] >= 4 and ran["toml"] >= 3, ran
    assert Path("runs/run5.png").is_file() and Path("runs/stuck/summary.parquet").is_file()


def test_the_glider_page_examples_run(repo_like, monkeypatch, capsys):
    monkeypatch.chdir(repo_like)
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    assert run_page(ROOT / "docs" / "glider.md") == {"toml": 1, "bash": 3, "python": 2}
    assert Path("runs/glider/trace.parquet").is_file() and Path("runs/glider_hd_b/summary.parquet").is_file()
    assert "glide angle" in capsys.readouterr().out
    assert "(glider.md)" in (ROOT / "docs" / "guide.md").read_text()


def test_the_design_guide_example_runs(repo_like, monkeypatch, capsys):
    """docs/design.md: its command, shortened (DESIGN_SHORT), writes the files its table lists."""
    monkeypatch.chdir(repo_like)
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    lines = [b.strip() for lang, b in blocks(ROOT / "docs" / "design.md") if lang == "bash"]
    assert lines == ["mmauv design sweeps/design_remus.toml --out runs/design_remus"]
    run_cli(lines[0])
    for f in ("designs.parquet", "best.toml", "summary.json", "design.png", "front/weight-0.toml"):
        assert (Path("runs/design_remus") / f).is_file(), f
    assert "design.md" in (ROOT / "docs" / "guide.md").read_text()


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


def test_the_guide_multi_host_run_runs_as_written(repo_like, monkeypatch, capsys):
    """The guide's two multi-host blocks: `i` and the coordinator address filled in, each "host"
    its own folder (no shared file system), host 1's chunks copied to host 0, then the merge. The
    grid is the fixture's short main job, whose single-process result the merge must equal."""
    monkeypatch.chdir(repo_like)
    guide = (ROOT / "docs" / "guide.md").read_text()
    section = guide.split("### A multi-host run", 1)[1].split("\n## ", 1)[0]
    launch, merge = [b for lang, b in BLOCK.findall(section) if lang == "sh"]
    words = shlex.split(launch.replace("\\\n", " "))
    at = words.index("mmauv")
    env_words, argv = words[:at], words[at + 1:]
    out = argv[argv.index("--out") + 1]
    assert merge.split() == ["mmauv", "merge", out]
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    short = [*SHORT, "--set", MAIN_JOB_SPEEDS]  # the fixture's grid
    procs = []
    for i in (0, 1):
        env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(
            [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        for w in env_words:
            k, v = w.split("=", 1)
            env[k] = v.replace("host0:1234", f"127.0.0.1:{port}") if k != "JAX_PROCESS_ID" else str(i)
        host_out = f"host{i}{out}"  # this host's own disk
        cmd = [sys.executable, "-m", "mmauv_jax.cli",
               *[host_out if a == out else a for a in argv], *short]
        procs.append(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True))
    try:
        texts = [p.communicate(timeout=240)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert [p.returncode for p in procs] == [0, 0], texts
    assert "other processes' chunk files are not there" in texts[0], texts[0]
    assert not Path(f"host0{out}/summary.parquet").exists()
    theirs = sorted(Path(f"host1{out}/chunks").glob("*.parquet"))
    assert theirs, texts[1]
    for f in theirs:
        shutil.copy(f, Path(f"host0{out}/chunks") / f.name)
    assert main(shlex.split(merge.replace(out, f"host0{out}"))[1:]) == 0
    merged = pd.read_parquet(f"host0{out}/summary.parquet")
    alone = pd.read_parquet("runs/baseline_speed/summary.parquet")
    assert len(merged) == 6 and list(merged.columns) == list(alone.columns)
    pd.testing.assert_frame_equal(merged, alone, rtol=1e-9)
    assert "merged the chunks" in capsys.readouterr().out


def test_the_guide_glossary_defines_every_metric():
    import mmauv_jax as mm

    glossary = (ROOT / "docs" / "guide.md").read_text().split("## 3 Metrics", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `(\w+)` \|", glossary, re.M)
    assert rows == list(mm.METRICS)  # each once, in column order


def test_the_replay_page_examples_run(repo_like, monkeypatch, capsys):
    """docs/replay.md (linked from the guide): its bash lines through the CLI (20 s), its python
    blocks executed, in the scratch root with the package's sample dives where the page says."""
    monkeypatch.chdir(repo_like)
    monkeypatch.setenv("MMAUV_CACHE_DIR", "off")
    data = Path("mmauv_jax") / "data"
    if not data.exists():
        data.parent.mkdir(exist_ok=True)
        data.symlink_to(ROOT / "mmauv_jax" / "data")
    assert "(replay.md)" in (ROOT / "docs" / "guide.md").read_text()
    ran = {"bash": 0, "python": 0}
    for lang, body in blocks(ROOT / "docs" / "replay.md"):
        if lang == "bash":
            for line in body.replace("\\\n", " ").splitlines():
                if line.strip():
                    run_cli(line.strip())
        elif lang == "python":
            run_python(body, "docs/replay.md")
        else:
            continue
        ran[lang] += 1
    assert ran == {"bash": 2, "python": 2}, ran
    out = capsys.readouterr().out
    import json

    m = json.loads(Path("runs/replayed/summary.json").read_text())["metrics"]
    assert m["rms_replay_depth_m"] < 1e-9 and m["rms_replay_pitch_deg"] < 1e-9  # its own run, exact
    assert "import seaglider: assumed: vbd_cc = vbdCC" in out and "pitch rms error over the first 20 s" in out
    assert Path("runs/replayed/replay.png").is_file() and Path("runs/d13/replay.png").is_file()
