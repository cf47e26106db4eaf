"""Every backend's traces in the report: the names its describe() gives, read by role.

The simulator logs ``t``, command, position error and velocity error; LinuxCNC command,
feedback, velocity and output every servo period without a time column; an external program
any of the standard names (docs/backends.md, "Traces"). Each report plots command against
feedback and the following error, for the starting gains, the stages' chosen gains and the
start against the final gains at every noise level.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import taguchi_tune as tt
from taguchi_tune.backends.analytic import AnalyticBackend
from taguchi_tune.backends.external import ExternalProgramBackend
from taguchi_tune.backends.simulator import SimulatorBackend
from taguchi_tune.backends.traces import ROLES, STANDARD, TraceNames, describe_traces
from taguchi_tune.report import write_report
from taguchi_tune.report.model import load_report_model

RIG = Path(__file__).resolve().parents[2] / "examples" / "pid_rig" / "rig.py"


def test_linuxcnc_names_give_seconds_from_the_period_and_the_error_from_command_feedback():
    names = TraceNames.of(describe_traces({"{axis}.command": "command",
                                           "{axis}.feedback": "feedback",
                                           "{axis}.output": "output"}, period_s=0.001))
    command = np.array([0.0, 1.0, 2.0, 3.0])
    feedback = np.array([0.0, 0.5, 1.75, 3.0])
    arrays = {"X.command": command, "X.feedback": feedback, "X.output": np.ones(4)}
    assert np.array_equal(names.signal(arrays, "X", "following_error"), command - feedback)
    t, seconds = names.time(arrays, 4)
    assert seconds and np.allclose(t, [0.0, 0.001, 0.002, 0.003])
    assert names.signal(arrays, "Y", "command") is None and not names.has(arrays, "Y")


def test_simulator_names_give_the_feedback_from_command_and_error():
    names = TraceNames.of(SimulatorBackend(seed=1).describe())
    arrays = {"t": np.array([0.0, 0.05]), "Z.command": np.array([10.0, 20.0]),
              "Z.position_error": np.array([1.0, -2.0])}
    assert np.array_equal(names.signal(arrays, "Z", "feedback"), [9.0, 22.0])
    assert names.time(arrays, 2)[1] is True


def test_the_simulator_names_every_trace_it_stores_for_an_axis_run():
    from taguchi_tune.backends.base import ExperimentRequest

    backend = SimulatorBackend(seed=1, motors={"Z": "CSMG-04"})
    (outcome,) = backend.run_batch([ExperimentRequest(
        key="k", axes=("Z",), gains={"Z": {"KP": 80.0, "KI": 4.0, "KL": 800.0, "KF": 100.0}},
        noise={"feedrate": 4000.0})])
    named = {n.replace("{axis}", "Z") for n in backend.describe()["traces"]}
    assert outcome.traces is not None and set(outcome.traces) == named


def test_every_backend_names_its_traces_with_known_roles(tmp_path: Path):
    described = [SimulatorBackend(seed=1).describe(), AnalyticBackend().describe(),
                 ExternalProgramBackend([sys.executable, str(RIG)]).describe()]
    for doc in described:
        assert isinstance(doc["traces"], dict)
        assert all(v["role"] in ROLES for v in doc["traces"].values())
    assert set(described[2]["traces"]) == set(STANDARD)
    assert described[1]["traces"] == {}  # the analytic plant logs none
    with pytest.raises(ValueError, match="unknown trace role"):
        describe_traces({"x": "position"})


def test_a_store_from_before_traces_were_named_reads_the_standard_names():
    names = TraceNames.of({"name": "linuxcnc"})
    arrays = {"X.command": np.arange(3.0), "X.feedback": np.zeros(3)}
    assert np.array_equal(names.signal(arrays, "X", "following_error"), np.arange(3.0))
    assert names.time(arrays, 3)[1] is False  # no period known: sample numbers


def test_external_rig_report_plots_its_traces(tmp_path: Path):
    """The example rig returns ``t``, ``X.command`` and ``X.position_error`` (mm, s)."""
    campaign = {
        "name": "rig traces",
        "backend": {"kind": "external", "command": f"{sys.executable} {RIG}"},
        "units": {"position": "mm", "feedrate": "mm/min"},
        "factors": {"Pgain": {"integer": False, "bounds": [1, 300], "resolution": 0.5},
                    "FF1": {"integer": False, "bounds": [0, 1.5], "resolution": 0.01}},
        "axes": {"X": {"initial": {"Pgain": 30, "FF1": 0},
                       "windows": {"Pgain": [20, 40, 60], "FF1": [0.0, 0.5, 1.0]}}},
        "doe1": {"noise": {"feedrate": [1000, 4000]}, "max_stages": 1},
    }
    store = tmp_path / "rig.sqlite"
    tt.tune(campaign, store=store)
    m = load_report_model(store)
    (study,) = m.final_traces
    assert len(study.start) == len(study.final) == 2  # both noise levels, start and final
    html = write_report(store, tmp_path / "r.html").read_text(encoding="utf-8")
    assert 'class="traces" id="fig-start-final-0-doe-i-x"' in html
    assert "command (dashed) and feedback (mm)" in html and "following error (mm)" in html
    assert "No traces stored" not in html


def test_a_peer_strategy_store_plots_its_final_gains_from_the_summary(tmp_path: Path):
    """Peers store no decisions with gains: the final gains come from the summary."""
    campaign = {
        "name": "rig, random search",
        "backend": {"kind": "external", "command": f"{sys.executable} {RIG}"},
        "factors": {"Pgain": {"integer": False, "bounds": [10, 80], "resolution": 0.5},
                    "FF1": {"integer": False, "bounds": [0, 1.2], "resolution": 0.01}},
        "axes": {"X": {"initial": {"Pgain": 30, "FF1": 0},
                       "windows": {"Pgain": [20, 40, 60], "FF1": [0.0, 0.5, 1.0]}}},
        "doe1": {"noise": {"feedrate": [1000, 4000]}, "strategy": "random",
                 "options": {"budget": 8}},
    }
    store = tmp_path / "peer.sqlite"
    result = tt.tune(campaign, store=store)
    (study,) = load_report_model(store).final_traces
    # Any feed-forward beats the start's none on this rig, so the search moved.
    assert result.axes["X"].final_gains != result.axes["X"].initial_gains
    assert len(study.final) == 2 and study.final_label == "final gains"
    assert all(run.arrays for run in study.final)
