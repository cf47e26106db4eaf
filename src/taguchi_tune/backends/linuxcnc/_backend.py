"""The LinuxCNC backend: tune LinuxCNC's own HAL ``pid`` on a real HAL (docs/backends.md).

One experiment: set the request's factors on each axis's pid instance (full precision, read
back exactly), arm the following-error trip, stream the motion (the stroke, or all axes together
on the path for a machine run) at the noise level's feedrate one command per servo period, log
every servo period, and compute the paper's index y and the usual metrics from the log. The HAL
session stays up for the whole campaign (:class:`~._session.HalSession`).
"""

from __future__ import annotations

import secrets
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from types import FrameType
from typing import Any

import numpy as np

from taguchi_tune.backends.base import (
    ExperimentBackend,
    ExperimentOutcome,
    ExperimentRequest,
    request_move,
)
from taguchi_tune.backends.linuxcnc._checks import RequestChecks
from taguchi_tune.backends.linuxcnc._machine import MachineIni, check_motion
from taguchi_tune.backends.linuxcnc._motion import (
    identification_motion,
    plan_motion,
    plan_return,
)
from taguchi_tune.backends.linuxcnc._options import ZERO_MEANS_NO_LIMIT, LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._outcome import Limits, measure, settle_metrics, trip_message
from taguchi_tune.backends.linuxcnc._rest import settle
from taguchi_tune.backends.linuxcnc._session import AgentError, HalSession
from taguchi_tune.backends.registry import BackendContext
from taguchi_tune.backends.traces import describe_traces
from taguchi_tune.errors import RuntimeFailure

__all__ = ["LinuxCNCBackend", "build_linuxcnc"]

_NO_LIMIT = 1e30


