"""Every backend passes the same conformance suite (``conformance.py``), Optuna-style.

Two parametrisations. ``kinds()``: every registered backend kind — the built-ins, any entry
point, and the documented example (``examples/extending/bowl_backend.py``, registered here by
importing it) — is built through the registry from its ``[backend]`` table as a campaign
builds it, checks its requests and passes the suite; its options model refuses an unknown key.
A kind that needs more than ``{"kind": ...}`` gets what it needs in ``KIND_SETUPS`` (a program,
a filled run sheet, a small HAL); any other kind runs on its defaults and the sample requests,
so a new backend is tested by registering it. ``BACKEND_MODES`` adds the other ways a backend
is used, the deliberately broken external programs included: whatever the program does, the
backend returns one valid outcome per request, in order, and never raises.
"""

from __future__ import annotations

import contextlib
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from conformance import assert_conforms, sample_requests
from pydantic import ValidationError
from strategy_conformance import register_examples

from taguchi_tune.backends import ExperimentBackend, ExperimentRequest
from taguchi_tune.backends.external import ExternalProgramBackend
from taguchi_tune.backends.manual import write_sheet
from taguchi_tune.backends.registry import BackendContext, build_backend, kinds, lookup

PLANT = Path(__file__).parents[2] / "examples" / "external_plant.py"
PY = sys.executable


def _program(code: str, timeout_s: float = 20.0, workers: int = 1) -> ExternalProgramBackend:
    return ExternalProgramBackend([PY, "-c", code], timeout_s=timeout_s, workers=workers)


BACKEND_MODES: dict[str, Callable[[Path], ExperimentBackend]] = {
    "external-plant-parallel": lambda tmp: ExternalProgramBackend(
        f"{PY} {PLANT}", timeout_s=60, workers=3
    ),
    "external-timeout": lambda tmp: _program("import time; time.sleep(30)", timeout_s=0.2,
                                             workers=4),
    "external-crash": lambda tmp: _program(
        "import sys; sys.stderr.write('drive fault E12\\n'); sys.exit(3)"
    ),
    "external-bad-json": lambda tmp: _program("print('y = 0.03')"),
    "external-nan": lambda tmp: _program("print('{\"y\": NaN}')"),
    "external-no-y": lambda tmp: _program("print('{\"metrics\": {}}')"),
    "external-missing-program": lambda tmp: ExternalProgramBackend([str(tmp / "no-such-rig")]),
    "external-some-fail": lambda tmp: _program(
        "import json, sys; r = json.load(sys.stdin); f = r['noise']['feedrate']\n"
        "if f > 5000: sys.exit('overload')\n"
        "print(json.dumps({'y': {a: f / 1e5 for a in r['axes']}}))"
    ),
}


#: The statuses each mode must give the four sample requests.
EXPECTED = {
    "external-plant-parallel": ["done"] * 4,
    "external-some-fail": ["done", "done", "failed", "done"],
}


@pytest.mark.parametrize("mode", sorted(BACKEND_MODES))
def test_backend_conforms(mode: str, tmp_path: Path) -> None:
    backend = BACKEND_MODES[mode](tmp_path)
    outcomes = assert_conforms(backend, sample_requests())
    assert [o.status for o in outcomes] == EXPECTED.get(mode, ["failed"] * 4)


@dataclass
class Setup:
    """What one kind needs to run the suite: its ``[backend]`` table, requests it can run, the
    context a campaign would give it, and around the run whatever the rig needs."""

    options: dict[str, Any]
    requests: list[ExperimentRequest] = field(default_factory=sample_requests)
    context: dict[str, Any] = field(default_factory=dict)
    around: Callable[[], contextlib.AbstractContextManager[Any]] = contextlib.nullcontext
    repeatable: bool = True


def _simulator(tmp: Path) -> Setup:
    axes = tuple(f"M{i}" for i in range(1, 9))
    machine = ExperimentRequest(key="doe2/s1/r1/n1", axes=axes, mode="machine",
                                gains={a: {"KP": 80, "KI": 4, "KL": 800, "KF": 100} for a in axes},
                                noise={"feedrate_m_per_min": 1.2})
    return Setup({"kind": "simulator"}, [*sample_requests()[:3], machine])


