"""A campaign given from Python is checked like the file, and a refused one leaves nothing.

The command-line side of each case is in tests/cli/test_bad_inputs.py; here the same campaigns
go through ``tt.tune`` as mappings (the key is named, there is no line) and as files (file,
line and key), and the folder must stay byte for byte as it was (docs/errors.md).
"""

from __future__ import annotations

import tomllib
import warnings
from pathlib import Path
from typing import Any, Literal

import pytest
from paper_campaign import analytic_paper_text, paper_campaign_text
from pydantic import BaseModel, ConfigDict

import taguchi_tune as tt
from taguchi_tune.backends.analytic import AnalyticBackend
from taguchi_tune.backends.registry import register
from taguchi_tune.errors import ExtremeValueWarning, InputError

CASES = [
    ({"enabled = true": "enabled = false", "[doe1]\n": "[doe1]\nenabled = false\n"},
     "doe1.enabled", "the campaign plans no experiment"),
    ({'response = "y"': 'response = "max_folowing_error"'}, "quality.response",
     "do not report 'max_folowing_error'"),
    ({"[doe1]\n": '[units]\npostion = "mm"\n\n[doe1]\n'}, "units.postion", "unknown unit key"),
    ({"bounds = [1, 2000]": "bounds = [1, 2000]\nresolution = 0.5"}, "factors.KP",
     "an integer factor steps by 1"),
    ({"seed = 2000": 'seed = "7"'}, "seed", "text where a number is expected"),
    ({'motor = "CSMG-04"': 'motor = "CSMG-99"'}, "groups.II.motor", "unknown motor 'CSMG-99'"),
    ({'array = "auto"': 'array = "L4"'}, "doe1.array", "cannot hold 4 factors"),
    ({'strategy = "taguchi"': 'strategy = "annealing"'}, "doe1.strategy", "unknown strategy"),
]


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize(("replace", "key", "message"), CASES,
                         ids=[c[1] for c in CASES])
def test_refused_from_python_as_a_mapping_and_as_a_file(tmp_path: Path, replace: dict[str, str],
                                                        key: str, message: str) -> None:
    text = paper_campaign_text(**replace)
    (tmp_path / "c.toml").write_text(text)
    before = _snapshot(tmp_path)
    with pytest.raises(InputError) as err:
        tt.tune(tomllib.loads(text), store=tmp_path / "s.sqlite")
    assert str(err.value).startswith(f"campaign, key '{key}': ") and message in str(err.value)
    with pytest.raises(InputError) as err:
        tt.tune(tmp_path / "c.toml", store=tmp_path / "s.sqlite")
    assert f", key '{key}': " in str(err.value) and message in str(err.value)
    assert str(err.value).startswith(f"{tmp_path / 'c.toml'}, line ")
    assert _snapshot(tmp_path) == before


def test_a_mapping_is_warned_about_like_the_file(tmp_path: Path) -> None:
    text = analytic_paper_text(**{"bounds = [1, 2000]": "bounds = [1, 1e20]"})
    (tmp_path / "c.toml").write_text(text)
    for campaign in (tomllib.loads(text), tmp_path / "c.toml"):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            tt.load_campaign(campaign)
        extreme = [w for w in seen if issubclass(w.category, ExtremeValueWarning)]
        assert len(extreme) == 1 and "key 'factors.KP.bounds.1'" in str(extreme[0].message)
        assert "value 1e+20 is extreme" in str(extreme[0].message)


class _StateOptions(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["test-state-folder"] = "test-state-folder"
    journal: bool = False


class _RefusingBackend(AnalyticBackend):
    """Writes into its state folder when built (like LinuxCNC's) and refuses every campaign."""

    def __init__(self, state_dir: Path, journal: bool) -> None:
        super().__init__()
        state_dir.mkdir(parents=True, exist_ok=True)
        (state_dir / "added.hal").write_text("# loaded for this campaign\n")
        if journal:  # a change of the machine that close() could not undo
            (state_dir / "backend-journal.json").write_text("{}")

    def check(self, requests: Any) -> None:
        raise InputError("refused by the backend's own check")


register("test-state-folder", _StateOptions,
         lambda options, context: _RefusingBackend(Path(context.state_dir), options.journal))


def test_a_refused_campaign_leaves_no_state_folder(tmp_path: Path) -> None:
    backend = 'kind = "test-state-folder"'
    (tmp_path / "c.toml").write_text(analytic_paper_text(**{'kind = "analytic"': backend}))
    with pytest.raises(InputError) as err:
        tt.tune(tmp_path / "c.toml")
    # The backend's refusal names its table, and nothing is left beside the campaign file.
    assert ", key 'backend': refused by the backend's own check" in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]
    # ... except a journal of machine changes not undone: the next run must recover from it.
    (tmp_path / "c.toml").write_text(analytic_paper_text(
        **{'kind = "analytic"': backend + "\njournal = true"}))
    with pytest.raises(InputError):
        tt.tune(tmp_path / "c.toml")
    assert (tmp_path / ".c.sqlite.state" / "backend-journal.json").exists()
    assert not (tmp_path / "c.sqlite").exists()


def test_a_config_object_is_cross_checked_and_an_old_empty_store_still_reads(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import taguchi_tune.campaign.session as session
    from taguchi_tune.cli import main

    text = analytic_paper_text(**{"enabled = true": "enabled = false",
                                  "[doe1]\n": "[doe1]\nenabled = false\n"})
    from taguchi_tune.campaign.config import CampaignConfig

    empty = CampaignConfig.model_validate(tomllib.loads(text))  # the model alone accepts it
    with pytest.raises(InputError, match="key 'doe1.enabled': the campaign plans no experiment"):
        tt.tune(empty, store=tmp_path / "s.sqlite")
    assert not (tmp_path / "s.sqlite").exists()
    # A store of such a campaign, made before it was refused, is still read: no traceback.
    monkeypatch.setattr(session, "check_campaign", lambda *args, **kwargs: None)
    result = tt.tune(empty, store=tmp_path / "s.sqlite")
    assert result.complete and result.average_sn_increase_db is None
    assert main(["status", str(tmp_path / "s.sqlite")]) == 0
    assert "the campaign planned no experiment" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "s.sqlite"), "-o", str(tmp_path / "r.html")]) == 0
