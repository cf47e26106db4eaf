#!/usr/bin/env python3
"""A one-axis rig under LinuxCNC's ``pid`` law, for taguchi-tune's external-program backend.

It speaks the protocol of docs/backends.md: one JSON request on stdin, one JSON reply on stdout,
logs on stderr. Replace ``run_axis`` with the code that drives your machine; keep the reading
and the writing as they are.

The controller is LinuxCNC's ``pid`` component (hal/components/pid.c), every servo period
(1 ms), position in mm and the output a velocity command in mm/s to a velocity-mode drive::

    error   = command - feedback                (mm)
    error_i = error_i + error * period          (mm s; |error_i| <= maxerrorI, 0 = no limit)
    output  = Pgain*error + Igain*error_i + FF1*d(command)/dt + FF2*d2(command)/dt2

The drive is a first-order velocity lag with a one-sample delay, a constant velocity droop (a
load the integrator has to reject) and Coulomb-like stiction below a breakaway speed; the
encoder reads 1 um. The axis moves a stroke up and down on a trapezoidal profile at the
request's ``feedrate`` (mm/min, the noise factor), or an identification move's command when the
request carries one (``extra.identification.command``). The reply is the index of aggregate position
and velocity errors of Lee & Kim (2000), from the encoder logged every 10 ms (xa), with L the
total moving distance:

    y = (1/n) * ( sum|xa - xc| / L + sum|va - vc| / |vmax| )

and the max / RMS following error (mm). A following error beyond the request's
``safety.following_error_limit`` (mm) trips the axis: the output is disabled, status "tripped".

Every servo period it returns the command, the feedback the law read and the law's output
(``X.command``, ``X.feedback``, ``X.output`` against ``t``): the report plots them, and the twin
strategy fits the axis from them, since the campaign declares the law (``law =
"linuxcnc_pid"`` with ``error_previous_target = 0``: this rig takes the error against the
present command). Only the standard library is used, so it starts fast.
"""

from __future__ import annotations

import json
import math
import sys

PERIOD_S = 1e-3          # LinuxCNC's servo thread
LOG_EVERY = 10           # samples between logged points (10 ms)
STROKE_MM = 40.0
ACCEL_MM_S2 = 800.0
TAU_S = 0.008            # velocity-loop lag of the drive
DROOP_MM_S = 0.4         # velocity the drive loses to the load (gravity, preload)
BREAKAWAY_MM_S = 0.15    # below this commanded speed the carriage sticks
ENCODER_MM = 0.001


def profile(feed_mm_s: float) -> list[float]:
    """Positions every servo period: up the stroke and back, trapezoidal speed."""
    out: list[float] = []
    for sign in (1.0, -1.0):
        t_acc = feed_mm_s / ACCEL_MM_S2
        d_acc = 0.5 * ACCEL_MM_S2 * t_acc * t_acc
        if 2 * d_acc > STROKE_MM:
            t_acc = math.sqrt(STROKE_MM / ACCEL_MM_S2)
            d_acc = STROKE_MM / 2
        t_flat = (STROKE_MM - 2 * d_acc) / feed_mm_s if 2 * d_acc < STROKE_MM else 0.0
        v_top = ACCEL_MM_S2 * t_acc
        total = 2 * t_acc + t_flat
        start = out[-1] if out else 0.0
        steps = int(math.ceil(total / PERIOD_S))
        for k in range(1, steps + 1):
            t = min(k * PERIOD_S, total)
            if t < t_acc:
                s = 0.5 * ACCEL_MM_S2 * t * t
            elif t < t_acc + t_flat:
                s = d_acc + v_top * (t - t_acc)
            else:
                r = total - t
                s = STROKE_MM - 0.5 * ACCEL_MM_S2 * r * r
            out.append(start + sign * s)
        out.extend([out[-1]] * 200)  # settle 0.2 s at the end of each move
    return out


