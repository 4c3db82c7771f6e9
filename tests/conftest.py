"""Shared test fixtures: the path of ../shared/data and a CLI runner."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def pytest_configure(config: pytest.Config) -> None:
    """Before pytest-xdist starts its workers: compile the common kernels once, in two
    processes (``tests/warm_kernels.py``), instead of in every worker at the same time."""
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return  # a worker, or no workers: kernels compile as the tests need them
    if os.environ.get("FUSE_TEST_WARMUP", "1") == "0":
        return
    procs = [subprocess.Popen([sys.executable, "-m", "tests.warm_kernels", str(part)],
                              cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True) for part in (0, 1)]
    for proc in procs:
        _, err = proc.communicate()
        if proc.returncode != 0:  # the tests will say what is wrong; say it here too
            print(f"tests/warm_kernels.py failed:\n{err[-2000:]}", file=sys.stderr)


@pytest.fixture
def shared_data() -> Path:
    """Path of the shared real logs; skips the test when they are not beside the checkout."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture
def repo() -> Path:
    """Root of the repository."""
    return REPO


@pytest.fixture(autouse=True)
def _figure_free_report_html(request: pytest.FixtureRequest,
                             monkeypatch: pytest.MonkeyPatch) -> None:
    """report.html's matplotlib figures cost ~0.5 s a run, and the suite runs fuse run many
    times: outside tests marked ``real_plots`` the page is written without figures (the
    summary, the staging and the manifest stay real)."""
    if request.node.get_closest_marker("real_plots"):
        return
    import fusecli.io.report_html as report_html

    monkeypatch.setattr(report_html, "figures", lambda result, world="ENU": [])
