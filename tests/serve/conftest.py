"""The live view's test stores (session fixtures); servers and requests: ``serve_http.py``."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent / "report"))

from serve_stores import make_evil_store, quick_store  # noqa: E402


@pytest.fixture(scope="session")
def finished_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete quick campaign (analytic plant with simulator-like traces) in its folder."""
    return quick_store(tmp_path_factory.mktemp("finished"))


@pytest.fixture(scope="session")
def evil_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store whose free names hold markup, quotes and control characters."""
    return make_evil_store(tmp_path_factory.mktemp("evil"))
