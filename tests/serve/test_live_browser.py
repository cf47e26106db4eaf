"""The live view in a real browser while a campaign runs in another process.

Headless chromium (the system's, driven through Playwright's Python API) opens a campaign's
page while a paced simulator campaign (``serve_stores.py run``) writes its store from another
Python process. Without a reload, the page's stage and experiment counts must rise; no console
message of type error and no uncaught error may appear; once the campaign is complete the
page's report tables must read exactly as those of ``taguchi-tune report``'s HTML opened in the
same browser. A screenshot is kept in ``$TAGUCHI_TUNE_SCREENSHOTS`` when set (docs/figures/
live-view.png is one). Skipped without chromium or Playwright, except in CI where that fails.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from serve_http import live_server
from serve_stores import PACED_CAMPAIGN

from taguchi_tune.report import write_report

HERE = Path(__file__).parent


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        exe = None
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium and playwright are needed (.ci/apt-packages, requirements.lock)")
        pytest.skip("chromium or playwright is not installed - live browser check skipped")
    return exe


def _count(page: Any, ident: str) -> int:
    return int(page.get_attribute(f"#{ident}", "data-value") or 0)


def _until(page: Any, condition: Any, timeout: float = 120.0) -> None:
    # Polled from here: the page's policy forbids the string evaluation wait_for_function uses.
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "the page did not update"
        page.wait_for_timeout(100)


def _watched_page(pw: Any, exe: str, height: int) -> tuple[Any, Any, list[str]]:
    """Chromium on a 1280-wide page whose console errors, warnings and uncaught exceptions
    are collected (the browser, the page, the list they go to)."""
    browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
    page = browser.new_page(viewport={"width": 1280, "height": height})
    problems: list[str] = []
    page.on("console", lambda m: problems.append(f"{m.type}: {m.text}")
            if m.type in ("error", "warning") else None)
    page.on("pageerror", lambda e: problems.append(f"uncaught: {e}"))
    return browser, page, problems


def test_the_page_follows_a_running_campaign(tmp_path: Path) -> None:
    exe = _chromium()
    from playwright.sync_api import sync_playwright

    campaign = tmp_path / "m5.toml"
    campaign.write_text(PACED_CAMPAIGN)
    store = tmp_path / "m5.sqlite"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), str(HERE.parent)])}
    runner = subprocess.Popen([sys.executable, str(HERE / "serve_stores.py"), "run",
                               str(campaign), str(store), "0.06"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not store.exists():  # the store appears complete (docs/store.md)
            assert runner.poll() is None, runner.stderr.read() if runner.stderr else ""
            assert time.monotonic() < deadline
            time.sleep(0.05)
        with live_server(tmp_path, poll_s=0.2, duty=0.5, report_s=2.0) as (host, port), \
                sync_playwright() as pw:
            browser, page, problems = _watched_page(pw, exe, 2200)
            page.goto(f"http://{host}:{port}/c/m5.sqlite")
            page.evaluate("window.__same_page = true")  # gone if the page were reloaded
            stages, done = _count(page, "stage-count"), _count(page, "experiment-count")
            assert runner.poll() is None, "the campaign ended before the page could watch it"
            seen: list[tuple[float, int, int, int | None]] = []

            def rose_() -> bool:
                seen.append((round(time.monotonic(), 2), _count(page, "stage-count"),
                             _count(page, "experiment-count"), runner.poll()))
                return seen[-1][1] > stages and seen[-1][2] > done

            _until(page, rose_)
            rose = (_count(page, "stage-count"), _count(page, "experiment-count"))
            assert runner.poll() is None or rose[1] < 93, seen  # seen while it ran
            assert runner.wait(180) == 0, runner.stderr.read() if runner.stderr else ""
            _until(page, lambda: page.evaluate(
                "() => document.querySelector('#status').textContent === 'complete' && "
                "document.querySelector('#report table.overview') !== null && "
                "!document.querySelector('#report table.overview').innerText"
                ".includes('unfinished')"))
            assert page.evaluate("window.__same_page === true")
            assert page.evaluate("performance.getEntriesByType('navigation').length") == 1
            assert _count(page, "stage-count") == 7  # baseline + 3 stages + 3 confirmations
            assert _count(page, "experiment-count") == 93
            live = page.eval_on_selector_all("#report table", "ts => ts.map(t => t.innerText)")
            shot = tmp_path / "live-view.png"
            page.screenshot(path=str(shot), clip={"x": 0, "y": 0, "width": 1280,
                                                  "height": 1500})
            report = write_report(os.path.realpath(store), tmp_path / "report.html")
            page.goto(report.as_uri())
            written = page.eval_on_selector_all("table", "ts => ts.map(t => t.innerText)")
            browser.close()
        assert problems == []
        assert len(written) > 5 and live == written  # the live report is the report
        keep = os.environ.get("TAGUCHI_TUNE_SCREENSHOTS")
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)
            shutil.copy(shot, Path(keep) / shot.name)
    finally:
        if runner.poll() is None:
            runner.kill()
            runner.wait(20)
