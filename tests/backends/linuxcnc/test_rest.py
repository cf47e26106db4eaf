"""Before each move: the wait for rest, trips while waiting, the way back after a trip, and
the INI's limits on every move."""

from __future__ import annotations

from pathlib import Path

import pytest
from hal_helpers import FACTORS, backend, request

from taguchi_tune.backends.linuxcnc import LinuxCNCBackend, LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._rest import settle
from taguchi_tune.backends.linuxcnc._wiring import AxisColumns, Layout
from taguchi_tune.backends.registry import BackendContext
from taguchi_tune.errors import InputError

MILL = Path(__file__).with_name("mill")


class DitheringAxis:
    """A HAL stand-in whose feedback toggles by one 1 um count on every read (a quantised axis
    hunting between two counts), commanded at 0."""

    def __init__(self, error: float = 0.0) -> None:
        self.reads = 0
        self.error = error
        self.set_values: dict[str, float] = {}

    def get(self, names: list[str]) -> dict[str, float]:
        self.reads += 1
        fb = -self.error + (0.001 if self.reads % 2 else 0.0)
        return {"pid.x.feedback": fb, "pid.x.command": 0.0}

    def set(self, values: dict[str, float]) -> dict[str, float]:
        self.set_values.update(values)
        return dict(values)


def _layout() -> Layout:
    return Layout(streamer=0, sampler=0, streamer_cfg="ff", sampler_cfg="fff", index=0,
                  period_ns=1_000_000, axes={"X": AxisColumns(stream=1, command=1, feedback=2)})


def _options(**kw: object) -> LinuxCNCOptions:
    return LinuxCNCOptions.model_validate({"kind": "linuxcnc", "mode": "attach",
                                           "axes": {"X": {"pid": "pid.x"}}, **kw})


def test_a_wait_that_hits_its_cap_says_so_and_why() -> None:
    axis = DitheringAxis()
    done = settle(axis, _options(settle_s=0.05), _layout(), {"X": None}, {})
    assert done.capped and done.waited_s >= 0.05
    assert done.moving == pytest.approx(0.001)  # one count per poll: above the tolerance
    assert not done.tripped
    calm = settle(axis, _options(settle_s=0.05, settle_tolerance=0.002), _layout(), {}, {})
    assert not calm.capped


def test_a_trip_while_waiting_clears_enable_and_reports_the_error() -> None:
    axis = DitheringAxis(error=0.3)
    done = settle(axis, _options(settle_s=1.0), _layout(), {"X": 0.2}, {"X": 1.0})
    assert done.tripped == "axis X: following error 0.299"
    assert done.max_error >= 0.299 and done.waited_s < 0.5
    assert axis.set_values == {"pid.x.enable": 0}


def test_trip_before_the_move_then_back_to_the_start(tmp_path: Path) -> None:
    # After a move the simulated axis rests with a steady error (friction against a loop
    # without integral action); a limit below that error trips the latch as soon as it is
    # armed, before the next move's first logged sample.
    b = backend(tmp_path, settle_s=0.3)
    try:
        first = b.run_batch([request("a", 3000.0, Pgain=40.0, FF1=0.8)])[0]
        assert first.status == "done", first.message
        resting = abs(b.session.get(["pid.x.error"])["pid.x.error"])
        assert resting > 0.002
        limit = {"following_error_limit": 0.001}
        tripped = b.run_batch([request("b", 3000.0, safety=limit, Pgain=40.0, FF1=0.8)])[0]
        assert tripped.status == "tripped"
        assert "before the move" in tripped.message and "limit 0.001 mm" in tripped.message
        # The error at the trip, not what a disabled, stopped axis shows afterwards.
        assert tripped.metrics["max_following_error"] == pytest.approx(resting, rel=0.2)
        # Setting the gains and arming the latch took time, though no motion ran.
        assert tripped.metrics["motion_s"] == 0.0 and tripped.metrics["overhead_s"] > 0.0
        after = b.run_batch([request("c", 3000.0, Pgain=40.0, FF1=0.8)])[0]
        assert after.status == "done", after.message
        assert after.metrics["return_distance"] > 0.0
        assert after.traces["X.command"][0] == 0.0  # the stroke starts where the campaign did
    finally:
        b.close()


def test_the_ini_bounds_every_move_before_anything_runs(tmp_path: Path) -> None:
    options = LinuxCNCOptions.model_validate({
        "kind": "linuxcnc", "ini": "mill.ini", "hal_files": ["mill.hal"],
        "lock_file": str(tmp_path / "hal.lock"), "acceleration": 2000.0,
        "axes": {"X": {"pid": "pid.x", "stroke": 5.0}}})
    b = LinuxCNCBackend(options, BackendContext(base_dir=MILL, state_dir=tmp_path / "s",
                                                factors=FACTORS))
    try:
        b.check([request("ok", 6000.0)])  # 100 mm/s = MAX_VELOCITY
        with pytest.raises(InputError, match=r"102 mm/s, above \[JOINT_0\]MAX_VELOCITY in "
                                             r".*mill.ini = 100"):
            b.check([request("fast", 6120.0)])
        b.options = options.model_copy(update={"acceleration": 3000.0})
        with pytest.raises(InputError, match=r"acceleration = 3000 .* \[JOINT_0\]"
                                             r"MAX_ACCELERATION in .*mill.ini = 2500"):
            b.check([request("hard", 3000.0)])
        long = options.axes["X"].model_copy(update={"stroke": 300.0})
        b.options = options.model_copy(update={"axes": {"X": long}})
        with pytest.raises(InputError, match=r"over \[0, 300\] mm, outside its travel "
                                             r"\[-1, 250\] \(\[JOINT_0\]MIN_LIMIT"):
            b.check([request("long", 3000.0)])
    finally:
        b.close()
