"""The live view of a campaign tuned with the twin strategy (docs/report.md, "Live view").

The page's Twin part lists every candidate sent to the machine with the twin's predicted and
the measured S/N, and each batch's decision with the strategy's fit line, and it follows the
batches as they land (a batch written into the store while headless chromium watches shows
up without a reload); the report part below carries the report's Twin section with the fit
of every trace. The store is ``twin_report_stores``'s (the report tests' known candidates).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
from serve_http import get, live_server
from test_live_browser import _chromium, _until, _watched_page
from twin_report_stores import BATCHES, add_batch, write_twin_store


@pytest.fixture()
def twin_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "stores"
    folder.mkdir()
    write_twin_store(folder, batches=1)
    return folder


def test_the_page_and_its_events_carry_the_twin_part(twin_folder: Path) -> None:
    import http.client

    with live_server(twin_folder) as addr:
        status, _, body = get(addr, "/c/twin.sqlite")
        assert status == 200
        assert 'id="live-twin"' in body and 'class="twin-candidates"' in body
        conn = http.client.HTTPConnection(*addr, timeout=30)
        conn.request("GET", "/events/c/twin.sqlite")
        response = conn.getresponse()
        lines: list[bytes] = []
        while not any(line.startswith(b"data: ") for line in lines):
            lines.append(response.fp.readline())
        conn.close()
    doc = json.loads(next(line for line in lines if line.startswith(b"data: "))[6:])
    assert "twin-candidates" in doc["sections"]["live-twin"]
    assert "<svg" in doc["sections"]["live-twin-sn"]


def _rows(page: Any) -> list[list[str]]:
    return page.eval_on_selector_all(
        "#live-twin table.twin-candidates tbody tr",
        "rs => rs.map(r => Array.from(r.cells).map(c => c.innerText))")


def _batches(page: Any) -> list[str]:
    return page.eval_on_selector_all(
        "#live-twin table.twin-batches tbody tr", "rs => rs.map(r => r.cells[1].innerText)")


def test_the_twin_part_follows_the_batches_in_the_browser(twin_folder: Path) -> None:
    exe = _chromium()
    from playwright.sync_api import sync_playwright

    with live_server(twin_folder, poll_s=0.2, duty=0.5, report_s=2.0) as (host, port), \
            sync_playwright() as pw:
        browser, page, problems = _watched_page(pw, exe, 2000)
        page.goto(f"http://{host}:{port}/c/twin.sqlite")
        page.evaluate("window.__same_page = true")
        _until(page, lambda: len(_rows(page)) == len(BATCHES[0])
               and page.locator("#live-twin-sn svg").count() == 1, timeout=30)
        time.sleep(0.3)
        add_batch(twin_folder / "twin.sqlite", 1)  # the next batch lands, then its decision

        def decided() -> bool:
            rows = _rows(page)
            return (len(rows) == len(BATCHES[0]) + len(BATCHES[1])
                    and all(r[5] not in ("", "\u2014") for r in rows)  # every one measured
                    and len(_batches(page)) == 2)

        _until(page, decided, timeout=60)
        rows = _rows(page)
        assert [r[:2] for r in rows[-2:]] == [["2", "c1"], ["2", "c2"]]
        assert _batches(page)[1].startswith("twin batch 2")
        # The report part: the report's Twin section with the fit of every trace.
        _until(page, lambda: page.locator("#report table.twin-fit").count() == 1
               and page.locator("#report table.twin-candidates tbody tr").count() == len(rows),
               timeout=60)
        assert page.evaluate("window.__same_page === true")
        browser.close()
    assert problems == []
