"""The names of the traces a backend logs, what each one is, and how to read them back.

A backend's :meth:`~taguchi_tune.backends.base.ExperimentBackend.describe` says, under
``"traces"``, which signals it stores with each experiment (docs/backends.md, "Traces"): a name
(``{axis}`` stands for the axis name), its *role* — ``time``, ``command``, ``feedback``,
``following_error``, ``velocity``, ``velocity_error``, ``output`` — and its *quantity*
(``time``, ``position``, ``velocity``, ``output``), whose unit is the campaign's ``[units]``
entry of that name (else the backend's). A backend that stores no time trace gives its sample
period as ``"trace_period_s"``. The report reads every backend's traces through
:class:`TraceNames`: command against feedback and the following error over time, whatever the
backend calls them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["QUANTITY", "ROLES", "STANDARD", "TraceNames", "describe_traces",
           "servo_period_s"]

#: What a trace can be (the report plots command, feedback and following error; the others
#: where a backend logs them).
ROLES = ("time", "command", "feedback", "following_error", "velocity", "velocity_error",
         "output")

#: The quantity (hence the unit) of each role.
QUANTITY = {"time": "time", "command": "position", "feedback": "position",
            "following_error": "position", "velocity": "velocity",
            "velocity_error": "velocity", "output": "output"}

#: The names an external program may return (docs/backends.md), and what the report assumes
#: for a store whose backend named none: ``t`` in seconds, then per axis.
STANDARD: dict[str, str] = {
    "t": "time",
    "{axis}.command": "command",
    "{axis}.feedback": "feedback",
    "{axis}.following_error": "following_error",
    "{axis}.position_error": "following_error",
    "{axis}.velocity": "velocity",
    "{axis}.velocity_error": "velocity_error",
    "{axis}.output": "output",
}


def servo_period_s(metrics: Mapping[str, Any]) -> float | None:
    """The servo period an experiment's metrics tell (``motion_s`` over
    ``servo_periods_logged``, what a backend that logs every servo period records), or
    ``None`` when they tell none. Only a finished experiment's counts: a tripped one logged
    fewer periods than its planned motion time."""
    n, motion = metrics.get("servo_periods_logged"), metrics.get("motion_s")
    if not n or not motion or not math.isfinite(float(motion)):
        return None
    return float(motion) / float(n)


def describe_traces(names: Mapping[str, str], period_s: float | None = None) -> dict[str, Any]:
    """The ``describe()`` entries of a backend that logs the traces ``names`` (name -> role).

    Parameters
    ----------
    names
        Trace name (``{axis}`` for the axis) -> role (one of :data:`ROLES`).
    period_s
        The sample period, for a backend that stores no ``time`` trace.

    Raises
    ------
    ValueError
        For a role that is not one of :data:`ROLES` (a programming error in a backend).
    """
    bad = [r for r in names.values() if r not in ROLES]
    if bad:
        raise ValueError(f"unknown trace role(s) {bad}; known: {', '.join(ROLES)}")
    out: dict[str, Any] = {"traces": {n: {"role": r, "quantity": QUANTITY[r]}
                                      for n, r in names.items()}}
    if period_s is not None:
        out["trace_period_s"] = float(period_s)
    return out


@dataclass(frozen=True)
class TraceNames:
    """How to find each role's trace among an experiment's stored arrays.

    Parameters
    ----------
    roles
        Trace name (``{axis}`` for the axis) -> role, in the order to try them.
    period_s
        Sample period when no ``time`` trace is stored.
    """

    roles: Mapping[str, str]
    period_s: float | None = None

    @classmethod
    def of(cls, described: Mapping[str, Any] | None) -> TraceNames:
        """From a backend's stored ``describe()`` (the :data:`STANDARD` names when it has none)."""
        doc = described or {}
        traces = doc.get("traces")
        roles: dict[str, str] = {}
        if isinstance(traces, Mapping):
            for name, info in traces.items():
                role = info.get("role") if isinstance(info, Mapping) else None
                if role in ROLES:
                    roles[str(name)] = str(role)
        period = doc.get("trace_period_s")
        return cls(roles or dict(STANDARD),
                   float(period) if isinstance(period, int | float) and period > 0 else None)

    def _find(self, arrays: Mapping[str, np.ndarray], axis: str, role: str
              ) -> np.ndarray | None:
        for name, r in self.roles.items():
            if r == role:
                value = arrays.get(name.replace("{axis}", axis))
                if value is not None:
                    return np.asarray(value, dtype=float)
        return None

    def signal(self, arrays: Mapping[str, np.ndarray], axis: str, role: str
               ) -> np.ndarray | None:
        """The ``role`` trace of ``axis``; feedback and following error derived from each other
        and the command when only two of the three are stored. ``None`` when absent."""
        found = self._find(arrays, axis, role)
        if found is not None or role not in ("feedback", "following_error"):
            return found
        command = self._find(arrays, axis, "command")
        other = self._find(arrays, axis, "following_error" if role == "feedback" else "feedback")
        if command is None or other is None or len(command) != len(other):
            return None  # absent, or logged at other rates: sample by sample they do not pair
        return command - other

    def time(self, arrays: Mapping[str, np.ndarray], n: int) -> tuple[np.ndarray, bool]:
        """The sample times of a trace of ``n`` samples, and whether they are in seconds.

        The stored time trace when it has ``n`` samples; else (a trace logged at another rate,
        e.g. every servo period beside a 50 ms log) the backend's sample period; else, beside
        a time trace of another length, ``n`` samples spread evenly over its span; else sample
        numbers (a backend that gave neither a time trace nor its period).
        """
        logged = None
        for name, role in self.roles.items():
            if role == "time" and "{axis}" not in name and name in arrays:
                logged = np.asarray(arrays[name], dtype=float)
                break
        if logged is not None and len(logged) == n:
            return logged, True
        if self.period_s is not None:
            return np.arange(n) * self.period_s, True
        if logged is not None and len(logged) >= 2 and n >= 2:
            return logged[0] + np.arange(n) * ((logged[-1] - logged[0]) / (n - 1)), True
        return np.arange(n, dtype=float), False

    def has(self, arrays: Mapping[str, np.ndarray], axis: str) -> bool:
        """Whether a run logged a following error (stored or derived) for ``axis``."""
        return self.signal(arrays, axis, "following_error") is not None
