"""Attach mode on a HAL the test starts the way a user does (examples/linuxcnc/attach-axis.hal)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hal_helpers import UserHal, backend, request

from taguchi_tune.backends.linuxcnc._rtapi import rtapi_running
from taguchi_tune.errors import InputError


def test_attach_sets_logs_and_restores_without_loading(tmp_path: Path, user_hal: UserHal) -> None:
    before = {p: user_hal.getp(p) for p in ("pid.x.Pgain", "pid.x.FF1", "pid.x.Igain")}
    assert before == {"pid.x.Pgain": "20", "pid.x.FF1": "0.9", "pid.x.Igain": "0"}
    daemon = rtapi_running()
    b = backend(tmp_path, "attach")
    try:
        outcomes = b.run_batch([request("a", 3000.0, Pgain=45.123456789012345, Igain=7.5),
                                request("b", 6000.0, Pgain=50.0)])
        for o in outcomes:
            assert o.status == "done", o.message
            assert o.metrics["saturation_count"] == 0
        assert b.session.get(["pid.x.Pgain"])["pid.x.Pgain"] == 50.0
        assert user_hal.getp("pid.x.Igain") == "7.5"
    finally:
        b.close()
    # Never loaded or unloaded anything: the same rtapi_app, the same components.
    assert rtapi_running() == daemon
    after = {p: user_hal.getp(p) for p in before}
    assert after == before


def test_attach_restores_values_exactly(tmp_path: Path, user_hal: UserHal) -> None:
    odd = 0.1 + 0.2  # 0.30000000000000004: halcmd setp/getp text would round it to 0.3
    user_hal.halcmd("setp", "pid.x.FF1", repr(odd))
    b = backend(tmp_path, "attach")
    try:
        assert b.session.get(["pid.x.FF1"])["pid.x.FF1"] == odd
        assert b.run_batch([request(FF1=1.0)])[0].status == "done"
    finally:
        b.close()
    b2 = backend(tmp_path, "attach", state="again")
    try:
        assert b2.session.get(["pid.x.FF1"])["pid.x.FF1"] == odd
    finally:
        b2.close()


def test_a_stopped_servo_thread_times_out(tmp_path: Path, user_hal: UserHal) -> None:
    b = backend(tmp_path, "attach", timeout_s=2.0, settle_s=0.0)
    try:
        user_hal.halcmd("stop")  # the user's threads no longer run: nothing moves, nothing logs
        o = b.run_batch([request()])[0]
        assert o.status == "failed"
        assert o.message.startswith("timed out: no end of motion after 2 s")
        user_hal.halcmd("start")
        assert b.run_batch([request("again")])[0].status == "done"
    finally:
        b.close()


def test_attach_needs_a_running_hal(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="attach mode: no HAL is running"):
        backend(tmp_path, "attach")


def test_attach_refuses_a_hal_without_a_streamer(tmp_path: Path) -> None:
    hal = UserHal(Path(__file__).resolve().parents[3] / "examples" / "linuxcnc" / "axis.hal",
                  tmp_path / "user")
    try:
        with pytest.raises(InputError, match="no streamer.0 in the HAL"):
            backend(tmp_path, "attach")
        assert not (tmp_path / "state" / "linuxcnc-journal.json").exists()
    finally:
        hal.stop()


def test_attach_soft_trip_clears_enable_and_rearms(tmp_path: Path, user_hal: UserHal) -> None:
    b = backend(tmp_path, "attach")
    try:
        limit = {"following_error_limit": 1.0}
        o = b.run_batch([request("bad", safety=limit, Pgain=2.0, FF1=0.0)])[0]
        assert o.status == "tripped"
        assert "axis X: following error" in o.message
        assert user_hal.getp("pid.x.enable") == "FALSE"
        assert b.run_batch([request("good", safety=limit)])[0].status == "done"
        assert user_hal.getp("pid.x.enable") == "TRUE"
    finally:
        b.close()
    assert user_hal.getp("pid.x.enable") == "TRUE"


def test_attach_refuses_a_tuned_gain_the_hal_drives(tmp_path: Path, user_hal: UserHal) -> None:
    user_hal.halcmd("net", "gain-from-elsewhere", "pid.x.Pgain")
    with pytest.raises(InputError, match="pid.x.Pgain is connected to signal gain-from-"):
        backend(tmp_path, "attach")
    assert user_hal.getp("pid.x.Pgain") == "20"
