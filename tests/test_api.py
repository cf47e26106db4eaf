"""The Python front door: tune(), resume(), load_campaign() and CampaignResult (docs/api.md)."""

from __future__ import annotations

import tomllib
from collections.abc import Iterator, Sequence

import pytest
from paper_campaign import analytic_paper_text

import taguchi_tune as tt
from taguchi_tune.backends.analytic import AnalyticBackend
from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest
from taguchi_tune.errors import InputError


def campaign_dict() -> dict:
    data = tomllib.loads(analytic_paper_text(**{"max_stages = 4": "max_stages = 2"}))
    data["doe2"]["enabled"] = False
    return data


class Unplugged(AnalyticBackend):
    """The analytic plant until ``after`` experiments, then the rig goes away."""

    def __init__(self, after: int) -> None:
        super().__init__()
        self.after = after

    def iter_results(self, requests: Sequence[ExperimentRequest]
                     ) -> Iterator[tuple[int, ExperimentOutcome]]:
        for i, outcome in super().iter_results(requests):
            if self.runs > self.after:
                raise ConnectionError("rig unplugged")
            yield i, outcome


def test_tune_a_dict_returns_a_typed_result(tmp_path):
    result = tt.tune(campaign_dict(), store=tmp_path / "a.sqlite")
    assert isinstance(result, tt.CampaignResult) and result.complete
    assert set(result.axes) == {"M2", "M5", "M7"}  # DOE-I only: the representatives
    m5 = result.axes["M5"]
    assert list(m5.final_gains) == ["KP", "KI", "KL", "KF"]  # the campaign file's order
    assert m5.sn_final > m5.sn_initial and result.final_gains["M5"] == dict(m5.final_gains)
    assert result.average_sn_increase_db == pytest.approx(
        sum(a.sn_increase_db for a in result.axes.values()) / 3)
    roles = {s.role for s in result.stages}
    assert roles == {"baseline", "stage", "confirmation"}
    confirmations = [s for s in result.stages if s.role == "confirmation"]
    assert all(result.stages[c.parent].role == "stage" for c in confirmations if c.parent)
    frame = result.to_pandas()
    assert len(frame) == len(result.experiments)
    assert {"gain.KP", "noise.feedrate", "status", "y"} <= set(frame.columns)
    assert result.plot().axes[0].get_ylabel() == "S/N (dB)"
    html = result.report(tmp_path / "a.html")
    assert "M5" in open(html, encoding="utf-8").read()


def test_a_store_made_from_python_resumes_to_the_uninterrupted_result(tmp_path):
    whole = tt.tune(campaign_dict(), store=tmp_path / "whole.sqlite")
    with pytest.raises(ConnectionError):
        tt.tune(campaign_dict(), store=tmp_path / "cut.sqlite", backend=Unplugged(after=50))
    cut = tt.CampaignResult.from_store(tmp_path / "cut.sqlite")
    assert not cut.complete and cut.status == "running"
    resumed = tt.resume(tmp_path / "cut.sqlite", backend=AnalyticBackend())
    assert resumed.complete and resumed.final_gains == whole.final_gains
    assert [e.key for e in resumed.experiments] == [e.key for e in whole.experiments]


def test_load_campaign_validates_mappings_and_files(tmp_path):
    config = tt.load_campaign(campaign_dict())
    assert [f.name for f in config.factor_list] == ["KP", "KI", "KL", "KF"]
    bad = campaign_dict()
    bad["factors"]["KP"]["bounds"] = [10, 1]
    with pytest.raises(InputError, match="factors.KP"):
        tt.load_campaign(bad)
    path = tmp_path / "c.toml"
    path.write_text(analytic_paper_text())
    assert tt.load_campaign(path).name == config.name
    with pytest.raises(InputError, match="needs a store path"):
        tt.tune(campaign_dict())
