"""What the LinuxCNC backend refuses before anything runs (check), and its options table."""

from __future__ import annotations

from pathlib import Path

import pytest
from hal_helpers import backend, options, request
from pydantic import ValidationError

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.linuxcnc import LinuxCNCOptions
from taguchi_tune.backends.registry import lookup
from taguchi_tune.errors import InputError


def test_check_refuses_what_it_cannot_run(tmp_path: Path) -> None:
    b = backend(tmp_path)
    try:
        b.check([request()])
        cases = [
            (ExperimentRequest("k", ("Y",), {"Y": {"Pgain": 1.0}}, {"feedrate": 1.0}),
             "axis Y is not mapped to a pid instance"),
            (request(Kv=3.0), "factor Kv maps to no pid parameter of pid.x"),
            (ExperimentRequest("k", ("X",), {"X": {"Pgain": 1.0}}, {"load": 2.0}),
             "unknown noise factor load"),
            (request(safety={"contour_error_limit": 1.0}),
             "safety limit 'contour_error_limit' cannot be enforced"),
            (request(Pgain=250.0), r"X.Pgain = 250 is outside the campaign bounds \[0, 200\]"),
            (request(maxerrorI=-1.0), "outside the campaign bounds"),
            (request(feedrate=0.0), "the feedrate must be positive"),
        ]
        for req, message in cases:
            with pytest.raises(InputError, match=message):
                b.check([request(), req])
    finally:
        b.close()


def test_options_validate_the_backend_table(tmp_path: Path) -> None:
    assert options(tmp_path).axes["X"].pin("command") == "pid.x.command"
    assert options(tmp_path).axes["X"].parameter("maxerrorI") == "maxerrorI"
    mapped = options(tmp_path, axes={"X": {"pid": "pid.0", "parameters": {"KP": "Pgain"},
                                           "feedback_pin": "enc.0.position"}}).axes["X"]
    assert (mapped.parameter("KP"), mapped.parameter("KF")) == ("Pgain", None)
    assert mapped.pin("feedback") == "enc.0.position"
    bad = [
        ({"hal_files": []}, "own mode starts HAL from your HAL file"),
        ({"mode": "attach", "hal_files": ["a.hal"]}, "attach mode never loads anything"),
        ({"axes": {"X": {"pid": "pid.x", "parameters": {"KP": "Kp"}}}}, "not a pid parameter"),
        ({"axes": {"X": {"pid": "pid.x"}, "Y": {"pid": "pid.x"}}}, "same pid instance"),
        ({"colour": "red"}, "Extra inputs are not permitted"),
        ({"path": [[0.0, 1.0]]}, "at least two points"),
    ]
    for change, message in bad:
        table = {"kind": "linuxcnc", "hal_files": ["axis.hal"],
                 "axes": {"X": {"pid": "pid.x"}}, **change}
        with pytest.raises(ValidationError, match=message):
            LinuxCNCOptions.model_validate(table)


def test_the_kind_is_registered() -> None:
    kind = lookup("linuxcnc")
    assert kind.options is LinuxCNCOptions
