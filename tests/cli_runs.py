"""Running the command line as a user does (a real subprocess) and watching its store."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from typing import Any

CLI = [sys.executable, "-m", "taguchi_tune"]

_PACED = """
import sys, time
from taguchi_tune.backends.analytic import AnalyticBackend
from taguchi_tune.cli import main
_run_one = AnalyticBackend.run_one
def run_one(self, request):
    time.sleep({pace})
    return _run_one(self, request)
AnalyticBackend.run_one = run_one
sys.exit(main(sys.argv[1:]))
"""


def paced_cli(pace: float) -> list[str]:
    """:data:`CLI` with every analytic experiment ``pace`` s longer: a campaign that a fast
    machine finishes in a second stays running while a test starts a second process."""
    return [sys.executable, "-c", _PACED.format(pace=float(pace))]


def run_json(*args: str) -> Any:
    """Run ``taguchi-tune ARGS`` (which must succeed) and parse its JSON output."""
    proc = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def done_count(store: object) -> int:
    """Experiments done in a store another process is writing (0 while it cannot be read)."""
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=1) as conn:
            return conn.execute("SELECT count(*) FROM experiment WHERE status='done'").fetchone()[0]
    except sqlite3.Error:
        return 0