def _manual(tmp: Path) -> Setup:
    # A run sheet a person has filled in: what the backend reads back on resume. The person's
    # own part (the sheet written, MeasurementsNeeded) is tests/backends/test_manual.py's.
    requests = sample_requests()
    values = iter(["0.052", "0.036", "0.026", "0.031", "0.029"])
    write_sheet(tmp / "runsheet.csv", requests,
                {(r.key, a): {"y": next(values)} for r in requests for a in r.axes})
    return Setup({"kind": "manual", "sheet": "runsheet.csv"}, requests)


def _linuxcnc(tmp: Path) -> Setup:
    if shutil.which("halcmd") is None:
        pytest.skip("LinuxCNC is not installed (apt-get install linuxcnc-uspace, listed in "
                    ".ci/apt-packages); tests/backends/linuxcnc fails without it")
    sys.path.insert(0, str(Path(__file__).parent / "linuxcnc"))
    import hal_helpers

    @contextlib.contextmanager
    def one_hal() -> Iterator[None]:
        # HAL is one per machine: take the HAL tests' turn, find none and leave none.
        from taguchi_tune.backends.linuxcnc._rtapi import rtapi_running

        with hal_helpers._hal_turn():
            assert not rtapi_running(), "a HAL was already running"
            try:
                yield
            finally:
                deadline = time.monotonic() + 5  # rtapi_app takes a moment to exit
                while rtapi_running() and time.monotonic() < deadline:
                    time.sleep(0.05)
                left = rtapi_running()
                if left:
                    hal_helpers._unload_all()  # leave none for the next HAL test
            assert not left, "the backend left HAL running after close()"

    table = hal_helpers.options(tmp).model_dump(mode="json", exclude_defaults=True)
    limit = {"following_error_limit": 5.0}  # mm: the trip the agent arms on every move
    requests = [hal_helpers.request("doe1/X/s1/r1/n1", 1500.0, safety=limit),
                hal_helpers.request("doe1/X/s1/r2/n2", 6000.0, safety=limit, Pgain=20.0,
                                    FF1=0.5)]
    context = {"base_dir": hal_helpers.EXAMPLES, "factors": hal_helpers.FACTORS}
    # Own mode on the simulated velocity-mode axis of examples/linuxcnc/axis.hal, in real
    # time: the same gains give the same status, not the same y to the last digit.
    return Setup(table | {"kind": "linuxcnc"}, requests, context, one_hal, repeatable=False)


#: Kinds that need more than their defaults; every other registered kind runs on those.
KIND_SETUPS: dict[str, Callable[[Path], Setup]] = {
    "simulator": _simulator,
    "external": lambda tmp: Setup({"kind": "external", "command": [PY, str(PLANT)],
                                   "timeout_s": 60}),
    "manual": _manual,
    "linuxcnc": _linuxcnc,
}

register_examples()


@pytest.mark.parametrize("kind", kinds())
def test_every_registered_kind_conforms(kind: str, tmp_path: Path) -> None:
    entry = lookup(kind)
    setup = KIND_SETUPS.get(kind, lambda tmp: Setup({"kind": kind}))(tmp_path)
    with pytest.raises(ValidationError, match="no_such_key"):  # unknown keys fail
        entry.options.model_validate(setup.options | {"no_such_key": 1})
    options = entry.options.model_validate(setup.options)
    context = BackendContext(**({"base_dir": tmp_path, "state_dir": tmp_path / "state"}
                                | setup.context))
    (tmp_path / "state").mkdir(exist_ok=True)
    with setup.around():
        backend = build_backend(options, context)
        try:
            backend.check(setup.requests)
            outcomes = assert_conforms(backend, setup.requests, setup.repeatable)
        finally:
            backend.close()
    assert [o.status for o in outcomes] == ["done"] * len(setup.requests), [
        o.message for o in outcomes]
