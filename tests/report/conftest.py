"""Session fixtures: the campaign stores of ``report_stores.py`` (importable from here)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from report_stores import (  # noqa: E402
    EVIL,
    QUICK,
    AnalyticBackend,
    FlakyBackend,
    TracingBackend,
    campaign_text,
    make_handmade_store,
    run_campaign,
)


@pytest.fixture(scope="session")
def traced_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_campaign(tmp_path_factory.mktemp("traced"), campaign_text(**QUICK), TracingBackend())


@pytest.fixture(scope="session")
def plain_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_campaign(tmp_path_factory.mktemp("plain"), campaign_text(**QUICK), AnalyticBackend())


@pytest.fixture(scope="session")
def unfinished_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    evil_name = f'name = "Rig {EVIL} & co"'
    text = campaign_text(**QUICK, **{'name = "Eclipse: Lee & Kim (2000) end to end"': evil_name})
    return run_campaign(tmp_path_factory.mktemp("unfinished"), text, FlakyBackend(stop_after=50))


@pytest.fixture(scope="session")
def handmade_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_handmade_store(tmp_path_factory.mktemp("handmade"))


@pytest.fixture(scope="session")
def traced_html(traced_store: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The HTML report of ``traced_store`` (written once for the HTML and browser tests)."""
    from taguchi_tune.report import write_report

    return write_report(traced_store, tmp_path_factory.mktemp("html") / "report.html")
