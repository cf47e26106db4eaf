"""docs/extending.md shows the example strategy and backend as they are, each at most 40 lines,
and its campaign runs with the results it states (the known best of the bowl found)."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOC = (ROOT / "docs" / "extending.md").read_text()
EXAMPLES = ROOT / "examples" / "extending"
BLOCKS = re.findall(r"```python\n(.*?)```", DOC, flags=re.S)


@pytest.mark.parametrize(("index", "name"), [(0, "coordinate_strategy.py"),
                                             (1, "bowl_backend.py")])
def test_the_page_shows_the_example_files(index: int, name: str) -> None:
    text = (EXAMPLES / name).read_text()
    assert BLOCKS[index] == text
    assert len(text.splitlines()) <= 40


@pytest.mark.parametrize("name", ["coordinate_strategy.py", "bowl_backend.py"])
def test_the_design_page_shows_the_example_files(name: str) -> None:
    # docs/design.md (4.4) shows both examples whole, as the files the suites run.
    design = (ROOT / "docs" / "design.md").read_text()
    assert (EXAMPLES / name).read_text() in re.findall(r"```python\n(.*?)```", design,
                                                        flags=re.S)


def test_the_campaign_on_the_page_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(EXAMPLES))
    scope: dict[str, object] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(BLOCKS[2], "docs/extending.md", "exec"), scope)  # noqa: S102
    result = scope["result"]
    assert len(result.experiments) == 87 == 3 + 7 * 4 * 3  # type: ignore[attr-defined]
    assert result.final_gains["X"] == {"Pgain": 40.5, "FF1": 0.73}  # type: ignore[attr-defined]
    assert round(result.axes["X"].sn_increase_db, 1) == 2.2  # type: ignore[attr-defined]

    import taguchi_tune as tt

    campaign = dict(scope["campaign"])  # type: ignore[call-overload]
    campaign["doe1"] = {**campaign["doe1"], "strategy": "taguchi", "options": {}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        taguchi = tt.tune(campaign, store=tmp_path / "taguchi.sqlite")
    assert len(taguchi.experiments) == 63
    assert taguchi.final_gains["X"] == {"Pgain": 42.0, "FF1": 0.92}
    assert round(taguchi.axes["X"].sn_increase_db, 1) == 2.3
    # The bowl's best is its target (Pgain 42, FF1 0.9): the Taguchi strategy ends next to it.
    gains = taguchi.final_gains["X"]
    assert abs(gains["Pgain"] - 42.0) <= 0.5 and abs(gains["FF1"] - 0.9) <= 0.05


def test_an_unknown_option_of_the_example_is_refused_before_anything_is_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import taguchi_tune as tt
    from taguchi_tune.errors import InputError

    monkeypatch.syspath_prepend(str(EXAMPLES))
    scope: dict[str, object] = {"__name__": "page"}
    exec(compile(BLOCKS[2].split("result = ")[0], "docs/extending.md", "exec"), scope)  # noqa: S102
    campaign = dict(scope["campaign"])  # type: ignore[call-overload]
    campaign["doe1"] = {**campaign["doe1"], "options": {"budget": 30, "step": 2}}
    with pytest.raises(InputError, match="strategy coordinate: unknown option.s. step"):
        tt.tune(campaign, store=tmp_path / "refused.sqlite")
    assert list(tmp_path.iterdir()) == []
