"""The gradient benchmarks' rounds (benchmarks/gradient_timing.py): each mode in a fresh process
per round, the order rotated, and the rounds pooled into a best and a median."""
import json

from benchmarks.gradient_timing import child_runs, pooled

CHILD = """
import json, sys
mode = sys.argv[sys.argv.index("--child") + 1]
tag = sys.argv[-1]
with open(tag, "a") as f:
    f.write(mode + "\\n")
if mode == "bad":
    sys.exit("child failed on purpose")
cpu = {"forward": 1.0, "vg": 4.0}[mode] + 0.1 * sum(1 for _ in open(tag))
print("noise before the result")
print(json.dumps({"mode": mode, "time_s": cpu, "cpu_s": cpu, "peak_rss_MB": 10.0 * cpu,
                  "grad_finite": mode != "vg" or cpu < 4.5}))
"""


def test_each_round_runs_every_mode_in_a_fresh_process_in_rotated_order(tmp_path):
    script, order = tmp_path / "child.py", tmp_path / "order.txt"
    script.write_text(CHILD)
    seen = []
    res = child_runs(str(script), ["forward", "vg"], [order], rounds=3,
                     show=lambda rnd, r: seen.append((rnd, r["mode"])))
    assert order.read_text().split() == ["forward", "vg", "vg", "forward", "forward", "vg"]
    assert seen == [(0, "forward"), (0, "vg"), (1, "vg"), (1, "forward"), (2, "forward"), (2, "vg")]
    # forward ran as the 1st, 4th and 5th child: 1.1, 1.4, 1.5; vg as the 2nd, 3rd, 6th: 4.2, 4.3, 4.6
    assert abs(res["forward"]["cpu_s"] - 1.1) < 1e-12 and abs(res["forward"]["cpu_med_s"] - 1.4) < 1e-12
    assert abs(res["vg"]["time_s"] - 4.2) < 1e-12 and abs(res["vg"]["time_med_s"] - 4.3) < 1e-12
    assert res["vg"]["rounds"] == 3 and abs(res["vg"]["peak_rss_MB"] - 46.0) < 1e-9
    assert res["vg"]["grad_finite"] is False  # not finite in one round: not finite


def test_a_failed_child_stops_the_rounds_and_shows_its_error(tmp_path, capsys):
    script, order = tmp_path / "child.py", tmp_path / "order.txt"
    script.write_text(CHILD)
    assert child_runs(str(script), ["forward", "bad", "vg"], [order], rounds=2) is None
    assert order.read_text().split() == ["forward", "bad"]
    assert "child failed on purpose" in capsys.readouterr().err


def test_one_round_keeps_the_processes_own_best_and_median():
    r = {"mode": "vg", "time_s": 2.0, "cpu_s": 1.5, "time_med_s": 2.5, "cpu_med_s": 1.8}
    assert pooled([r]) == dict(r, rounds=1)
    assert json.loads(json.dumps(pooled([r, dict(r, cpu_s=1.0)])))["cpu_med_s"] == 1.25
