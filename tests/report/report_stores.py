"""Campaign stores for the report tests, made by running the real engine on test backends.

(Imported by ``conftest.py``, which provides them as session fixtures.)

* ``traced_store``: a shortened paper campaign (Design of Experiment I and II) on the analytic
  backend, wrapped so that every experiment logs traces under the names of the built-in
  simulator (``t``, ``<axis>.position_error``, ``<axis>.velocity_error``, and for machine runs
  the tool path, tilt and contour error), like the demo.
* ``plain_store``: the same campaign with no traces (as the analytic, external and manual
  backends store them).
* ``unfinished_store``: a campaign interrupted in its second stage, with failed experiments
  whose backend messages contain markup.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from paper_campaign import SIMULATOR_BACKEND, paper_campaign_text

from taguchi_tune.backends.analytic import AnalyticBackend
from taguchi_tune.backends.base import ExperimentBackend, ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign.config import load_campaign
from taguchi_tune.campaign.engine import CampaignEngine
from taguchi_tune.campaign.store import CampaignStore

EVIL = "<script>alert('x')</script>"



campaign_text = paper_campaign_text


#: The paper campaign made quick: analytic plant, fewer stages, the per-axis DOE-II only.
QUICK = {
    SIMULATOR_BACKEND: 'kind = "analytic"',
    "max_stages = 4": "max_stages = 2",
    'mode = "both"': 'mode = "paper"',
    "stages = 2": "stages = 1",
}


def synthetic_traces(request: ExperimentRequest, y: float | None, n: int = 200
                     ) -> dict[str, np.ndarray]:
    """Traces shaped like the simulator's: errors that scale with y, a tilting tool path."""
    t = np.arange(n, dtype=np.float32) * np.float32(0.05)
    scale = 1.0 if y is None else 40.0 * y
    out: dict[str, np.ndarray] = {"t": t}
    for k, axis in enumerate(request.axes):
        phase = 0.3 * k
        out[f"{axis}.command"] = (1000 * np.sin(t + phase)).astype(np.float32)
        out[f"{axis}.position_error"] = (scale * np.sin(3 * t + phase)).astype(np.float32)
        out[f"{axis}.velocity_error"] = (0.5 * scale * np.cos(3 * t + phase)).astype(np.float32)
    if request.mode == "machine":
        s = np.linspace(0.0, 1.0, n, dtype=np.float32)
        out["tool.x"] = (100 * np.cos(np.pi * s)).astype(np.float32)
        out["tool.y"] = (100 * np.sin(np.pi * s)).astype(np.float32)
        out["tool.z"] = (20 * s).astype(np.float32)
        out["tool.tilt_deg"] = (90 * s).astype(np.float32)
        out["contour_error_mm"] = (0.01 * scale * (1 + np.sin(6 * s))).astype(np.float32)
    return out


class TracingBackend(ExperimentBackend):
    """The analytic backend, with traces added to every outcome (as the simulator logs)."""

    name = "tracing"

    def __init__(self) -> None:
        self.inner = AnalyticBackend()

    def iter_results(self, requests: Sequence[ExperimentRequest]
                     ) -> Iterator[tuple[int, ExperimentOutcome]]:
        for i, outcome in self.inner.iter_results(requests):
            traces = synthetic_traces(requests[i], outcome.y)
            yield i, ExperimentOutcome(outcome.status, outcome.y, outcome.y_axes,
                                       outcome.metrics, traces, outcome.message)

    def describe(self) -> dict[str, object]:
        return {**self.inner.describe(), "name": self.name}


