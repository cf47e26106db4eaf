"""Every registered strategy passes the same conformance suite (docs/extending.md).

Parametrised over :func:`taguchi_tune.tuning.strategies`, so a strategy registered later — a
built-in module, an entry point, or the documented example that this module registers through
the public :func:`taguchi_tune.tuning.register` by importing it — is tested without editing a
list. On a small campaign of the analytic backend (``strategy_conformance.py``) each strategy
must be:

* pure: the same history gives the same proposal, from the instance that has since seen more
  and from a fresh one (what lets the engine rebuild it from the store);
* resumable: a campaign killed with SIGKILL mid-run and resumed ends with the same result and
  the same experiments as an uninterrupted one;
* inside the bounds and on the grid: every gain the backend is asked to run lies inside its
  factor's bounds and on its integer or resolution grid, and the adopted gains were measured;
* within its budget: a ``budget`` option (where the strategy has one) caps what it spends;
* safe: every request the backend checks or runs carries the campaign's safety limits.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import strategy_conformance as sc
from cli_runs import done_count

import taguchi_tune as tt
from taguchi_tune.tuning import build_strategy, strategies

sc.register_examples()
NAMES = strategies()
BASELINE = 3  # the starting gains at the three feedrates



def assert_on_grid(key: str, gains_by_axis: Any) -> None:
    """Every factor of every axis given, inside its bounds, on its integer or resolution grid."""
    factors = {f.name: f for f in sc.FACTORS}
    for axis, gains in gains_by_axis.items():
        assert list(gains) == list(factors), key
        for g, v in gains.items():
            f = factors[g]
            assert f.lower <= v <= f.upper, f"{key}: {axis}.{g} = {v} out of bounds"
            if f.integer:
                assert v == int(v), f"{key}: {axis}.{g} = {v} not an integer"
            elif f.resolution:
                steps = v / f.resolution
                assert abs(steps - round(steps)) < 1e-9, f"{key}: {axis}.{g} = {v} off grid"


@cache
def _tuned(name: str, folder: str) -> tuple[tt.CampaignResult, sc.Recording]:
    backend = sc.Recording()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a wild trial's extreme S/N is a warning, not a fault
        result = tt.tune(sc.campaign(name, sc.small_options(name)),
                         store=Path(folder) / f"{name}.sqlite", backend=backend)
    return result, backend


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory):
    """``tuned(name)``: the suite's campaign run to its end with ``name``, and what it ran."""
    folder = str(tmp_path_factory.mktemp("tuned"))
    return lambda name: _tuned(name, folder)


def test_the_documented_example_is_registered():
    assert "coordinate" in NAMES


@pytest.mark.parametrize("name", NAMES)
def test_pure(name):
    options = sc.small_options(name)
    strategy = build_strategy(name, sc.context(options))
    history, proposals = sc.drive(strategy)
    assert len(history.batches) >= 1, "the strategy measured nothing"
    for n, said in enumerate(proposals):
        part = history.upto(n)
        assert sc.canon(strategy.propose(part)) == sc.canon(said), \
            f"batch {n + 1}: not what it said"
        fresh = build_strategy(name, sc.context(options))
        assert sc.canon(fresh.propose(part)) == sc.canon(said), \
            f"batch {n + 1}: a fresh one differs"
    assert sc.canon(build_strategy(name, sc.context(options)).result(history)) == sc.canon(
        strategy.result(history))
    # What it proposes is already inside the bounds and on the grid (not left to the engine).
    for proposal in proposals:
        for candidate in getattr(proposal.next, "candidates", ()):
            assert_on_grid(f"{proposal.next.key}/{candidate.label}", candidate.gains)


@pytest.mark.parametrize("name", NAMES)
def test_bounds_grid_and_measured_result(name, tuned):
    result, backend = tuned(name)
    assert result.complete and backend.ran
    for request in [*backend.checked, *backend.ran]:
        assert_on_grid(request.key, request.gains)
    # The adopted gains are a measured gain set, never an unmeasured prediction.
    measured = [dict(r.gains["X"]) for r in backend.ran]
    assert dict(result.final_gains["X"]) in measured


@pytest.mark.parametrize("name", NAMES)
def test_budget(name, tuned):
    options = sc.small_options(name)
    if "budget" not in options:
        pytest.skip(f"strategy {name} has no budget option (its own options bound its cost)")
    result, backend = tuned(name)
    spent = len(result.experiments) - BASELINE
    assert 0 < spent <= options["budget"], spent
    assert len(backend.ran) == len(result.experiments)  # nothing run twice or off the books


@pytest.mark.parametrize("name", NAMES)
def test_safety_limits_on_every_request(name, tuned):
    result, backend = tuned(name)
    # The backend checks the study's first experiments before the store exists (docs/
    # backends.md, "Check before run"), and every request it runs carries the limits it must
    # enforce or refuse.
    assert backend.checked and backend.ran
    for request in [*backend.checked, *backend.ran]:
        assert dict(request.safety) == sc.SAFETY, request.key


def _experiments(result: tt.CampaignResult) -> list[tuple[Any, ...]]:
    return sorted((e.key, sc.canon(e.gains), sc.canon(e.noise), e.status, sc.canon(e.y), e.stage)
                  for e in result.experiments)


@pytest.mark.parametrize("name", NAMES)
def test_resume_after_kill_nine(name, tuned, tmp_path):
    reference, _ = tuned(name)
    done = sum(e.status == "done" for e in reference.experiments)
    store = tmp_path / "killed.sqlite"
    proc = subprocess.Popen([sys.executable, sc.__file__, name, str(store)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while done_count(store) < done // 2 and proc.poll() is None:
        assert time.monotonic() < deadline, "the campaign never got going"
        time.sleep(0.005)
    assert proc.poll() is None, f"the campaign ended before it could be killed: {proc.stderr}"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 0 < done_count(store) < done
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        resumed = tt.resume(store, backend=sc.Recording())
    assert resumed.complete
    assert resumed.final_gains == reference.final_gains
    assert resumed.axes == reference.axes
    assert _experiments(resumed) == _experiments(reference)
    assert [(s.name, s.role, s.status, s.gain_db) for s in resumed.stages] == [
        (s.name, s.role, s.status, s.gain_db) for s in reference.stages]
