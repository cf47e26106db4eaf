"""Make ``paper_campaign.py`` (the packaged campaign, adapted for tests) importable everywhere,
and group the tests for ``make test``'s workers (pytest-xdist, ``--dist loadgroup``)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """One group per test file, so a file's module fixtures are built once, on one worker;
    every test that starts LinuxCNC's HAL in one group of its own: HAL is one per machine
    (``tests/backends/linuxcnc/hal_helpers.py`` takes turns through a lock, which would leave
    a second worker waiting). ``tryfirst``: before xdist reads the groups."""
    if getattr(config.option, "dist", "no") != "loadgroup":
        return
    for item in items:
        hal = "no_hal_left" in getattr(item, "fixturenames", ()) or "linuxcnc" in item.nodeid
        item.add_marker(pytest.mark.xdist_group("hal" if hal else item.nodeid.split("::")[0]))