class FlakyBackend(ExperimentBackend):
    """The analytic backend where every 5th experiment fails with a markup-laden message and
    the whole batch stops (like a lost connection) after ``stop_after`` experiments."""

    name = "flaky"

    def __init__(self, stop_after: int) -> None:
        self.inner = AnalyticBackend()
        self.count = 0
        self.stop_after = stop_after

    def iter_results(self, requests: Sequence[ExperimentRequest]
                     ) -> Iterator[tuple[int, ExperimentOutcome]]:
        for i, outcome in self.inner.iter_results(requests):
            if self.count >= self.stop_after:
                raise ConnectionError("rig went away")
            self.count += 1
            if self.count % 5 == 0:
                outcome = ExperimentOutcome.failed(f"drive fault {EVIL} & <b>E42</b>")
            yield i, outcome


def run_campaign(tmp: Path, text: str, backend: ExperimentBackend) -> Path:
    toml = tmp / "campaign.toml"
    toml.write_text(text)
    config, _ = load_campaign(str(toml))
    path = tmp / "campaign.sqlite"
    with CampaignStore.create(path, config.name, config.model_dump(mode="json"), text) as store:
        try:
            CampaignEngine(config, store, backend).run()
        except ConnectionError:
            pass  # the unfinished campaign: the store keeps what was done
    return path


#: A user-chosen axis name with markup and a mathtext trigger for matplotlib.
EVIL_AXIS = "X$1$<script>alert('axis')</script>"
#: A factor name with markup (a store written by another tool, not the engine).
EVIL_FACTOR = "<script>alert('factor')</script>"


def make_handmade_store(folder: Path) -> Path:
    """A store written directly through the store API, as another tool could: an L4(2^3) on
    one axis whose names carry markup, an external backend, one failed run, no summary."""
    from taguchi_tune.doe.analysis import analyze
    from taguchi_tune.doe.arrays import get_array

    path = folder / "handmade.sqlite"
    array = get_array("L4")
    factors = ["KP", "KI", EVIL_FACTOR]
    windows = {"KP": [40.0, 80.0], "KI": [1.0, 3.0], EVIL_FACTOR: [0.0, 1.0]}
    loads = [1.0, 2.0]
    config = {"backend": {"kind": "external"}, "machine": {"kind": "rig"}}
    with CampaignStore.create(path, f"Handmade {EVIL}", config, "") as store:
        plan = {"design": {"array": array.name, "axes": [EVIL_AXIS], "mode": "axis",
                           "noise": {"load": loads},
                           "columns": {f"{EVIL_AXIS}.{f}": i + 1 for i, f in enumerate(factors)}},
                "windows": {f"{EVIL_AXIS}.{f}": v for f, v in windows.items()}}
        stage_id = store.add_stage(0, f"Stage {EVIL} stage 1", "stage", plan,
                                   study=f"Stage {EVIL}")
        requests = []
        for r in range(array.runs):
            codes = array.matrix[r]
            gains = {"KP": windows["KP"][codes[0] - 1], "KI": windows["KI"][codes[1] - 1]}
            for j, load in enumerate(loads):
                requests.append(ExperimentRequest(key=f"h/r{r + 1}/n{j + 1}", axes=(EVIL_AXIS,),
                                                  gains={EVIL_AXIS: gains}, noise={"load": load}))
        records = store.plan_experiments(stage_id, requests)
        store.claim([rec.id for rec in records])
        y = np.array([[0.2, 0.3], [0.1, 0.15], [0.4, 0.5], [0.05, 0.08]])
        for rec in records:
            r, j = divmod(rec.seq, len(loads))
            if (r, j) == (2, 1):
                outcome = ExperimentOutcome.failed(f"rig said {EVIL}")
            else:
                outcome = ExperimentOutcome("done", float(y[r, j]))
            store.record(rec.id, outcome)
        y[2, 1] = 10 * y.max()  # the engine's penalty for the failed run
        table = {f: array.matrix[:, i] for i, f in enumerate(factors)}
        table |= {"y1": y[:, 0], "y2": y[:, 1]}
        analysis = analyze(table, factors, ["y1", "y2"], level_values=windows)
        store.update_stage(stage_id, analysis={EVIL_AXIS: analysis.to_dict()}, status="done")
    return path
