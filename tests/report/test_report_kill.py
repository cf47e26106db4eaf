"""``kill -9`` of ``taguchi-tune report``: never half a report, never a temporary file for good.

A killed report leaves either the previous report or none, and at most its hidden
``.NAME.tmp-PID`` file, which the next report of the same file removes (docs/errors.md).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

# SVG figures carry a creation date unless this is set: the reports are then byte-identical.
ENV = {**os.environ, "SOURCE_DATE_EPOCH": "0"}


def _report(store: Path, out: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "taguchi_tune", "report", str(store), "-o",
                             str(out)], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp-" in p.name)


@pytest.fixture(scope="module")
def reference(plain_store: Path, tmp_path_factory: pytest.TempPathFactory) -> bytes:
    out = tmp_path_factory.mktemp("reference") / "reference.html"
    assert _report(plain_store, out).wait(timeout=120) == 0
    return out.read_bytes()


def test_kill_between_writing_and_renaming(plain_store: Path, tmp_path: Path,
                                           reference: bytes) -> None:
    # The worst moment, made certain: the temporary file is complete, the rename not done.
    out = tmp_path / "r.html"
    script = textwrap.dedent(f"""
        import os, signal
        import taguchi_tune.io.output as output
        output.os.replace = lambda src, dst: os.kill(os.getpid(), signal.SIGKILL)
        from taguchi_tune.cli import main
        main(["report", {str(plain_store)!r}, "-o", {str(out)!r}])
    """)
    proc = subprocess.run([sys.executable, "-c", script], env=ENV, capture_output=True,
                          timeout=120)
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    assert len(_temps(tmp_path)) == 1  # what kill -9 leaves
    assert _report(plain_store, out).wait(timeout=120) == 0
    assert _temps(tmp_path) == []  # swept by the next report
    assert out.read_bytes() == reference


def test_kill_at_random_moments(plain_store: Path, tmp_path: Path, reference: bytes) -> None:
    out = tmp_path / "r.html"
    rng = random.Random(13)
    for _ in range(4):
        proc = _report(plain_store, out)
        time.sleep(rng.uniform(0.0, 3.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        # Never half a report: the previous one (or none), or the complete new one.
        assert not out.exists() or out.read_bytes() == reference
    assert _report(plain_store, out).wait(timeout=120) == 0
    assert out.read_bytes() == reference
    assert _temps(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html"]
