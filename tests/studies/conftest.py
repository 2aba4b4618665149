"""One --quick run of each study per test process, shared by the tests that read it."""
from pathlib import Path

import pytest

from mmauv_jax.studies import report

ROOT = Path(__file__).resolve().parents[2]
STUDIES = report.discover(ROOT / "sweeps")


class QuickStudies:
    """`run(name)`: `report.run_study` of the study with --quick into the folder `out` (what
    `mmauv report --quick --out out` writes for it), once per process; its result dict."""

    def __init__(self, out: Path):
        self.out, self._done = out, {}

    def run(self, name: str) -> dict:
        if name not in self._done:
            self._done[name] = report.run_study(name, STUDIES[name], self.out, True, ROOT / "analysis")
        return self._done[name]


@pytest.fixture(scope="session")
def quick_studies(tmp_path_factory):
    return QuickStudies(tmp_path_factory.mktemp("quick_report"))
