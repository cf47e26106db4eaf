"""The conformance suite every experiment backend must pass (after Optuna's ``STORAGE_MODES``).

``assert_conforms(backend, requests)`` checks the contract of
:class:`taguchi_tune.backends.ExperimentBackend`: outcomes come back in request order and one
per request, ``iter_results`` yields each index exactly once, the progress callback sees every
result as it completes, failing experiments never raise, statuses are valid and a done outcome
has a finite y (per-axis y for every axis of a multi-axis request), ``describe()`` is a JSON
document naming the backend, and a request run again measures the same (exactly, for a backend
that says it is ``deterministic`` or a plant program that is; the same status on a real-time
rig). ``test_conformance.py`` runs it for every registered backend kind and for every entry of
``BACKEND_MODES``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from taguchi_tune.backends import ExperimentBackend, ExperimentOutcome, ExperimentRequest

STATUSES = ("done", "failed", "tripped")


def sample_requests() -> list[ExperimentRequest]:
    """Four experiments: three single-axis feedrate levels (Table 2) and one two-axis run."""
    single = [
        ExperimentRequest(
            key=f"doe1/M5/s1/r{row}/f{level}",
            axes=("M5",),
            gains={"M5": {"KP": kp, "KI": ki, "KL": kl, "KF": kf}},
            noise={"feedrate": feedrate},
        )
        for row, level, kp, ki, kl, kf, feedrate in [
            (1, 1, 40, 1, 500, 100, 1350.0),
            (5, 2, 70, 3, 1500, 100, 4000.0),
            (8, 3, 100, 3, 500, 300, 6800.0),
        ]
    ]
    machine = ExperimentRequest(
        key="doe2/s1/r1/f1",
        axes=("M4", "M5"),
        gains={a: {"KP": 80, "KI": 4, "KL": 800, "KF": 100} for a in ("M4", "M5")},
        noise={"feedrate": 4000.0},
        mode="machine",
    )
    return [*single, machine]


def check_outcome(request: ExperimentRequest, outcome: ExperimentOutcome) -> None:
    """One outcome obeys the contract for its request."""
    assert isinstance(outcome, ExperimentOutcome), type(outcome)
    assert outcome.status in STATUSES
    assert isinstance(outcome.message, str)
    if outcome.status == "done":
        assert outcome.y is not None and math.isfinite(outcome.y)
        if len(request.axes) > 1 and outcome.y_axes is not None:
            assert set(outcome.y_axes) == set(request.axes)
            assert all(math.isfinite(v) for v in outcome.y_axes.values())
    else:
        assert outcome.message, "a failed or tripped outcome says why"


def assert_conforms(
    backend: ExperimentBackend, requests: Sequence[ExperimentRequest], repeatable: bool = True
) -> list[ExperimentOutcome]:
    """Run the whole contract against ``backend``; return the batch outcomes.

    ``repeatable=False`` (a real-time rig) compares a rerun's status only; a backend that
    declares itself ``deterministic`` is always held to the same y.
    """
    assert isinstance(backend.name, str) and backend.name
    description = backend.describe()
    assert isinstance(description, dict) and description["name"] == backend.name
    json.dumps(description)  # a JSON document: the report stores it as it is

    seen: list[tuple[int, ExperimentOutcome]] = []
    outcomes = backend.run_batch(requests, on_result=lambda i, o: seen.append((i, o)))
    assert len(outcomes) == len(requests)
    assert sorted(i for i, _ in seen) == list(range(len(requests)))
    for index, outcome in seen:  # the callback saw exactly what the batch returned
        assert outcomes[index] is outcome
    for request, outcome in zip(requests, outcomes, strict=True):
        check_outcome(request, outcome)

    indices = [i for i, _ in backend.iter_results(requests)]
    assert sorted(indices) == list(range(len(requests)))

    # Same order as the requests: each outcome is the one its request gets when run alone.
    for request, outcome in zip(requests, outcomes, strict=True):
        (alone,) = backend.run_batch([request])
        assert alone.status == outcome.status, (request.key, alone.message, outcome.message)
        if repeatable or backend.deterministic:
            assert alone.y == outcome.y, request.key

    assert backend.run_batch([]) == []
    backend.close()
    backend.close()  # idempotent
    return outcomes
