"""The LinuxCNC backend: tune LinuxCNC's own HAL ``pid`` on a real HAL (docs/backends.md).

One experiment: set the request's factors on each axis's pid instance (full precision, read
back exactly), arm the following-error trip, stream the motion (the stroke, or all axes together
on the path for a machine run) at the noise level's feedrate one command per servo period, log
every servo period, and compute the paper's index y and the usual metrics from the log. The HAL
session stays up for the whole campaign (:class:`~._session.HalSession`).
"""

from __future__ import annotations

import math
import secrets
import signal
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.backends.base import ExperimentBackend, ExperimentOutcome, ExperimentRequest
from taguchi_tune.backends.linuxcnc._machine import MachineIni, check_motion
from taguchi_tune.backends.linuxcnc._motion import Motion, axis_metrics, plan_motion
from taguchi_tune.backends.linuxcnc._options import ZERO_MEANS_NO_LIMIT, LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._session import AgentError, HalSession
from taguchi_tune.backends.registry import BackendContext
from taguchi_tune.errors import ExtremeValueWarning, InputError, RuntimeFailure

__all__ = ["LinuxCNCBackend", "build_linuxcnc"]

#: Safety limits this backend enforces (in position units).
SAFETY_KEYS = ("following_error_limit",)
_NO_LIMIT = 1e30


