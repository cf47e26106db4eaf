"""What the backend is asked to accept before a campaign runs is what the loop later sends.

:func:`~taguchi_tune.campaign.procedure.planned_requests` and the study loop share one request
builder (campaign/requests.py): every planned request must be, field for field, the request
the engine sends under the same key when the campaign runs, on the packaged paper campaign
and on a generic two-axis campaign with free factor names and Design of Experiment II.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pytest
from paper_campaign import analytic_paper_text
from strategy_conformance import register_examples

from taguchi_tune.backends.base import ExperimentBackend, ExperimentRequest
from taguchi_tune.campaign.config import load_campaign
from taguchi_tune.campaign.engine import CampaignEngine
from taguchi_tune.campaign.memory_store import InMemoryStore
from taguchi_tune.campaign.procedure import planned_requests
from taguchi_tune.campaign.session import make_backend

GENERIC = """
name = "two rigs"
seed = 5
[backend]
kind = "bowl"
target = { Pgain = 42.0, FF1 = 2.7 }
[safety]
following_error_limit = 3.0
[factors.Pgain]
integer = false
bounds = [1, 300]
resolution = 0.5
[factors.FF1]
integer = false
bounds = [0, 10]
resolution = 0.01
[axes.X]
initial = { Pgain = 40, FF1 = 3 }
windows = { Pgain = [20, 40, 60], FF1 = [2.0, 3.0, 4.0] }
[axes.Y]
initial = { Pgain = 50, FF1 = 3.5 }
windows = { Pgain = [30, 50, 70], FF1 = [2.5, 3.5, 4.5] }
[doe1]
noise = { feedrate = [1000, 2000] }
max_stages = 1
[doe2]
enabled = true
mode = "both"
stages = 1
noise = { feed = [500, 1500, 2500] }
"""


class Recording:
    """A backend that remembers every request it is sent, by key (the first time)."""

    def __init__(self, inner: ExperimentBackend) -> None:
        self.inner = inner
        self.sent: dict[str, ExperimentRequest] = {}

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def run_batch(self, requests: Sequence[ExperimentRequest], **kwargs: Any) -> Any:
        for r in requests:
            self.sent.setdefault(r.key, r)
        return self.inner.run_batch(requests, **kwargs)


def _texts() -> dict[str, str]:
    return {"paper": analytic_paper_text(**{"max_stages = 4": "max_stages = 1",
                                            "stages = 2": "stages = 1"}),
            "generic": GENERIC}


@pytest.mark.parametrize("which", ["paper", "generic"])
def test_the_planned_requests_are_those_the_loop_sends(which, tmp_path):
    register_examples()  # the bowl backend of docs/extending.md
    path = tmp_path / "c.toml"
    path.write_text(_texts()[which])
    config, _ = load_campaign(path)
    planned = planned_requests(config)
    backend = Recording(make_backend(config, tmp_path / "c.sqlite"))
    CampaignEngine(config, InMemoryStore(config.name), backend).run()  # type: ignore[arg-type]
    # Every study's baseline: Design of Experiment I per group, then the initial gains of
    # Design of Experiment II, each at every noise level of its design.
    doe1 = [f"doe1/{g.representative}/initial/n{j}" for g in config.all_groups.values()
            for j in range(1, len(config.doe1.noise[next(iter(config.doe1.noise))]) + 1)]
    doe2 = [f"doe2/initial/n{j}" for j in range(1, 4)]
    assert [r.key for r in planned] == doe1 + doe2
    for request in planned:
        assert backend.sent[request.key] == request, request.key
    assert {r.mode for r in planned} == {"axis", "machine"}
    if which == "generic":
        assert planned[0].safety == {"following_error_limit": 3.0}
        assert planned[-1].noise == {"feed": 2500.0} and planned[-1].axes == ("X", "Y")