def run_axis(axis: str, gains: dict[str, float], feed_mm_min: float,
             fe_limit: float | None, move: list[float] | None = None) -> dict:
    """One experiment: the stroke at ``feed_mm_min`` under LinuxCNC's pid law, or the
    identification ``move`` (positions every servo period, relative to the start)."""
    pgain = gains.get("Pgain", 0.0)
    igain = gains.get("Igain", 0.0)
    ff1 = gains.get("FF1", 0.0)
    ff2 = gains.get("FF2", 0.0)
    max_i = gains.get("maxerrorI", 0.0)
    # The paper's L (total travel) and |vmax| of what is commanded.
    if move is None:
        feed = feed_mm_min / 60.0
        command, distance = profile(feed), 2 * STROKE_MM
    else:
        command = [float(c) for c in move]
        steps = [abs(b - a) for a, b in zip(command, command[1:])]
        distance, feed = sum(steps) or 1.0, max(steps) / PERIOD_S or 1.0
    x = v = 0.0
    error_i = 0.0
    prev_cmd = prev_vel_cmd = 0.0
    delayed = 0.0
    log_c: list[float] = []
    log_a: list[float] = []
    servo_fb: list[float] = []
    servo_out: list[float] = []
    sq = peak = 0.0
    for k, cmd in enumerate(command):
        feedback = round(x / ENCODER_MM) * ENCODER_MM
        error = cmd - feedback
        error_i += error * PERIOD_S
        if max_i > 0:  # LinuxCNC: maxerrorI = 0 means no limit
            error_i = max(-max_i, min(max_i, error_i))
        vel_cmd = (cmd - prev_cmd) / PERIOD_S
        acc_cmd = (vel_cmd - prev_vel_cmd) / PERIOD_S
        prev_cmd, prev_vel_cmd = cmd, vel_cmd
        output = pgain * error + igain * error_i + ff1 * vel_cmd + ff2 * acc_cmd
        servo_fb.append(feedback)
        servo_out.append(output)
        # The drive acts on last period's output (the servo thread's write-to-read delay).
        demand, delayed = delayed, output
        if abs(demand) < BREAKAWAY_MM_S and abs(v) < BREAKAWAY_MM_S:
            demand = 0.0  # stiction: a small command does not move the carriage
        else:
            demand -= math.copysign(DROOP_MM_S, demand) if demand else 0.0
        v += (demand - v) * (PERIOD_S / TAU_S)
        x += v * PERIOD_S
        fe = abs(cmd - x)
        peak = max(peak, fe)
        sq += fe * fe
        if fe_limit is not None and fe > fe_limit:
            return {"status": "tripped", "message": f"following error {fe:.3f} mm > "
                    f"{fe_limit:g} mm at t = {k * PERIOD_S:.3f} s: output disabled",
                    "metrics": {"max_following_error": peak},
                    "traces": servo_traces(axis, command, servo_fb, servo_out)}
        if k % LOG_EVERY == 0:
            # What the rig can measure: the encoder's reading of this period (the one the law
            # read) against this period's command, not the carriage's position.
            log_c.append(cmd)
            log_a.append(feedback)
    n = len(log_c)
    dt = LOG_EVERY * PERIOD_S
    vel_error = [0.0] + [((log_c[i] - log_c[i - 1]) - (log_a[i] - log_a[i - 1])) / dt
                         for i in range(1, n)]
    pos = sum(abs(a - c) for a, c in zip(log_a, log_c)) / distance
    vel = sum(abs(v) for v in vel_error) / feed
    return {"y": (pos + vel) / n,
            "metrics": {"max_following_error": peak,
                        "rms_following_error": math.sqrt(sq / len(command))},
            "traces": servo_traces(axis, command, servo_fb, servo_out)}


def servo_traces(axis: str, command: list[float], feedback: list[float],
                 output: list[float]) -> dict[str, list[float]]:
    """The logged signals of every servo period until the end (or the trip): position in mm,
    the output in mm/s (what the report plots and the twin fits)."""
    n = len(feedback)
    return {"t": [k * PERIOD_S for k in range(n)], f"{axis}.command": command[:n],
            f"{axis}.feedback": feedback, f"{axis}.output": output}


def main() -> int:
    request = json.load(sys.stdin)
    (axis,) = request["axes"]
    limit = request.get("safety", {}).get("following_error_limit")
    # An identification move (a campaign's [doe1.identification]): its command comes with it.
    move = (request.get("extra", {}).get("identification") or {}).get("command")
    reply = run_axis(axis, request["gains"][axis], float(request["noise"]["feedrate"]), limit,
                     move)
    print(json.dumps(reply))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
