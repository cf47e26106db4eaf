"""What the LinuxCNC backend refuses before anything runs (docs/backends.md, "What check
refuses"; docs/linuxcnc.md for the INI's limits).

A mixin of :class:`~._backend.LinuxCNCBackend`: it reads the backend's options, factors, HAL
session (which enable pins it may clear), the INI (:class:`~._machine.MachineIni`) and where
each axis started, and raises one :class:`InputError` line for the first problem.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

from taguchi_tune.backends.base import ExperimentRequest, request_move
from taguchi_tune.backends.linuxcnc._machine import MachineIni, check_motion
from taguchi_tune.backends.linuxcnc._motion import Motion, identification_motion
from taguchi_tune.backends.linuxcnc._options import ZERO_MEANS_NO_LIMIT, LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._outcome import Limits
from taguchi_tune.control.factors import Factor
from taguchi_tune.control.identification import (
    ChirpMove,
    StepMove,
    move_label,
    move_peak_following_error,
    move_peaks,
)
from taguchi_tune.errors import ExtremeValueWarning, InputError

if TYPE_CHECKING:
    from taguchi_tune.backends.linuxcnc._session import HalSession

__all__ = ["RequestChecks", "SAFETY_KEYS"]

#: Safety limits this backend enforces (in position units).
SAFETY_KEYS = ("following_error_limit",)


class RequestChecks:
    """``check(requests)`` and the following-error limits of a request."""

    options: LinuxCNCOptions
    factors: dict[str, Factor]
    session: HalSession
    machine: MachineIni
    ts_s: float
    _start: dict[str, float]
    _warned: bool

    def _path(self, request: ExperimentRequest) -> list[list[float]]:
        if self.options.path is not None:
            # The path's columns follow [backend.axes]; the run's axes may come in another order.
            order = [list(self.options.axes).index(a) for a in request.axes]
            return [[point[j] for j in order] for point in self.options.path]
        return [[0.0] * len(request.axes),
                [self.options.axes[a].stroke for a in request.axes]]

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
        move = request_move(r)
        if move is not None:
            self._check_identification(r, move, where)
            return
        if r.mode == "machine":
            columns = list(zip(*self._path(r), strict=True))
        else:
            columns = [(0.0, self.options.axes[a].stroke) for a in r.axes]
        for axis, column in zip(r.axes, columns, strict=True):
            start = self._start.get(axis, 0.0)
            check_motion(self.machine, axis, speed, self.options.acceleration,
                         start + min(column), start + max(column), where)

    def _check_identification(self, r: ExperimentRequest, move: StepMove | ChirpMove,
                              where: str) -> None:
        """An identification move: one axis alone, its own speed, acceleration and travel
        within the INI's limits, and its following-error bound below the trip limit (the
        campaign's, else the INI's ``FERROR`` at its peak speed)."""
        if r.mode != "axis" or len(r.axes) != 1:
            raise InputError(f"{where}: an identification move runs one axis alone (Design of "
                             "Experiment I)", about=("doe1", "identification", "moves"))
        (axis,) = r.axes
        motion = identification_motion(move, self.ts_s)
        low, high, speed, accel = move_peaks(motion.commands[:, 0], self.ts_s)
        start = self._start.get(axis, 0.0)
        label = f"{where} ({move_label(move)})"
        check_motion(self.machine, axis, speed, accel, start + low, start + high, label)
        given = r.safety.get("following_error_limit")
        limit = (float(given), "[safety] following_error_limit") if given is not None else \
            self.machine.limit_at(axis, speed)
        peak = move_peak_following_error(move)
        if limit is not None and not peak < limit[0]:
            raise InputError(f"{label} could reach a following error of {peak:g} "
                             f"{self.options.position_unit}, not below {limit[1] or 'the limit'}"
                             f" = {limit[0]:g}", about=("doe1", "identification", "moves"))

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
                motion: Motion) -> Limits:
        """Each axis's following-error limit and where it comes from: the campaign's
        ``[safety]``, else the INI's ``FERROR`` / ``MIN_FERROR`` at the move's peak speed
        (``MIN_FERROR`` for an axis that holds still)."""
        given = request.safety.get("following_error_limit")
        out: Limits = {}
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
