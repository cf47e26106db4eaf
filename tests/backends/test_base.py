"""The interface's value types and the parallel helper."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from taguchi_tune.backends import (
    ExperimentOutcome,
    ExperimentRequest,
    SingleRunBackend,
    iter_parallel,
)


def req(key: str = "k", **gains: float) -> ExperimentRequest:
    return ExperimentRequest(key=key, axes=("M5",), gains={"M5": gains or {"KP": 1.0}})


def test_request_normalises_and_round_trips():
    r = ExperimentRequest(key="k", axes=["M1", "M2"], mode="machine", noise={"feedrate": 1350},
                          gains={"M2": {"KF": 3, "KP": np.int64(60)}, "M1": {"KP": 50.0}})
    assert r.axes == ("M1", "M2")
    # The caller's factor order is kept (the campaign file's order), values become floats.
    assert list(r.gains["M2"]) == ["KF", "KP"] and isinstance(r.gains["M2"]["KP"], float)
    assert ExperimentRequest.from_dict(r.to_dict()) == r


def test_request_takes_free_factor_names_and_safety_limits():
    r = ExperimentRequest(key="k", axes=("x",), gains={"x": {"Pgain": 2.5, "FF1": 1.0}},
                          safety={"following_error_limit": 0.5})
    assert dict(r.gains["x"]) == {"Pgain": 2.5, "FF1": 1.0}
    assert r.to_dict()["safety"] == {"following_error_limit": 0.5}
    assert ExperimentRequest.from_dict(r.to_dict()) == r
    with pytest.raises(ValueError):
        ExperimentRequest(key="k", axes=("x",), gains={"x": {"Pgain": 1.0}},
                          safety={"following_error_limit": math.inf})


@pytest.mark.parametrize(
    "kwargs",
    [
        {"key": ""},
        {"axes": ()},
        {"axes": ("M5", "M5")},
        {"gains": {}},
        {"gains": {"M5": {"": 1.0}}},
        {"gains": {"M5": {"KP": float("nan")}}},
        {"gains": {"M5": {"KP": True}}},
        {"gains": {"M5": {"KP": 1.0}, "M6": {"KP": 1.0}}},
        {"noise": {"feedrate": float("inf")}},
        {"mode": "both"},
    ],
)
def test_request_rejects_malformed_fields(kwargs):
    base = {"key": "k", "axes": ("M5",), "gains": {"M5": {"KP": 1.0}}}
    with pytest.raises(ValueError):
        ExperimentRequest(**{**base, **kwargs})


def test_outcome_rules():
    assert ExperimentOutcome("done", y_axes={"M1": 1.0, "M2": 2.0}).y == 1.5
    assert ExperimentOutcome("done", y=3, y_axes={"M1": 1.0}).y == 3.0  # given y is kept
    assert ExperimentOutcome("tripped", message="FE").y is None
    assert ExperimentOutcome.failed("boom", attempt=2).metrics == {"attempt": 2}
    for bad in ({"status": "done"}, {"status": "done", "y": math.nan}, {"status": "ok", "y": 1},
                {"status": "done", "y_axes": {}}):
        with pytest.raises(ValueError):
            ExperimentOutcome(**bad)


class Sleepy(SingleRunBackend):
    """Sleeps KP/1000 s, so later requests can finish first; KP < 0 raises."""

    name = "sleepy"

    def __init__(self, workers: int) -> None:
        super().__init__(workers)
        self.threads: set[str] = set()

    def run_one(self, request: ExperimentRequest) -> ExperimentOutcome:
        kp = request.gains["M5"]["KP"]
        if kp < 0:
            raise RuntimeError("rig offline")
        self.threads.add(threading.current_thread().name)
        time.sleep(kp / 1000.0)
        return ExperimentOutcome("done", y=kp)


def test_parallel_results_arrive_as_they_finish_and_return_in_order():
    backend = Sleepy(workers=3)
    requests = [req("a", KP=300), req("b", KP=1), req("c", KP=-1)]
    order = [i for i, _ in backend.iter_results(requests)]
    assert sorted(order) == [0, 1, 2] and order[-1] == 0  # the slow one finished last
    outcomes = backend.run_batch(requests)
    assert [o.y for o in outcomes[:2]] == [300.0, 1.0]
    assert (outcomes[2].status, outcomes[2].message) == ("failed", "RuntimeError: rig offline")
    assert len(backend.threads) >= 2
    assert backend.describe() == {"name": "sleepy", "workers": 3}


def test_one_worker_runs_in_order_in_the_calling_thread():
    backend = Sleepy(workers=1)
    assert [i for i, _ in backend.iter_results([req("a", KP=5), req("b", KP=1)])] == [0, 1]
    assert backend.threads == {threading.current_thread().name}


def test_stopping_early_cancels_what_has_not_started():
    started = []

    def run_one(request: ExperimentRequest) -> ExperimentOutcome:
        started.append(request.key)
        time.sleep(0.05)
        return ExperimentOutcome("done", y=1.0)

    results = iter_parallel(run_one, [req(str(i)) for i in range(20)], max_workers=2)
    next(results)
    results.close()
    assert len(started) < 20


def test_non_outcome_return_is_a_failure():
    (outcome,) = [o for _, o in iter_parallel(lambda r: 0.5, [req()])]  # type: ignore[arg-type]
    assert outcome.status == "failed" and "not an ExperimentOutcome" in outcome.message
    with pytest.raises(ValueError):
        list(iter_parallel(lambda r: ExperimentOutcome("done", y=1), [req()], max_workers=0))