class LinuxCNCBackend(ExperimentBackend):
    """Experiments on LinuxCNC's ``pid`` component in a real HAL.

    Parameters
    ----------
    options
        The validated ``[backend]`` table.
    context
        The campaign's folders, seed and factors.
    """

    name = "linuxcnc"

    def __init__(self, options: LinuxCNCOptions, context: BackendContext) -> None:
        self.options = options
        self.context = context
        self.factors = {f.name: f for f in context.factors}
        parameters: dict[str, list[str]] = {}
        for axis, ax in options.axes.items():
            params = [p for f in self.factors if (p := ax.parameter(f)) is not None]
            parameters[axis] = list(dict.fromkeys(params))
        self.machine = MachineIni.load(options, context.base_dir)
        self._warned = False
        self._old_term: Any = None
        self._install_sigterm()
        try:
            self.session = HalSession(options, context.base_dir, context.state_dir, parameters)
        except BaseException:
            self._restore_sigterm()
            raise
        self.ts_s = self.session.layout.period_ns * 1e-9
        # Where each axis is commanded when the campaign starts: every stroke starts here, and
        # an axis a trip left elsewhere is brought back here first.
        self._start = self._commanded()
        self._tripped: set[str] = set()
        self._hold: dict[str, float] = {}
        self._closed = False

    # --- signals --------------------------------------------------------------------------
    def _install_sigterm(self) -> None:
        # SIGTERM becomes KeyboardInterrupt, like SIGINT, so both stop the motion, restore and
        # unload through the same path (the agent does it anyway if this process just dies).
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._old_term = signal.signal(signal.SIGTERM, _sigterm)

    def _restore_sigterm(self) -> None:
        if self._old_term is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._old_term)
            self._old_term = None

    # --- the interface --------------------------------------------------------------------
    def check(self, requests: Sequence[ExperimentRequest]) -> None:
        """Refuse what cannot run here: unknown axes, factors or noise, limits, bounds.

        Raises
        ------
        InputError
            One line naming the first problem.
        """
        for r in requests:
            where = f"experiment {r.key}"
            unknown = [a for a in r.axes if a not in self.options.axes]
            if unknown:
                raise InputError(f"{where}: axis {unknown[0]} is not mapped to a pid instance "
                                 f"(mapped: {', '.join(self.options.axes)})")
            for axis in r.axes:
                ax = self.options.axes[axis]
                for factor, value in r.gains[axis].items():
                    param = ax.parameter(factor)
                    if param is None:
                        raise InputError(f"{where}: factor {factor} maps to no pid parameter "
                                         f"of {ax.pid} (add it to axes.{axis}.parameters)")
                    self._check_bounds(where, axis, factor, value)
                    if param in ZERO_MEANS_NO_LIMIT and value < 0:
                        raise InputError(f"{where}: {axis}.{factor} = {value:g}: {param} is a "
                                         "limit (0 = no limit), it cannot be negative")
            extra_noise = set(r.noise) - {self.options.feedrate_noise}
            if extra_noise:
                raise InputError(f"{where}: unknown noise factor {sorted(extra_noise)[0]} (this "
                                 f"backend varies only {self.options.feedrate_noise!r}, "
                                 f"{self.options.feedrate_unit})")
            if self.options.feedrate_noise not in r.noise:
                raise InputError(f"{where}: no {self.options.feedrate_noise!r} level")
            if not r.noise[self.options.feedrate_noise] > 0:
                raise InputError(f"{where}: the feedrate must be positive")
            for key, limit in r.safety.items():
                if key not in SAFETY_KEYS:
                    raise InputError(f"{where}: safety limit {key!r} cannot be enforced by the "
                                     f"linuxcnc backend (it enforces {', '.join(SAFETY_KEYS)})")
                if not limit > 0:
                    raise InputError(f"{where}: safety {key} must be positive")
            if self.options.mode == "attach" and "following_error_limit" in r.safety:
                for axis in r.axes:
                    if axis not in self.session.restore_enable:
                        raise InputError(
                            f"{where}: attach mode cannot disable {self.options.axes[axis].pid}"
                            f" on a following-error trip: its enable pin is driven by the HAL")
            if r.mode == "machine" and self.options.path is not None:
                if set(r.axes) != set(self.options.axes):
                    raise InputError(f"{where}: the machine path moves every mapped axis "
                                     f"({', '.join(self.options.axes)})")
            self._check_motion(r, where)
        self._warn_unlimited(requests)

    def _check_motion(self, r: ExperimentRequest, where: str) -> None:
        # The peak speed is at most the feedrate (tangential on a path): checked against the
        # INI's MAX_VELOCITY as if reached, and the travel from where each axis starts.
        speed = r.noise[self.options.feedrate_noise] / 60.0
        if r.mode == "machine":
            columns = list(zip(*self._path(r), strict=True))
        else:
            columns = [(0.0, self.options.axes[a].stroke) for a in r.axes]
        for axis, column in zip(r.axes, columns, strict=True):
            start = self._start.get(axis, 0.0)
            check_motion(self.machine, axis, speed, self.options.acceleration,
                         start + min(column), start + max(column), where)

    def _warn_unlimited(self, requests: Sequence[ExperimentRequest]) -> None:
        if self._warned or not requests:
            return
        self._warned = True
        if any("following_error_limit" in r.safety for r in requests):
            return
        if all(self.machine.limit_at(a, 0.0) is not None for a in self.options.axes):
            return
        warnings.warn(ExtremeValueWarning(
            "no following-error limit: set [safety] following_error_limit (or FERROR in the "
            "INI) or nothing stops an axis whose gains do not hold it"), stacklevel=2)

    def _commanded(self) -> dict[str, float]:
        pins = {a: self.options.axes[a].pin("command") for a in self.session.layout.axes}
        now = self.session.get(list(pins.values()))
        return {a: float(now[p]) for a, p in pins.items()}

    def _limits(self, request: ExperimentRequest, axes: list[str],
                motion: Motion) -> dict[str, tuple[float, str] | None]:
        """Each axis's following-error limit and where it comes from: the campaign's
        ``[safety]``, else the INI's ``FERROR`` / ``MIN_FERROR`` at the move's peak speed
        (``MIN_FERROR`` for an axis that holds still)."""
        given = request.safety.get("following_error_limit")
        out: dict[str, tuple[float, str] | None] = {}
        for axis in self.session.layout.axes:
            if given is not None:
                out[axis] = (float(given), "")
                continue
            speed = float(motion.peak_speed[axes.index(axis)]) if axis in axes else 0.0
            out[axis] = self.machine.limit_at(axis, speed)
        return out

    def _check_bounds(self, where: str, axis: str, factor: str, value: float) -> None:
        f = self.factors.get(factor)
        if f is not None and not f.contains(value):
            raise InputError(f"{where}: {axis}.{factor} = {value:g} is outside the campaign "
                             f"bounds [{f.lower:g}, {f.upper:g}]")

    def iter_results(
        self, requests: Sequence[ExperimentRequest]
    ) -> Iterator[tuple[int, ExperimentOutcome]]:
        """Run the requests one after the other on the one HAL; yield each as it ends."""
        for index, request in enumerate(requests):
            try:
                outcome = self._run(request)
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as exc:  # noqa: BLE001 - a failed experiment, never a raise
                outcome = ExperimentOutcome.failed(f"{type(exc).__name__}: {exc}")
            yield index, outcome

    def describe(self) -> dict[str, Any]:
        """Name, plant line, units and details (HAL files, pid instances, mode) for the report."""
        o = self.options
        pids = ", ".join(f"{a}: {ax.pid}" for a, ax in o.axes.items())
        details = [*self.session.describe_hal(), ["pid instances", pids]]
        for axis, ax in o.axes.items():
            mapping = ", ".join(f"{f} -> {ax.pid}.{ax.parameter(f)}" for f in self.factors
                                if ax.parameter(f))
            details.append([f"{axis} parameters", mapping or "(none)"])
            details.append([f"{axis} pins", f"command {ax.pin('command')}, feedback "
                            f"{ax.pin('feedback')}, output {ax.pin('output')}"])
        limits = [p for ax in o.axes.values() for f in self.factors
                  if (p := ax.parameter(f)) in ZERO_MEANS_NO_LIMIT]
        if limits:
            details.append(["LinuxCNC meaning", f"{', '.join(sorted(set(limits)))} = 0 means "
                            "no limit"])
        for line in self.session.recovered:
            details.append(["recovered", line])
        return {
            "name": self.name,
            "plant": f"LinuxCNC HAL pid ({o.mode} mode): {pids}",
            "units": {"position": o.position_unit, "velocity": o.velocity_unit,
                      o.feedrate_noise: o.feedrate_unit, "following_error": o.position_unit},
            "details": details,
        }

    def close(self) -> None:
        """Stop, restore the original values, unload HAL (own mode), release the lock."""
        if self._closed:
            return
        self._closed = True
        try:
            self.session.close()
        finally:
            self._restore_sigterm()

    # --- one experiment -------------------------------------------------------------------
    def _run(self, request: ExperimentRequest) -> ExperimentOutcome:
        self.check([request])
        feedrate = request.noise[self.options.feedrate_noise]
        if request.mode == "machine":
            return self._move(request, list(request.axes), feedrate, self._path(request))
        # Design of Experiment I: axes run alone, one after the other.
        results = [self._move(request, [a], feedrate, [[0.0], [self.options.axes[a].stroke]])
                   for a in request.axes]
        if len(results) == 1:
            return results[0]
        return _combine(results, request.axes)

    def _path(self, request: ExperimentRequest) -> list[list[float]]:
        if self.options.path is not None:
            # The path's columns follow [backend.axes]; the run's axes may come in another order.
            order = [list(self.options.axes).index(a) for a in request.axes]
            return [[point[j] for j in order] for point in self.options.path]
        return [[0.0] * len(request.axes),
                [self.options.axes[a].stroke for a in request.axes]]

    def _move(self, request: ExperimentRequest, axes: list[str], feedrate: float,
              path: list[list[float]]) -> ExperimentOutcome:
        o = self.options
        motion = plan_motion(feedrate, path, self.ts_s, o.acceleration, o.jerk, o.profile,
                             o.dwell_s)
        limits = self._limits(request, axes, motion)
        values: dict[str, float] = {}
        for axis in request.axes:
            ax = o.axes[axis]
            for factor, value in request.gains[axis].items():
                values[f"{ax.pid}.{ax.parameter(factor)}"] = float(value)
        self._arm(limits)
        try:
            self.session.set(values)
        except AgentError as exc:
            return ExperimentOutcome.failed(f"setting the pid parameters failed: {exc}")
        settle_s = self._settle()
        start = np.array([self._hold[a] for a in axes])
        base = float(secrets.randbelow(2**28) * 2**24)
        n = motion.commands.shape[0]
        rows = np.column_stack([base + np.arange(1, n + 1, dtype=np.float64),
                                motion.commands + start])
        stream_cols = [self.session.layout.axes[a].stream for a in axes]
        full = np.empty((n, 1 + len(self.session.layout.axes)))
        full[:, 0] = rows[:, 0]
        for axis, cols in self.session.layout.axes.items():  # axes that stay: hold position
            full[:, cols.stream] = self._hold.get(axis, 0.0)
        for j, col in enumerate(stream_cols):
            full[:, col] = rows[:, 1 + j]
        timeout = o.timeout_s or 2.0 * motion.duration_s + 5.0
        started = time.monotonic()
        reply, logged = self.session.run(full, timeout, self._trips(limits))
        wall = time.monotonic() - started
        return self._outcome(reply, logged, base, n, motion, axes, wall, limits, settle_s)

    def _settle(self) -> float:
        """Wait, at most ``settle_s``, until every axis has stopped (the previous move may still
        be settling with weak gains); return the time waited.

        Every experiment must start from rest: the index y measures from the first logged
        point, so motion left over from the previous experiment would count against this one.
        A steady following error (friction against a loop without integral action) is rest:
        y takes positions relative to the first point.
        """
        o = self.options
        pins = [o.axes[a].pin("feedback") for a in self.session.layout.axes]
        started = time.monotonic()
        calm = 0
        last = self.session.get(pins)
        while time.monotonic() - started < o.settle_s:
            time.sleep(0.005)
            now = self.session.get(pins)
            still = all(abs(now[p] - last[p]) <= o.settle_tolerance for p in pins)
            calm = calm + 1 if still else 0
            if calm >= 2:
                break
            last = now
        return time.monotonic() - started

    def _arm(self, limits: dict[str, tuple[float, str] | None]) -> None:
        """Re-arm after a trip, set the trip limit, note where each axis is commanded."""
        layout = self.session.layout
        names = [self.options.axes[a].pin(r) for a in layout.axes for r in ("command",
                                                                              "feedback")]
        now = self.session.get(names)
        self._hold = {a: now[self.options.axes[a].pin("command")] for a in layout.axes}
        if self._tripped:
            # Bring the command to where the axis stopped, then release the latch, so the
            # re-enabled pid starts with no error instead of a jump.
            hold = np.empty((1, 1 + len(layout.axes)))
            hold[0, 0] = float(secrets.randbelow(2**28) * 2**24)
            for axis, cols in layout.axes.items():
                fb = now[self.options.axes[axis].pin("feedback")]
                hold[0, cols.stream] = fb
                self._hold[axis] = fb
            self.session.run(hold, 5.0, [])
            resets: dict[str, float] = {}
            for axis in self._tripped:
                cols = layout.axes[axis]
                if cols.latch_prefix:
                    resets[f"{cols.latch_prefix}.reset"] = 1
                elif axis in self.session.restore_enable:
                    resets[self.options.axes[axis].pin("enable")] = \
                        self.session.restore_enable[axis]
            self.session.set(resets)
            time.sleep(3 * self.ts_s)
            self.session.set({k: 0 for k in resets if k.endswith(".reset")})
            self._tripped.clear()
        for axis, cols in layout.axes.items():
            if cols.latch_prefix:
                given = limits.get(axis)
                lim = given[0] if given is not None else _NO_LIMIT
                self.session.set({f"tt-fe-{axis}.min": -lim, f"tt-fe-{axis}.max": lim})

    def _trips(self, limits: dict[str, tuple[float, str] | None]) -> list[list[Any]]:
        trips: list[list[Any]] = []
        for axis, cols in self.session.layout.axes.items():
            given = limits.get(axis)
            if cols.latch is not None:
                trips.append(["latch", cols.latch, axis])
            elif given is not None:
                limit = given[0]
                # Clear enable only where the HAL lets us (check() refused the moving axes
                # that it does not); elsewhere the trip stops the feed of commands.
                pin = self.options.axes[axis].pin("enable") \
                    if axis in self.session.restore_enable else ""
                trips.append(["soft", cols.command, cols.feedback, limit, pin, axis])
        return trips

    def _outcome(self, reply: dict[str, Any], logged: NDArray[np.float64], base: float, n: int,
                 motion: Motion, axes: list[str], wall_s: float,
                 limits: dict[str, tuple[float, str] | None],
                 settle_s: float) -> ExperimentOutcome:
        layout = self.session.layout
        idx = logged[:, layout.index] if logged.size else np.empty(0)
        in_run = (idx >= base + 1) & (idx <= base + n)
        run_rows = logged[in_run]
        last = np.flatnonzero(run_rows[:, layout.index] == base + n)
        if last.size:  # the streamer holds its last sample: what follows is no underrun
            run_rows = run_rows[:last[0] + 1]
        keep = np.concatenate([[True], np.diff(run_rows[:, layout.index]) != 0]) \
            if run_rows.shape[0] else np.empty(0, dtype=bool)
        rows = run_rows[keep]
        underruns = int(run_rows.shape[0] - rows.shape[0])
        steps = np.diff(rows[:, layout.index]) if rows.shape[0] else np.empty(0)
        gaps = int(np.sum(steps[steps > 1] - 1))  # index jumps: the log lost those periods
        metrics: dict[str, Any] = {
            "sampler_overruns": max(int(reply.get("missing", 0)), gaps),
            "stream_underruns": underruns,
            "servo_periods_logged": int(rows.shape[0]),
            "motion_s": motion.duration_s,
            "wall_s": wall_s,
            "overhead_s": wall_s - motion.duration_s,
            "settle_s": settle_s,
        }
        if layout.period_col is not None and logged.size:
            periods = run_rows[:, layout.period_col]
            late = int(np.count_nonzero(periods > 1.5 * layout.period_ns))
            metrics["late_servo_periods"] = late
            metrics["max_servo_period_s"] = float(periods.max() * 1e-9) if periods.size else 0.0
        traces: dict[str, NDArray[np.float64]] = {}
        y_axes: dict[str, float] = {}
        for j, axis in enumerate(axes):
            cols = layout.axes[axis]
            cmd, fb = rows[:, cols.command], rows[:, cols.feedback]
            traces[f"{axis}.command"] = cmd
            traces[f"{axis}.feedback"] = fb
            velocity = rows[:, cols.velocity] if cols.velocity is not None else \
                np.diff(fb, prepend=fb[:1]) / self.ts_s
            traces[f"{axis}.velocity"] = velocity
            if cols.output is not None:
                traces[f"{axis}.output"] = rows[:, cols.output]
            if reply["status"] != "done" or rows.shape[0] != n:
                continue
            sat = rows[:, cols.saturated] if cols.saturated is not None else None
            m = axis_metrics(cmd, fb, self.ts_s, float(motion.distance[j]),
                             float(motion.peak_speed[j]), self.options.log_period_s, sat)
            y_axes[axis] = m.pop("y")
            for key, value in m.items():
                metrics[f"{axis}.{key}" if len(axes) > 1 else key] = value
        if len(axes) > 1 and y_axes:
            for key in ("max_following_error", "rms_following_error", "saturation_count"):
                values = [metrics[f"{a}.{key}"] for a in axes]
                metrics[key] = max(values) if key.startswith("max") else (
                    math.sqrt(sum(v * v for v in values) / len(values))
                    if key.startswith("rms") else sum(values))
        status = reply["status"]
        if status == "tripped":
            # Re-arm every axis before the next run: latches are reset and disabled pids
            # re-enabled together, after each command has been brought to its feedback.
            self._tripped = set(layout.axes)
            if run_rows.size:
                cmd_fb = [run_rows[:, layout.axes[a].command] - run_rows[:, layout.axes[a].feedback]
                          for a in axes]
                metrics["max_following_error"] = float(max(np.max(np.abs(e)) for e in cmd_fb))
            return ExperimentOutcome(status="tripped", metrics=metrics, traces=traces,
                                     message=self._trip_message(reply["why"], limits))
        if status != "done":
            return ExperimentOutcome(status="failed", metrics=metrics, traces=traces,
                                     message=f"timed out: {reply['why']}"
                                     if status == "timeout" else reply["why"])
        if metrics["sampler_overruns"] > self.options.max_lost_samples:
            return ExperimentOutcome(status="failed", metrics=metrics, traces=traces,
                                     message=f"sampler lost {metrics['sampler_overruns']} log "
                                     "rows (overruns)")
        if rows.shape[0] != n:
            return ExperimentOutcome.failed(
                f"logged {rows.shape[0]} of {n} servo periods", **metrics)
        message = ""
        if underruns:
            message = f"{underruns} servo periods without a new command (streamer underruns)"
        return ExperimentOutcome(status="done", y=None if len(axes) > 1 else y_axes[axes[0]],
                                 y_axes=y_axes if len(axes) > 1 else None, metrics=metrics,
                                 traces=traces, message=message)


    def _trip_message(self, why: str, limits: dict[str, tuple[float, str] | None]) -> str:
        axis = why.split(":", 1)[0].removeprefix("axis ").strip()
        given = limits.get(axis)
        if given is None:
            return why
        source = f", {given[1]}" if given[1] else ""
        return f"{why} (limit {given[0]:g} {self.options.position_unit}{source}); output disabled"


