"""Identification moves on LinuxCNC's own HAL (examples/linuxcnc/axis.hal, real HAL).

The backend streams a step and a chirp from where the axis stands, logs every servo period as
for a stroke, and refuses before anything runs a move its INI would not allow: above the
joint's MAX_VELOCITY or MAX_ACCELERATION, outside its travel, or whose following error could
reach the FERROR limit at its speed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hal_helpers import backend, request

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.control.identification import ChirpMove, StepMove, move_command
from taguchi_tune.errors import InputError

pytestmark = pytest.mark.usefixtures("no_hal_left")

INI = """\
[JOINT_0]
MAX_VELOCITY = 40
MAX_ACCELERATION = 5000
MIN_LIMIT = -1
MAX_LIMIT = 20
FERROR = 3.0
MIN_FERROR = 1.0
"""


def _move(move: StepMove | ChirpMove, key: str = "m") -> ExperimentRequest:
    base = request(key, 1500.0)
    return ExperimentRequest(key=key, axes=("X",), gains=base.gains, noise=base.noise,
                             extra={"identification": move.model_dump(mode="json")})


def test_a_step_and_a_chirp_stream_their_command_from_where_the_axis_stands(
        tmp_path: Path) -> None:
    (tmp_path / "x.ini").write_text(INI)
    b = backend(tmp_path, ini=str(tmp_path / "x.ini"),
                axes={"X": {"pid": "pid.x", "stroke": 5.0, "ini_section": "JOINT_0"}})
    try:
        step = StepMove(kind="step", amplitude=0.5, rise_s=0.05, hold_s=0.3)
        chirp = ChirpMove(kind="chirp", amplitude=0.2, f0_hz=1.0, f1_hz=15.0, duration_s=1.0)
        reqs = [_move(step, "m1"), _move(chirp, "m2")]
        b.check(reqs)
        outcomes = b.run_batch(reqs)
        for o, move in zip(outcomes, (step, chirp), strict=True):
            assert o.status == "done", o.message
            assert o.metrics["sampler_overruns"] == 0
            cmd = o.traces["X.command"]
            assert o.metrics["servo_periods_logged"] == cmd.size
            # The move itself, bit for bit, from where the axis stood (a binary stream).
            np.testing.assert_array_equal(cmd - cmd[0], move_command(move, b.ts_s))
            assert 0 < o.metrics["max_following_error"] < 1.0
        # The step is followed: at the end of the hold the feedback stands at the amplitude.
        fb = outcomes[0].traces["X.feedback"]
        top = int(np.flatnonzero(move_command(step, b.ts_s) == 0.5)[-1])
        assert fb[top] - fb[0] == pytest.approx(0.5, abs=0.02)

        cases = [
            (ChirpMove(kind="chirp", amplitude=1.0, f0_hz=1.0, f1_hz=20.0),
             r"would move at 1\d\d\.\d* mm/s, above \[JOINT_0\]MAX_VELOCITY in .*x.ini = 40"),
            (StepMove(kind="step", amplitude=-2.0, rise_s=0.2),
             r"would move over \[-2, 0\] mm, outside its travel \[-1, 20\]"),
            (StepMove(kind="step", amplitude=1.5, rise_s=0.2),
             r"could reach a following error of 1.5 mm, not below \[JOINT_0\]FERROR in .* = 1$"),
        ]
        for move, message in cases:
            with pytest.raises(InputError, match=message):
                b.check([_move(move)])
    finally:
        b.close()
