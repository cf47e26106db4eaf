"""The external-program backend: the protocol, each kind of failure, and the example plant."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from taguchi_tune.backends import ExperimentRequest
from taguchi_tune.backends.external import ExternalProgramBackend, parse_reply

PLANT = Path(__file__).parents[2] / "examples" / "external_plant.py"
PY = sys.executable


def m5(kp=80.0, ki=4.0, kl=800.0, kf=100.0, feedrate=4000.0, key="k", **extra):
    return ExperimentRequest(
        key=key, axes=("M5",), gains={"M5": {"KP": kp, "KI": ki, "KL": kl, "KF": kf}},
        noise={"feedrate": feedrate}, extra=extra,
    )


def run(code: str, request: ExperimentRequest | None = None, **kwargs):
    backend = ExternalProgramBackend([PY, "-c", code], **kwargs)
    (outcome,) = backend.run_batch([request or m5()])
    return outcome


def test_the_request_arrives_on_stdin_as_documented():
    request = m5(extra_option="fig11")
    outcome = run("import json, sys; r = json.load(sys.stdin); "
                  "print(json.dumps({'y': 0.5, 'metrics': {'request': r}}))", request)
    assert outcome.status == "done" and outcome.y == 0.5
    assert outcome.metrics["request"] == {
        "key": "k", "axes": ["M5"], "mode": "axis", "noise": {"feedrate": 4000.0},
        "gains": {"M5": {"KP": 80.0, "KI": 4.0, "KL": 800.0, "KF": 100.0}},
        "extra": {"extra_option": "fig11"}, "safety": {},
    }


def test_cwd_and_env_are_passed(tmp_path):
    outcome = run("import os, json; print(json.dumps({'y': 1, 'message': os.getcwd() + '|' "
                  "+ os.environ['RIG']}))", cwd=tmp_path, env={"RIG": "bench-2"})
    assert outcome.message == f"{os.path.realpath(tmp_path)}|bench-2"


def test_timeout_kills_the_process_group(tmp_path):
    marker = tmp_path / "child.pid"
    code = (
        "import subprocess, sys, time\n"
        f"child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        f"open({str(marker)!r}, 'w').write(str(child.pid))\n"
        "sys.stderr.write('homing axis M5\\n'); sys.stderr.flush(); time.sleep(60)"
    )
    started = time.monotonic()
    outcome = run(code, timeout_s=1.0)
    assert time.monotonic() - started < 20
    assert outcome.status == "failed"
    assert outcome.message == "timed out after 1 s (stderr: homing axis M5)"
    child = int(marker.read_text())
    for _ in range(100):  # the grandchild died with the group (reaped by init shortly after)
        if not Path(f"/proc/{child}").exists() or "Z" in _state(child):
            break
        time.sleep(0.05)
    else:
        pytest.fail("the program's child survived the timeout")


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return "Z"


@pytest.mark.parametrize(
    ("code", "message"),
    [
        ("import sys; print('starting'); sys.stderr.write('E12 overcurrent\\nabort\\n'); "
         "sys.exit(4)", "program exited with status 4 (stderr: abort)"),
        ("import os, signal; os.kill(os.getpid(), signal.SIGKILL)",
         "program killed by signal SIGKILL"),
        ("print('y = 0.03')", "bad reply: stdout is not valid JSON"),
        ("pass", "bad reply: printed nothing on stdout"),
        ("print('[0.03]')", "bad reply: the reply is not a JSON object"),
        ("print('{\"y\": NaN}')", "bad reply: y is not finite (nan)"),
        ("print('{\"y\": \"0.03\"}')", "bad reply: y is not a number"),
        ("print('{\"y\": true}')", "bad reply: y is not a number"),
        ("print('{\"metrics\": {}}')", 'bad reply: no "y" in the reply'),
        ("print('{\"y\": 1, \"status\": \"great\"}')", "bad reply: unknown status 'great'"),
        ("print('{\"y\": {\"M4\": 0.1}}')",
         "bad reply: y per axis: missing ['M5'], not requested ['M4']"),
    ],
)
def test_each_failure_is_a_failed_outcome_naming_it(code, message):
    outcome = run(code)
    assert outcome.status == "failed"
    assert outcome.y is None
    assert outcome.message.startswith(message), outcome.message


def test_a_missing_program_is_a_failed_outcome(tmp_path):
    backend = ExternalProgramBackend(str(tmp_path / "rig driver"))  # split like a shell, no shell
    assert backend.command == [str(tmp_path / "rig"), "driver"]
    (outcome,) = ExternalProgramBackend([str(tmp_path / "nope")]).run_batch([m5()])
    assert outcome.status == "failed" and outcome.message.startswith("cannot start")


def test_progress_on_stdout_before_the_document_is_forgiven():
    outcome = run("print('moving...'); print('{\"y\": 0.25}')")
    assert (outcome.status, outcome.y) == ("done", 0.25)


def test_parse_reply_statuses_and_traces():
    request = ExperimentRequest(key="m", axes=("M1", "M2"), mode="machine",
                                gains={"M1": {"KP": 1}, "M2": {"KP": 2}})
    out = parse_reply(json.dumps({"y": {"M1": 0.1, "M2": 0.3}, "traces": {"e": [1, 2, 3]}}),
                      request)
    assert out.status == "done" and out.y == pytest.approx(0.2)
    np.testing.assert_array_equal(out.traces["e"], [1.0, 2.0, 3.0])
    tripped = parse_reply('{"status": "tripped", "message": "FE limit M2"}', request)
    assert (tripped.status, tripped.y, tripped.message) == ("tripped", None, "FE limit M2")
    failed = parse_reply('{"status": "failed"}', request)
    assert (failed.status, failed.message) == ("failed", "failed")
    with pytest.raises(ValueError, match="traces must map names to lists of numbers"):
        parse_reply('{"y": 1, "traces": {"e": [[1], 2]}}', request)


def test_validation_of_the_options():
    with pytest.raises(ValueError):
        ExternalProgramBackend([])
    with pytest.raises(ValueError):
        ExternalProgramBackend("x", timeout_s=0)
    with pytest.raises(ValueError):
        ExternalProgramBackend("x", workers=0)


# ---------------------------------------------------------------- the example plant (physics)

def plant(*requests: ExperimentRequest, workers: int = 1):
    return ExternalProgramBackend([PY, str(PLANT)], timeout_s=60, workers=workers).run_batch(
        list(requests)
    )


def test_plant_cruise_error_is_the_type_1_ramp_error():
    # A type-1 position loop following a ramp of speed v settles at e = v (1 - KF g) / (KP g)
    # (velocity error constant Kv = KP g; e.g. Franklin, Powell & Emami-Naeini, Feedback Control
    # of Dynamic Systems, section 4.2), with g = 683 / 32767 / 2^5 counts/ms per count of u.
    # With the integrator off, no disturbance and an overdamped loop (KP g tau < 1/4, no
    # overshoot) the largest following error is that value, to the counts of quantisation.
    g = 683.0 / 32767.0 / 32.0
    for kp, kf, feedrate in [(80.0, 100.0, 4000.0), (60.0, 700.0, 6800.0)]:
        v = feedrate / 50.0
        expected = v * (1.0 - kf * g) / (kp * g)
        (out,) = plant(m5(kp=kp, ki=0.0, kl=0.0, kf=kf, feedrate=feedrate,
                          disturbance=False, stroke_counts=100000.0))
        assert out.status == "done"
        assert out.metrics["M5.max_following_error"] == pytest.approx(expected, abs=2.0)


def test_plant_full_feed_forward_cancels_most_of_the_error():
    half, full = plant(m5(kf=768.0), m5(kf=1536.0))
    assert full.y < 0.5 * half.y


def test_plant_wrong_sign_gain_trips_the_axis():
    # Positive feedback, as with a reversed encoder: the error runs away until the drive trips.
    (out,) = plant(m5(kp=-50.0, ki=0.0))
    assert out.status == "tripped"
    assert "following error" in out.message and "exceeds the limit 20000" in out.message


def test_plant_multi_axis_reply_and_parallel_order():
    machine = ExperimentRequest(
        key="m", axes=("M4", "M5"), mode="machine", noise={"feedrate": 4000},
        gains={"M4": {"KP": 80, "KF": 100}, "M5": {"KP": 120, "KF": 300}},
    )
    (out,) = plant(machine)
    assert set(out.y_axes) == {"M4", "M5"}
    assert out.y == pytest.approx((out.y_axes["M4"] + out.y_axes["M5"]) / 2)
    feeds = [1350.0, 4000.0, 6800.0, 2000.0]
    serial = plant(*(m5(feedrate=f, key=str(f)) for f in feeds))
    parallel = plant(*(m5(feedrate=f, key=str(f)) for f in feeds), workers=4)
    assert [o.y for o in parallel] == [o.y for o in serial]
    assert len({o.y for o in serial}) == 4