class LinuxCNCBackend(RequestChecks, ExperimentBackend):
    """Experiments on LinuxCNC's ``pid`` component in a real HAL.

    Parameters
    ----------
    options
        The validated ``[backend]`` table.
    context
        The campaign's folders, seed and factors.
    """

    name = "linuxcnc"
    #: Identification moves of Design of Experiment I (``extra["identification"]``): the
    #: move's command streamed to the pid from where the axis stands, as the stroke is.
    identification_kinds = frozenset({"step", "chirp"})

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
        # The HAL's own values of the tuned parameters: after a trip they bring the axis home.
        self._home = self.session.get([f"{ax.pid}.{p}" for a, ax in options.axes.items()
                                       for p in parameters[a]])
        self._returned = 0.0
        # The gentlest feedrate asked for so far: the default speed of the move back home.
        self._gentlest = float("inf")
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
        """Refuse what cannot run here (:meth:`RequestChecks.check`); remember the gentlest
        feedrate asked for, the default speed of the move back to the start after a trip."""
        super().check(requests)
        feeds = [r.noise[self.options.feedrate_noise] for r in requests]
        self._gentlest = min([self._gentlest, *feeds])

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

    def checks_rest(self, mode: str) -> str | None:
        """Every run is read in the move's dwells, when they are at least
        :data:`~taguchi_tune.control.rest.REST_WINDOW_S` long."""
        from taguchi_tune.control.rest import REST_WINDOW_S

        if self.options.dwell_s < REST_WINDOW_S:
            return (f"the moves' dwells ([backend] dwell_s = {self.options.dwell_s:g}) are "
                    f"shorter than the {REST_WINDOW_S:g} s the check reads: raise dwell_s to "
                    f"{REST_WINDOW_S:g}")
        return None

    def describe(self) -> dict[str, Any]:
        """Name, plant line, units, details (HAL files, pid instances, mode) and the traces
        (docs/backends.md) for the report."""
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
            # Every servo period of a run, from the sampler (no time column: the period).
            **describe_traces({"{axis}.command": "command", "{axis}.feedback": "feedback",
                               "{axis}.velocity": "velocity", "{axis}.output": "output"},
                              period_s=self.ts_s),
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

    def _move(self, request: ExperimentRequest, axes: list[str], feedrate: float,
              path: list[list[float]]) -> ExperimentOutcome:
        o = self.options
        move = request_move(request)
        motion = (identification_motion(move, self.ts_s) if move is not None
                  else plan_motion(feedrate, path, self.ts_s, o.acceleration, o.jerk,
                                   o.profile, o.dwell_s))
        limits = self._limits(request, axes, motion)
        values: dict[str, float] = {}
        for axis in request.axes:
            ax = o.axes[axis]
            for factor, value in request.gains[axis].items():
                values[f"{ax.pid}.{ax.parameter(factor)}"] = float(value)
        self._arm(limits, feedrate)
        try:
            self.session.set(values)
        except AgentError as exc:
            return ExperimentOutcome.failed(f"setting the pid parameters failed: {exc}")
        layout = self.session.layout
        settled = settle(self.session, o, layout,
                         {a: (lim[0] if lim else None) for a, lim in limits.items()},
                         self.session.restore_enable)
        extra = {"return_distance": self._returned} if self._returned else {}
        self._returned = 0.0
        if settled.tripped:
            # The new gains tripped the axis at rest, before the move: nothing is streamed.
            self._tripped = set(layout.axes)
            metrics = {"max_following_error": settled.max_error, "motion_s": 0.0,
                       "wall_s": settled.waited_s, "overhead_s": settled.waited_s,
                       **settle_metrics(settled), **extra}
            why = f"{settled.tripped} while waiting for rest, before the move"
            return ExperimentOutcome(status="tripped", metrics=metrics,
                                     message=trip_message(why, limits, o.position_unit))
        start = np.array([self._hold[a] for a in axes])
        for j, axis in enumerate(axes):  # where the axes really stand now
            check_motion(self.machine, axis, 0.0, 0.0, float(start[j] + motion.low[j]),
                         float(start[j] + motion.high[j]), f"experiment {request.key}")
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
        if reply["status"] == "tripped":
            # Re-arm every axis before the next run: latches are reset and disabled pids
            # re-enabled together, after each command has been brought to its feedback.
            self._tripped = set(layout.axes)
        return measure(reply, logged, layout, o, base, n, motion, axes, wall, limits, settled,
                       extra)

    def _arm(self, limits: Limits, feedrate: float) -> None:
        """Re-arm after a trip (and bring the axes back to their start), set the trip limits,
        note where each axis is commanded."""
        layout = self.session.layout
        names = [self.options.axes[a].pin(r) for a in layout.axes for r in ("command",
                                                                              "feedback")]
        now = self.session.get(names)
        self._hold = {a: now[self.options.axes[a].pin("command")] for a in layout.axes}
        if self._tripped:
            # Bring the command to where the axis stopped, then release the latch, so the
            # re-enabled pid starts with no error instead of a jump.
            self._hold = {a: now[self.options.axes[a].pin("feedback")] for a in layout.axes}
            self._hold_at(self._hold)
            resets: dict[str, float] = {}
            for axis in self._tripped:
                cols = layout.axes[axis]
                if cols.latch_prefix:
                    resets[f"{cols.latch_prefix}.reset"] = 1
                elif axis in self.session.restore_enable:
                    resets[self.options.axes[axis].pin("enable")] = \
                        self.session.restore_enable[axis]
            # The gains that tripped may not hold the axis: the HAL's own take it home. The
            # new limits come first: under the old ones the latch could set again at once.
            self.session.set(self._home)
            self._set_limits(limits)
            self.session.set(resets)
            time.sleep(3 * self.ts_s)
            self.session.set({k: 0 for k in resets if k.endswith(".reset")})
            self._tripped.clear()
            self._go_home(limits, feedrate)
        self._set_limits(limits)

    def _set_limits(self, limits: Limits) -> None:
        for axis, cols in self.session.layout.axes.items():
            if cols.latch_prefix:
                given = limits.get(axis)
                lim = given[0] if given is not None else _NO_LIMIT
                self.session.set({f"tt-fe-{axis}.min": -lim, f"tt-fe-{axis}.max": lim})

    def _go_home(self, limits: Limits, feedrate: float) -> None:
        """After a trip: move every axis from where it stopped back to where the campaign
        started it with the HAL's own gains, at ``return_feedrate`` (default: the gentlest
        feedrate asked for so far), never faster than the experiment.

        Raises
        ------
        RuntimeFailure
            When that move trips or does not finish: the axis stays where it is.
        """
        layout = self.session.layout
        axes = list(layout.axes)
        here = np.array([self._hold[a] for a in axes])
        home = np.array([self._start[a] for a in axes])
        if float(np.max(np.abs(here - home))) <= self.options.settle_tolerance:
            return
        settle(self.session, self.options, layout, {}, {})  # let it stop coasting first
        now = self.session.get([self.options.axes[a].pin("feedback") for a in axes])
        here = np.array([now[self.options.axes[a].pin("feedback")] for a in axes])
        self._hold_at(dict(zip(axes, here, strict=True)))
        feed = min(feedrate, self.options.return_feedrate or self._gentlest)
        path = plan_return(here, home, feed / 60.0, self.options.acceleration, self.ts_s)
        base = float(secrets.randbelow(2**28) * 2**24)
        rows = np.empty((path.shape[0], 1 + len(axes)))
        rows[:, 0] = base + np.arange(1, path.shape[0] + 1)
        for j, cols in enumerate(layout.axes.values()):
            rows[:, cols.stream] = path[:, j]
        timeout = path.shape[0] * self.ts_s * 2.0 + 5.0
        reply, _ = self.session.run(rows, timeout, self._trips(limits))
        if reply["status"] != "done":
            self._tripped = set(axes)
            raise RuntimeFailure(f"after a trip, the move back to the start position "
                                 f"({', '.join(f'{a} {v:g}' for a, v in self._start.items())})"
                                 f" at {feed:g} did not finish with the HAL's own gains "
                                 f"(a lower [backend] return_feedrate may hold): {reply['why']}")
        self._returned = float(np.linalg.norm(here - home))
        self._hold = dict(self._start)

    def _hold_at(self, where: dict[str, float]) -> None:
        """Command each axis to stay at ``where`` (one streamed row)."""
        layout = self.session.layout
        hold = np.empty((1, 1 + len(layout.axes)))
        hold[0, 0] = float(secrets.randbelow(2**28) * 2**24)
        for axis, cols in layout.axes.items():
            hold[0, cols.stream] = where[axis]
        self.session.run(hold, 5.0, [])

    def _trips(self, limits: Limits) -> list[list[Any]]:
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