def _combine(results: list[ExperimentOutcome], axes: Sequence[str]) -> ExperimentOutcome:
    """One outcome of axes run one after the other (the worst status wins)."""
    for status in ("failed", "tripped"):
        for axis, r in zip(axes, results, strict=True):
            if r.status == status:
                return ExperimentOutcome(status=status, metrics=r.metrics,
                                         message=f"{axis}: {r.message}")
    metrics = {f"{a}.{k}": v for a, r in zip(axes, results, strict=True)
               for k, v in r.metrics.items()}
    y_axes = {a: float(r.y) for a, r in zip(axes, results, strict=True) if r.y is not None}
    return ExperimentOutcome(status="done", y_axes=y_axes, metrics=metrics)


def _sigterm(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def build_linuxcnc(options: LinuxCNCOptions, context: BackendContext) -> LinuxCNCBackend:
    """Registry factory: the backend for a validated ``[backend] kind = "linuxcnc"`` table.

    Parameters
    ----------
    options
        The validated table.
    context
        The campaign's folders (HAL files relative to ``base_dir``; journal in ``state_dir``)
        and factors (their bounds are enforced).
    """
    if not isinstance(options, LinuxCNCOptions):
        raise RuntimeFailure("build_linuxcnc needs LinuxCNCOptions")
    return LinuxCNCBackend(options, context)
