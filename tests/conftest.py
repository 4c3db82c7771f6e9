"""Shared test fixtures: the path of ../shared/data and a CLI runner."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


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
