"""Stores and campaigns for the live-view tests.

* :func:`quick_store`: the report tests' quick campaign (analytic plant, simulator-like traces).
* :func:`make_evil_store`: a store written through the store API whose campaign, stage, axis,
  factor and message texts carry markup, quotes and control characters.
* :data:`PACED_CAMPAIGN` and ``python serve_stores.py run CAMPAIGN STORE PACE``: a small
  simulator campaign run from Python in another process, each batch paced so that a browser
  sees it progress (``PACE`` seconds per experiment).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

# Run as a script (``serve_stores.py run``) too: the tests' shared campaigns are one folder up.
if str(Path(__file__).resolve().parents[1]) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from paper_campaign import m5_campaign_text  # noqa: E402

if TYPE_CHECKING:
    from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest

#: A name with every kind of trouble: markup, both quotes, an ampersand, control characters.
EVIL = "<script>alert(\"x\")</script> 'q' & \x1b[31m\x07\x00end"

#: A one-axis simulator campaign: three Design-of-Experiment-I stages on an L9 (about 100
#: experiments), no Design of Experiment II: ``examples/eclipse_m5.toml`` under a name with markup.
PACED_CAMPAIGN = m5_campaign_text(**{'name = "Eclipse M5"': 'name = "Live M5 <b>bold</b>"'})


def quick_store(folder: Path) -> Path:
    """The report tests' quick paper campaign, complete, with traces on every run."""
    from report_stores import QUICK, TracingBackend, campaign_text, run_campaign

    return run_campaign(folder, campaign_text(**QUICK), TracingBackend())


def make_evil_store(folder: Path) -> Path:
    """A one-stage L4 campaign written through the store API, every free text :data:`EVIL`."""
    from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest
    from taguchi_tune.campaign.store import CampaignStore
    from taguchi_tune.doe.arrays import get_array

    path = folder / "evil.sqlite"
    axis, factor = f"A{EVIL}", f"F{EVIL}"
    array = get_array("L4")
    windows = {"KP": [40.0, 80.0], factor: [1.0, 3.0]}
    config = {"backend": {"kind": f"external{EVIL}"}, "quality": {"sn": "smaller"}}
    with CampaignStore.create(path, f"Campaign {EVIL}", config, "") as store:
        plan = {"design": {"array": "L4", "axes": [axis], "mode": "axis",
                           "noise": {f"n{EVIL}": [1.0, 2.0]}},
                "windows": {f"{axis}.{f}": v for f, v in windows.items()}}
        stage_id = store.add_stage(0, f"Stage {EVIL}", "stage", plan, study=f"S{EVIL}")
        requests = [ExperimentRequest(key=f"k{EVIL}/r{r + 1}/n{j + 1}", axes=(axis,),
                                      gains={axis: {"KP": windows["KP"][array.matrix[r][0] - 1],
                                                    factor: windows[factor][
                                                        array.matrix[r][1] - 1]}},
                                      noise={f"n{EVIL}": float(j + 1)})
                    for r in range(array.runs) for j in range(2)]
        records = store.plan_experiments(stage_id, requests)
        store.claim([rec.id for rec in records])
        for rec in records:
            if rec.seq == 3:
                outcome = ExperimentOutcome("tripped", None, message=f"trip {EVIL}")
            elif rec.seq == 5:
                outcome = ExperimentOutcome.failed(f"fault {EVIL}")
            else:
                t = np.linspace(0, 1, 50)
                outcome = ExperimentOutcome("done", 0.1 + 0.01 * rec.seq, traces={
                    "t": t, f"{axis}.command": np.sin(t), f"{axis}.position_error": 0.1 * t})
            store.record(rec.id, outcome)
        store.set_failure(f"failure {EVIL}")
    return path


def _paced_backend(pace: float) -> object:
    from taguchi_tune.backends.base import ExperimentBackend
    from taguchi_tune.backends.simulator import SimulatorBackend

    class Paced(ExperimentBackend):
        name = "simulator"
        deterministic = True

        def __init__(self) -> None:
            self.inner = SimulatorBackend(seed=7, unit_variation=False)

        def describe(self) -> dict[str, object]:
            return self.inner.describe()

        def check(self, requests: Sequence[ExperimentRequest]) -> None:
            self.inner.check(requests)

        def iter_results(self, requests: Sequence[ExperimentRequest]
                         ) -> Iterator[tuple[int, ExperimentOutcome]]:
            for i, outcome in self.inner.iter_results(requests):
                time.sleep(pace)
                yield i, outcome

    return Paced()


def run_paced(campaign: str, store: str, pace: float) -> None:
    """Run ``campaign`` into ``store`` from Python, each experiment taking ``pace`` s more."""
    from taguchi_tune.campaign.session import start_campaign

    start_campaign(campaign, store, backend=_paced_backend(pace))  # type: ignore[arg-type]


def run_cli_paced(pace: float, argv: Sequence[str]) -> int:
    """The real command line, ``taguchi-tune ARGV``, each simulated experiment ``pace`` s longer.

    A fast machine finishes :data:`PACED_CAMPAIGN` in a second or two; the pace keeps it running
    long enough for a test to stop it in the middle, whatever the machine.
    """
    from taguchi_tune.backends.simulator import SimulatorBackend
    from taguchi_tune.cli import main

    unpaced = SimulatorBackend.iter_results

    def paced(self: SimulatorBackend, requests: Sequence[ExperimentRequest]
              ) -> Iterator[tuple[int, ExperimentOutcome]]:
        for i, outcome in unpaced(self, requests):
            time.sleep(pace)
            yield i, outcome

    SimulatorBackend.iter_results = paced  # type: ignore[method-assign]
    return main(argv)


if __name__ == "__main__":
    if sys.argv[1] == "run":
        run_paced(sys.argv[2], sys.argv[3], float(sys.argv[4]))
    elif sys.argv[1] == "cli":
        raise SystemExit(run_cli_paced(float(sys.argv[2]), sys.argv[3:]))
