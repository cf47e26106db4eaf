"""The live view's pages over real HTTP: the list, a campaign, the report part, the stream."""

from __future__ import annotations

import json
import os
import re
import shutil
import sqlite3
import time
from pathlib import Path

from serve_http import get, live_server

from taguchi_tune.report import write_report

TABLE = re.compile(r"<table.*?</table>", re.DOTALL)


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_list_page_and_campaign_page(finished_store: Path) -> None:
    folder = finished_store.parent
    before = _files(folder)
    with live_server(folder) as addr:
        status, headers, body = get(addr, "/")
        assert status == 200
        assert 'href="/c/campaign.sqlite"' in body
        assert "Eclipse: Lee &amp; Kim (2000) end to end" in body
        assert "135 of at most 135 experiments" in body  # the quick campaign ran to its budget
        assert "default-src 'none'" in headers["content-security-policy"]
        assert headers["x-content-type-options"] == "nosniff"
        status, _, page = get(addr, "/c/campaign.sqlite")
        assert status == 200
        assert 'id="stage-count" data-value="13"' in page
        assert 'id="experiment-count" data-value="135"' in page
        assert page.count("<svg") >= 3  # S/N history, latest traces, the report's figures
        status, _, doc = get(addr, "/api/c/campaign.sqlite")
        stats = json.loads(doc)["stats"]
        assert stats["reads"] >= 1 and stats["held_s_max"] < 1.0
        status, headers, _ = get(addr, "/c/campaign.sqlite", method="POST")
        assert status == 405  # a read-only server
    assert _files(folder) == before  # nothing written beside the store, no lock left


def test_final_tables_equal_the_report(finished_store: Path, tmp_path: Path) -> None:
    real = os.path.realpath(finished_store)
    report = write_report(real, tmp_path / "report.html").read_text(encoding="utf-8")
    with live_server(finished_store.parent) as addr:
        status, _, fragment = get(addr, "/api/c/campaign.sqlite/report")
        assert status == 200
        status, _, page = get(addr, "/c/campaign.sqlite")
    tables = TABLE.findall(report)
    assert len(tables) > 10
    assert TABLE.findall(fragment) == tables
    assert all(t in page for t in tables)  # the page's report part is the report


def test_event_stream_sends_the_sections(finished_store: Path) -> None:
    import http.client

    with live_server(finished_store.parent) as addr:
        conn = http.client.HTTPConnection(*addr, timeout=30)
        conn.request("GET", "/events/c/campaign.sqlite")
        response = conn.getresponse()
        assert response.status == 200
        assert response.getheader("content-type").startswith("text/event-stream")
        lines = []
        while not any(line.startswith(b"data: ") for line in lines):
            lines.append(response.fp.readline())
        conn.close()
    doc = json.loads(next(line for line in lines if line.startswith(b"data: "))[6:])
    assert {"live-head", "live-stages", "live-sn", "live-latest", "live-problems"} \
        <= set(doc["sections"])
    assert doc["row"]["status"] == "complete"


def test_a_damaged_store_shows_what_can_be_read(finished_store: Path, tmp_path: Path) -> None:
    folder = tmp_path / "stores"
    folder.mkdir()
    shutil.copy(finished_store, folder / "good.sqlite")
    shutil.copy(finished_store, folder / "bad.sqlite")
    with sqlite3.connect(folder / "bad.sqlite") as conn:
        conn.execute("DROP TRIGGER IF EXISTS experiment_final_immutable")
        triggers = [r[0] for r in conn.execute("SELECT name FROM sqlite_master "
                                               "WHERE type = 'trigger'")]
        for name in triggers:
            conn.execute(f"DROP TRIGGER {name}")
        conn.execute("UPDATE stage SET plan_json = '{broken' WHERE idx = 4")
    (folder / "half.sqlite").write_bytes((folder / "good.sqlite").read_bytes()[:8192])
    (folder / "notes.sqlite").write_text("not a database")
    with live_server(folder) as addr:
        status, _, index = get(addr, "/")
        assert status == 200
        for name in ("good.sqlite", "bad.sqlite", "half.sqlite", "notes.sqlite"):
            assert f'href="/c/{name}"' in index
        assert "not a taguchi-tune campaign store" in index
        status, _, bad = get(addr, "/c/bad.sqlite")
        assert status == 200
        assert "Damaged:" in bad and "stage 4" in bad and "plan_json" in bad
        assert 'id="experiment-count" data-value="135"' in bad  # the experiments still read
        status, _, half = get(addr, "/c/half.sqlite")
        assert status == 200 and "cannot be read" in half
        status, _, good = get(addr, "/c/good.sqlite")  # the others are served as before
        assert status == 200 and 'data-value="13"' in good


def test_a_vanished_or_replaced_store_is_noticed(finished_store: Path, evil_store: Path,
                                                 tmp_path: Path) -> None:
    folder = tmp_path / "stores"
    folder.mkdir()
    store = folder / "run.sqlite"
    shutil.copy(finished_store, store)
    with live_server(folder, poll_s=0.05) as addr:
        import http.client

        conn = http.client.HTTPConnection(*addr, timeout=30)
        conn.request("GET", "/events/c/run.sqlite")  # a page watches: the store is polled
        response = conn.getresponse()
        assert response.status == 200
        store.unlink()
        assert _wait_for(addr, "vanished")
        shutil.copy(evil_store, store)
        assert _wait_for(addr, "replaced")
        status, _, page = get(addr, "/c/run.sqlite")
        assert "Campaign &lt;script&gt;" in page  # the new store's content
        db = sqlite3.connect(store)  # its rows, none kept from the old store
        n = db.execute("SELECT COUNT(*) FROM experiment").fetchone()[0]
        db.close()
        assert f'id="experiment-count" data-value="{n}"' in page
        conn.close()


def _wait_for(addr: tuple[str, int], word: str, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        _, _, doc = get(addr, "/api/c/run.sqlite")
        if json.loads(doc).get("notice", "").startswith(word):
            return True
        time.sleep(0.1)
    return False


def test_figures_are_cached_by_their_inputs_only() -> None:
    from functools import partial

    from taguchi_tune.report.blocks import FigureBlock
    from taguchi_tune.serve.views import SvgCache

    def draw(n: int) -> object:
        return n

    one, two = FigureBlock("f", "", partial(draw, 1)), FigureBlock("f", "", partial(draw, 2))
    assert SvgCache.key(one) == SvgCache.key(FigureBlock("f", "", partial(draw, 1)))
    assert SvgCache.key(one) != SvgCache.key(two)
    assert SvgCache.key(FigureBlock("f", "", lambda: draw(1))) is None  # never reused
