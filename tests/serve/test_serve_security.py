"""The live view serves only the stores under PATH, escapes every free name, and says so when
it listens beyond this machine."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path

import pytest
from serve_http import get, live_server
from serve_stores import EVIL

from taguchi_tune.serve.catalog import Catalog, valid_name

CLI = [sys.executable, "-m", "taguchi_tune"]


@pytest.fixture()
def served(tmp_path: Path, finished_store: Path, evil_store: Path) -> Path:
    """PATH with one store at the top, one in a subfolder, and links in and out; outside it a
    store that must never be shown (the evil one: its name is easy to look for)."""
    root = tmp_path / "served"
    (root / "sub").mkdir(parents=True)
    shutil.copy(finished_store, root / "top.sqlite")
    shutil.copy(finished_store, root / "sub" / "in.sqlite")
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(evil_store, outside / "secret.sqlite")
    os.symlink(outside / "secret.sqlite", root / "link-out.sqlite")
    os.symlink(outside, root / "dir-out")
    os.symlink(root / "top.sqlite", root / "link-in.sqlite")
    (root / ".hidden.sqlite").write_bytes((root / "top.sqlite").read_bytes())
    return root


def test_the_catalog_lists_only_stores_under_path(served: Path) -> None:
    catalog = Catalog(served)
    assert sorted(catalog.entries()) == ["sub/in.sqlite", "top.sqlite"]  # link-in: the same
    assert catalog.skipped == 1  # link-out
    for name in ("../outside/secret.sqlite", "dir-out/secret.sqlite", "link-out.sqlite",
                 "/etc/passwd", "sub/../top.sqlite", "./top.sqlite", "sub\\in.sqlite",
                 "top.sqlite\x00", ".hidden.sqlite", ""):
        assert catalog.lookup(name) is None, name
    assert not valid_name("a/../b") and not valid_name("a//b") and valid_name("a/b.sqlite")


TRAVERSALS = [
    "/c/../outside/secret.sqlite",
    "/c/%2e%2e/outside/secret.sqlite",
    "/c/..%2Foutside%2Fsecret.sqlite",
    "/c/%2E%2E%2F%2E%2E%2Foutside%2Fsecret.sqlite",
    "/c/%252e%252e%252foutside%252fsecret.sqlite",
    "/c/sub/..%2F..%2Foutside%2Fsecret.sqlite",
    "/c//etc/passwd",
    "/c/%2Fetc%2Fpasswd",
    "/c/link-out.sqlite",
    "/c/dir-out/secret.sqlite",
    "/c/dir-out%2Fsecret.sqlite",
    "/c/top.sqlite%00",
    "/c/sub%5C..%5C..%5Coutside%5Csecret.sqlite",
    "/api/c/..%2Foutside%2Fsecret.sqlite/report",
    "/api/c/link-out.sqlite",
    "/events/c/..%2Foutside%2Fsecret.sqlite",
    "/../outside/secret.sqlite",
]


def test_no_path_leaves_path(served: Path) -> None:
    with live_server(served) as addr:
        status, _, index = get(addr, "/")
        assert status == 200 and "secret" not in index and ".hidden" not in index, index[-1500:]
        for raw in TRAVERSALS:
            status, _, body = get(addr, raw)
            assert status in (400, 404), (raw, status)
            assert "Campaign &lt;script&gt;" not in body and "secret.sqlite</" not in body
        # What is under PATH is served, an encoded slash included (it names the same store).
        assert get(addr, "/c/sub/in.sqlite")[0] == 200
        assert get(addr, "/c/sub%2Fin.sqlite")[0] == 200
        assert get(addr, "/c/top.sqlite")[0] == 200


def test_other_host_names_are_refused_on_loopback(served: Path) -> None:
    with live_server(served) as addr:
        assert get(addr, "/", host="attacker.example")[0] == 400  # DNS rebinding
        assert get(addr, "/", host=f"localhost:{addr[1]}")[0] == 200


class _Tags(HTMLParser):
    """Every start tag and its attributes, as a browser's parser sees them."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, list[tuple[str, str | None]]]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, attrs))

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def _assert_clean(html: str) -> None:
    # Parsed as a browser would: the only script is our own /live.js, no attribute holds any
    # part of a name, the names are text (escaped), and no control character is left.
    parser = _Tags()
    parser.feed(html)
    scripts = [attrs for tag, attrs in parser.tags if tag == "script"]
    assert scripts in ([], [[("src", "/live.js"), ("defer", None)]])
    assert not any("alert(" in (value or "") or name.startswith("on")  # a slug id is fine
                   for _, attrs in parser.tags for name, value in attrs)
    text = "".join(parser.text)
    assert '<script>alert("x")</script>' in text  # shown literally, as text
    assert "\\x1b[31m\\x07\\x00end" in text  # ESC, BEL and NUL shown as escapes, as in the report
    assert not re.search(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]", html)


def test_every_free_name_is_escaped(evil_store: Path) -> None:
    folder = evil_store.parent
    with live_server(folder) as addr:
        status, _, index = get(addr, "/")
        assert status == 200
        _assert_clean(index)
        status, _, page = get(addr, "/c/evil.sqlite")
        assert status == 200
        _assert_clean(page)
        for part in ("campaign", "stage", "axis", "factor", "message"):
            assert {"campaign": "Campaign &lt;script&gt;", "stage": "Stage &lt;script&gt;",
                    "axis": "A&lt;script&gt;", "factor": "F&lt;script&gt;",
                    "message": "trip &lt;script&gt;"}[part] in page, part
        status, _, fragment = get(addr, "/api/c/evil.sqlite/report")
        _assert_clean(fragment)
        import http.client

        conn = http.client.HTTPConnection(*addr, timeout=30)
        conn.request("GET", "/events/c/evil.sqlite")
        response = conn.getresponse()
        line = b""
        while not line.startswith(b"data: "):
            line = response.fp.readline()
        conn.close()
        _assert_clean("\n".join(json.loads(line[6:])["sections"].values()))
    assert EVIL  # the names above are made of it


def _serve(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*CLI, "serve", *args], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)


def _first_lines(proc: subprocess.Popen[str], until: str, timeout: float = 60) -> list[str]:
    assert proc.stderr is not None
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if until in line:
            break
    return lines


def test_binds_loopback_by_default_and_warns_for_others(finished_store: Path) -> None:
    proc = _serve(str(finished_store), "--port", "0")
    try:
        lines = _first_lines(proc, " at http://")
        assert any(" at http://127.0.0.1:" in line for line in lines), lines
        assert not any("warning" in line for line in lines)
    finally:
        proc.terminate()
        proc.wait(20)
    proc = _serve(str(finished_store), "--port", "0", "--host", "0.0.0.0")
    try:
        lines = _first_lines(proc, " at http://")
        assert any("warning: listening on 0.0.0.0" in line and "no login" in line
                   for line in lines), lines
    finally:
        proc.terminate()
        assert proc.wait(20) in (0, -15, 143)


def test_bad_paths_are_one_line_and_exit_2(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    for path in (tmp_path / "missing", tmp_path / "notes.txt"):
        proc = subprocess.run([*CLI, "serve", str(path), "--port", "0"], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and str(path) in proc.stderr
    proc = subprocess.run([*CLI, "serve", str(tmp_path), "--port", "70000"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--port 70000" in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
