"""The examples of docs/api.md run as written (from the repository root)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), re.S)
EXAMPLES = [b for b in BLOCKS if "tt.tune(campaign" in b]


def test_the_page_has_its_two_examples():
    assert len(EXAMPLES) == 2


@pytest.mark.parametrize("code", EXAMPLES, ids=["simulated-axis", "external-rig"])
def test_example_runs(code, tmp_path, monkeypatch, capsys):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    exec(compile(code, "docs/api.md", "exec"), namespace)  # noqa: S102 - the doc's own code
    result = namespace["result"]
    assert result.complete  # type: ignore[attr-defined]
    assert capsys.readouterr().out.strip()
