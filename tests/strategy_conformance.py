"""What the strategy conformance suite (``tuning/test_strategy_conformance.py``) runs on.

A small campaign on the closed-form analytic backend — one axis, four gains (two integer, one
on a 0.5 grid, one on a 25 grid), three feedrates and a safety limit — for any registered
strategy; a backend that records every request it is given; a paced one that lets a campaign
be killed mid-run; and a tiny protocol driver (``propose -> measure``) for the purity checks.
Run as a script, it is the campaign process the suite kills with SIGKILL::

    python strategy_conformance.py STRATEGY STORE
"""

from __future__ import annotations

import importlib.util
import math
import sys
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from taguchi_tune.backends import ExperimentOutcome, ExperimentRequest
from taguchi_tune.backends.analytic import AnalyticBackend
from taguchi_tune.campaign.loop import experiment_key
from taguchi_tune.control.factors import Factor
from taguchi_tune.errors import InputError
from taguchi_tune.tuning import (
    Batch,
    Candidate,
    History,
    Measured,
    Proposal,
    Stop,
    StudyContext,
    StudySpec,
    Window,
    build_strategy,
)

EXAMPLES = Path(__file__).parents[1] / "examples" / "extending"

#: What a strategy with a budget may spend after the baseline in the suite's campaigns: small
#: (the GP is slow), and one Taguchi stage with its confirmation (27 + 3), so that a strategy
#: that falls back to the Taguchi rule (the twin, on a backend without traces) runs one.
BUDGET = 30
#: The campaign's safety limit, which every request must carry.
SAFETY = {"following_error_limit": 1234.0}
FACTORS = (Factor("KP", True, 20, 200), Factor("KI", True, 0, 10),
           Factor("KL", False, 0, 3000, 25.0), Factor("KF", False, 0, 600, 0.5))
INITIAL = {"KP": 60.0, "KI": 4.0, "KL": 800.0, "KF": 100.0}
WINDOWS = {"KP": [40, 70, 100], "KI": [1, 3, 5], "KL": [500, 1000, 1500],
           "KF": [100, 200, 300]}
NOISE = (1000.0, 2500.0, 5000.0)


def register_examples() -> None:
    """Import the documented example strategy and backend: importing registers them."""
    for name in ("coordinate_strategy", "bowl_backend"):
        if f"extending_{name}" in sys.modules:
            continue
        spec = importlib.util.spec_from_file_location(f"extending_{name}", EXAMPLES / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)


def campaign(strategy: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """The suite's campaign for ``strategy`` (``options``: its ``[doe1.options]`` table)."""
    factors = {f.name: {"integer": f.integer, "bounds": [f.lower, f.upper]}
               | ({"resolution": f.resolution} if f.resolution else {}) for f in FACTORS}
    return {"name": f"conformance {strategy}", "seed": 3, "backend": {"kind": "analytic"},
            "factors": factors, "axes": {"X": {"initial": INITIAL, "windows": WINDOWS}},
            "doe1": {"noise": {"feedrate": list(NOISE)}, "strategy": strategy,
                     "options": dict(options or {})},
            "safety": dict(SAFETY)}


def small_options(strategy: str) -> dict[str, Any]:
    """``{"budget": BUDGET}`` where the strategy takes a budget, else its defaults (``{}``)."""
    try:
        build_strategy(strategy, context({"budget": BUDGET}))
    except InputError as exc:
        if "budget" in str(exc):
            return {}
        raise
    return {"budget": BUDGET}


class Recording(AnalyticBackend):
    """The analytic backend, keeping every request it is checked with or runs."""

    def __init__(self, pace_s: float = 0.0) -> None:
        super().__init__()
        self.pace_s = pace_s
        self.checked: list[ExperimentRequest] = []
        self.ran: list[ExperimentRequest] = []

    def check(self, requests: Sequence[ExperimentRequest]) -> None:
        """Keep the requests, accept them all."""
        self.checked.extend(requests)

    def iter_results(self, requests: Sequence[ExperimentRequest]
                     ) -> Iterator[tuple[int, ExperimentOutcome]]:
        """Run each request (``pace_s`` apart: a rig is slow), keeping it."""
        for index, outcome in super().iter_results(requests):
            self.ran.append(requests[index])
            time.sleep(self.pace_s)
            yield index, outcome


# The protocol driver: a study measured on the analytic model, no engine, no store.

SPEC = StudySpec("DOE-I X", "doe1/X", ("X",), FACTORS, "feedrate", NOISE, "axis")


def context(options: dict[str, Any] | None = None, seed: int = 5) -> StudyContext:
    """The study context the suite builds strategies from (``options``: their own table)."""
    by_name = {f.name: f for f in FACTORS}
    windows = {("X", name): Window.of(by_name[name], levels) for name, levels in WINDOWS.items()}
    return StudyContext(windows, {"options": dict(options or {})}, "DOE-I X", "per-axis", seed)


#: The analytic backend's closed-form model, which :func:`measure` and :func:`start` evaluate.
_MODEL = AnalyticBackend().model


def _y(gains: dict[str, float], feedrate: float) -> float:
    return math.nan if _MODEL.trips(gains) else _MODEL.y("X", gains, {"feedrate": feedrate})


def measure(batch: Batch) -> Measured:
    """The batch measured on the analytic model (NaN where it trips)."""
    y = np.array([[_y(c.gains["X"], f) for f in NOISE] for c in batch.candidates])
    keys = tuple(experiment_key(batch, c, j + 1)
                 for c in batch.candidates for j in range(len(NOISE)))
    return Measured(batch, {"X": y}, tripped=int(np.isnan(y).sum()), keys=keys)


def start() -> History:
    """The study's history before its first batch: the starting gains measured."""
    return History(SPEC, SPEC.measurement({"X": INITIAL}, {"X": [_y(INITIAL, f) for f in NOISE]}))


def drive(strategy: Any, limit: int = 60) -> tuple[History, list[Proposal]]:
    """Run ``strategy`` to its stop; return the final history and every proposal it made."""
    history, proposals = start(), []
    for _ in range(limit):
        proposal = strategy.propose(history)
        proposals.append(proposal)
        if isinstance(proposal.next, Stop):
            return history, proposals
        history = history.then(measure(proposal.next))
    raise AssertionError(f"no stop after {limit} batches")


def _campaign_process(strategy: str, store: str) -> None:
    import taguchi_tune as tt

    register_examples()
    warnings.simplefilter("ignore")
    tt.tune(campaign(strategy, small_options(strategy)), store=store,
            backend=Recording(pace_s=0.02))


__all__ = ["BUDGET", "SAFETY", "FACTORS", "Candidate", "Recording", "campaign", "context",
           "drive", "measure", "register_examples", "small_options", "start"]

if __name__ == "__main__":
    _campaign_process(sys.argv[1], sys.argv[2])


def canon(value: Any) -> Any:
    """A proposal as plain, exactly comparable data (arrays as lists, floats bit for bit)."""
    if is_dataclass(value) and not isinstance(value, type):
        return {"type": type(value).__name__, **{k: canon(v) for k, v in asdict(value).items()}}
    if isinstance(value, dict):
        return {str(k): canon(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [canon(v) for v in value]
    if isinstance(value, np.ndarray):
        return canon(value.tolist())
    if isinstance(value, float | np.floating):
        return float(value).hex() if math.isfinite(value) else repr(float(value))
    return value
