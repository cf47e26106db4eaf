"""What the twin reads from a campaign store: the traces a backend logged, nothing else.

Per axis experiment (docs/twin.md §4): the gains and noise level of its request and, every
servo period, ``AXIS.command``, ``AXIS.feedback`` and (where logged) ``AXIS.output``; the
period is the logged motion time over the logged periods (``motion_s`` /
``servo_periods_logged``, as the LinuxCNC backend and the simulator with ``servo_traces`` record
them), or the ``servo_period_s`` an external program's campaign declares. Which controller law
the factors feed comes from the backend: LinuxCNC's ``pid`` (the factor -> pid parameter map of
``[backend.axes.X] parameters``), the paper's MMC filter on the simulator, and for an external
program the law its ``[backend] law`` declares (with ``law_settings`` and ``parameters``).
Anything missing or damaged is one :class:`InputError` naming the store, the experiment and the
trace.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.backends.base import IDENTIFICATION
from taguchi_tune.backends.traces import servo_period_s
from taguchi_tune.errors import InputError
from taguchi_tune.twin.laws import LAWS, Law

__all__ = ["Move", "AxisTraces", "history_traces", "read_traces"]

Array = NDArray[np.float64]

#: Backend kind -> (law, default alignment of the logged feedback). Alignment 1: the
#: feedback logged with period k is measured after the law ran (LinuxCNC's sampler runs last
#: in the thread); 0: it is the one the law read (the simulator's encoder, and what the
#: protocol asks of an external program, docs/backends.md). An external program's law is the
#: one its campaign declares (``None`` here).
_BACKENDS: dict[str, tuple[str | None, int]] = {
    "linuxcnc": ("linuxcnc_pid", 1), "simulator": ("mmc", 0), "external": (None, 0)}


def _backend_law(where: str, backend: Mapping[str, Any]) -> tuple[Law, int]:
    """The law a store's or study's backend applies the gains with, and the feedback
    alignment.

    Raises
    ------
    InputError
        A backend the twin does not read, or an external program without a declared law.
    """
    kind = str(backend.get("kind", ""))
    if kind not in _BACKENDS:
        raise InputError(f"{where}: the twin reads the traces of the simulator and linuxcnc "
                         f"backends and of external programs that declare their law, not of "
                         f"the {kind or 'unnamed'} backend")
    name, align = _BACKENDS[kind]
    if name is None:
        name = backend.get("law")
        if not name:
            raise InputError(f"{where}: the external program declares no controller law "
                             "([backend] law), so the twin cannot read its traces")
        return Law(str(name), dict(backend.get("law_settings") or {})), align
    return Law(name), align


def _declared_period(backend: Mapping[str, Any]) -> float | None:
    """An external program's declared servo period (``None`` for the other backends, whose
    experiments log it)."""
    if backend.get("kind") != "external" or not backend.get("servo_period_s"):
        return None
    return float(backend["servo_period_s"])


@dataclass(frozen=True)
class Move:
    """One logged experiment of one axis."""

    key: str
    status: str
    gains: Mapping[str, float]
    noise: Mapping[str, float]
    command: Array
    feedback: Array
    output: Array | None


@dataclass(frozen=True)
class AxisTraces:
    """Everything the twin of one axis is fitted on.

    Attributes
    ----------
    law
        The controller law with its fixed parameters (the factors' values come per move).
    factor_map
        Campaign factor -> law parameter.
    align
        The backend's feedback alignment (see :mod:`taguchi_tune.twin._kernel`).
    fe_limit
        The campaign's following-error limit (0: none).
    """

    store: str
    axis: str
    backend: str
    law: Law
    factor_map: Mapping[str, str]
    moves: tuple[Move, ...]
    ts_s: float
    log_every: int
    align: int
    fe_limit: float
    position_unit: str
    output_unit: str

    def law_params(self, gains: Mapping[str, float]) -> dict[str, float]:
        """Campaign gains -> the law's parameters (factors the law does not know are kept out
        by :func:`read_traces`)."""
        return {self.factor_map[k]: float(v) for k, v in gains.items()}


def _axes_of(records: list[Any], runs: str = "axis") -> list[str]:
    axes: list[str] = []
    for r in records:
        if r.request.mode != runs or (runs == "axis" and len(r.request.axes) != 1):
            continue
        axes += [a for a in r.request.axes if a not in axes]
    return axes


def _of(record: Any, axis: str, runs: str) -> bool:
    """Whether ``record`` is one of ``axis``'s moves of the kind ``runs`` reads."""
    if runs == "machine":
        return record.request.mode == "machine" and axis in record.request.axes
    return record.request.mode == "axis" and record.request.axes == (axis,)


def read_traces(store_path: str | os.PathLike[str], axis: str | None = None,
                runs: str = "axis") -> AxisTraces:
    """Read one axis's servo-period traces from a campaign store.

    Parameters
    ----------
    store_path
        The campaign store (read only).
    axis
        The axis; default: the only axis with single-axis experiments (several: an error
        naming them).
    runs
        ``"axis"``: the axis's single-axis experiments (Design of Experiment I);
        ``"machine"``: its moves in the machine runs (Design of Experiment II, every axis
        together on the machine path: a twin of the axis as the assembled machine loads it,
        docs/twin.md §7). The two are not mixed: the mechanism's loads differ.

    Raises
    ------
    InputError
        No such store, axis or traces; a trace with a NaN, a gap or a length that differs from
        the logged periods; a factor the backend's law does not know.
    """
    from taguchi_tune.campaign.store import CampaignStore

    path = os.fspath(store_path)
    with CampaignStore.open(path, readonly=True) as store:
        config = store.campaign().config
        records = [r for r in store.experiments() if r.status in ("done", "tripped")]
        if runs not in ("axis", "machine"):
            raise InputError(f"runs must be 'axis' or 'machine', not {runs!r}")
        axes = _axes_of(records, runs)
        what = "single-axis experiments" if runs == "axis" else "machine runs"
        if axis is None:
            if len(axes) != 1:
                hint = ("" if axes or runs == "machine" or not _axes_of(records, "machine")
                        else " (it has machine runs: --machine-runs)")
                raise InputError(f"{path}: the store has {what} on "
                                 f"{', '.join(axes) or 'no axis'}; name one with --axis{hint}")
            axis = axes[0]
        elif axis not in axes:
            hint = ("" if runs == "machine" or axis not in _axes_of(records, "machine")
                    else f"; {axis} has machine runs: --machine-runs")
            raise InputError(f"{path}: unknown axis {axis!r} (axes with {what}: "
                             f"{', '.join(axes) or 'none'}{hint})")
        backend = dict(config.get("backend", {}))
        kind = str(backend.get("kind", ""))
        law, align = _backend_law(path, backend)
        mapping = _factor_map(path, kind, backend, axis, config.get("factors", {}), law.name)
        declared = _declared_period(backend)
        moves, periods = [], []
        for r in records:
            if not _of(r, axis, runs):
                continue
            traces = store.traces(r.id)
            moves.append(_move(path, r, axis, traces, declared))
            if r.status == "done":
                periods.append(declared or _period(path, r))
    if not moves or not periods:
        raise InputError(f"{path}: axis {axis} has no experiments with traces")
    ts = float(np.median(periods))
    if any(abs(p - ts) > 1e-6 * ts for p in periods):
        raise InputError(f"{path}: axis {axis}: the servo period differs between experiments")
    pos_unit, out_unit = _units(backend, config.get("units") or {})
    safety = config.get("safety") or {}
    fe_limit = float(safety.get("following_error_limit") or 0.0)
    return AxisTraces(store=path, axis=axis, backend=kind, law=law, factor_map=mapping,
                      moves=tuple(moves), ts_s=ts, log_every=_log_every(backend, ts),
                      align=align, fe_limit=fe_limit, position_unit=pos_unit,
                      output_unit=out_unit)


def _units(backend: Mapping[str, Any], units: Mapping[str, Any]) -> tuple[str, str]:
    """The position and output units of a backend's traces: LinuxCNC's ``position_unit``
    and a speed of it, an external program's campaign ``[units]``, the simulator's counts
    and DAC word."""
    kind = backend.get("kind")
    if kind == "linuxcnc":
        pos = str(backend.get("position_unit", "counts"))
        return pos, f"{pos}/s"
    if kind == "external":
        return str(units.get("position", "position unit")), str(units.get("output", "output"))
    return "counts", "DAC word"


def _log_every(backend: Mapping[str, Any], ts: float) -> int:
    """Servo periods per point of the 50 ms log (the backend's ``log_period_s``, LinuxCNC's
    option; 0.05 s elsewhere)."""
    return max(1, round(float(backend.get("log_period_s", 0.05)) / ts))


def _factor_map(path: str, kind: str, backend: Mapping[str, Any], axis: str,
                factors: Mapping[str, Any], law_name: str) -> dict[str, str]:
    known = LAWS[law_name]
    mapping: dict[str, str] = {}
    explicit: Mapping[str, str] = {}
    if kind == "linuxcnc":
        explicit = (backend.get("axes", {}).get(axis) or {}).get("parameters") or {}
    elif kind == "external":
        explicit = backend.get("parameters") or {}
    for name in factors:
        target = explicit.get(name, name)
        if target not in known:
            raise InputError(f"{path}: factor {name!r} sets {target!r}, which the {law_name} "
                             "law does not know")
        mapping[name] = target
    return mapping


def _period(path: str, record: Any) -> float:
    """The servo period of a finished experiment (a tripped one logged fewer periods than its
    planned motion time, so only ``done`` ones tell)."""
    period = servo_period_s(record.metrics)
    if period is None:
        raise InputError(f"{path}: experiment {record.key} logs no servo period (motion_s, "
                         "servo_periods_logged): a store without servo-period traces; on the "
                         "simulator set [backend] servo_traces = true")
    return period


def _arrays(where: str, axis: str, traces: Mapping[str, np.ndarray],
            declared: float | None = None) -> dict[str, Array]:
    """The command, feedback and output of one experiment, checked (finite, one length, and
    against an external program's ``declared`` servo period)."""
    arrays: dict[str, Array] = {}
    for name in ("command", "feedback", "output"):
        values = traces.get(f"{axis}.{name}")
        if values is None:
            if name == "output":
                continue
            raise InputError(f"{where}: no trace {axis}.{name} (the twin needs the command and "
                             "feedback of every servo period; on the simulator set [backend] "
                             "servo_traces = true; an external program returns them, "
                             "docs/backends.md)")
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise InputError(f"{where}: trace {axis}.{name} holds a NaN or infinity at period "
                             f"{bad}")
        arrays[name] = arr
    n = arrays["command"].size
    if any(a.size != n for a in arrays.values()):
        raise InputError(f"{where}: the traces of {axis} differ in length")
    if n < 10:
        raise InputError(f"{where}: only {n} periods logged")
    _check_declared(where, traces, n, declared)
    return arrays


def _check_declared(where: str, traces: Mapping[str, np.ndarray], n: int,
                    declared: float | None) -> None:
    """An external program's time trace, where it logs one per servo period, steps by the
    servo period its campaign declares (a program that logs every 10 ms under a 1 ms
    declaration would have the twin simulate the wrong loop)."""
    if declared is None:
        return
    t = np.asarray(traces.get("t", ()), dtype=np.float64).reshape(-1)
    if t.size == n and n > 1:
        step = float(np.median(np.diff(t)))
        if not abs(step - declared) <= 1e-3 * declared:
            raise InputError(f"{where}: t steps by {step:g} s, but the campaign declares "
                             f"servo_period_s = {declared:g} s (the servo traces must hold "
                             "every servo period)")


def _move(path: str, record: Any, axis: str, traces: Mapping[str, np.ndarray],
          declared: float | None = None) -> Move:
    where = f"{path}: experiment {record.key}"
    arrays = _arrays(where, axis, traces, declared)
    n = arrays["command"].size
    logged = record.metrics.get("servo_periods_logged")
    if record.status == "done" and logged is not None and int(logged) != n:
        raise InputError(f"{where}: {n} periods in the traces but {int(logged)} logged (a gap)")
    lost = record.metrics.get("sampler_overruns", 0) or 0
    if lost:
        raise InputError(f"{where}: the sampler lost {int(lost)} periods (a gap in the traces)")
    gains = {k: float(v) for k, v in record.request.gains[axis].items()}
    # An identification move's noise level is only what the backend needed a speed for
    # (docs/backends.md): the move is not the campaign's motion at that level.
    ident = IDENTIFICATION in record.request.extra
    return Move(key=record.key, status=record.status, gains=gains,
                noise={} if ident else {k: float(v) for k, v in record.request.noise.items()},
                command=arrays["command"], feedback=arrays["feedback"],
                output=arrays.get("output"))


def history_traces(history: Any) -> AxisTraces:
    """The traces of a tuning study's history (:class:`taguchi_tune.tuning.base.History`),
    as :func:`read_traces` reads a store: what a strategy that fits the twin learns from.

    The study must be a single-axis one whose spec carries the campaign's ``[backend]`` table;
    the servo period is the 50 ms log's period (``t``) over the servo periods per log point,
    or, without ``t`` (LinuxCNC), the experiment's ``servo_period_s`` from its metrics.
    A tripped experiment (no measurement) is a ``tripped`` move.

    Raises
    ------
    InputError
        No backend table, a backend the twin does not read, a missing or damaged trace.
    """
    spec = history.spec
    if len(spec.axes) != 1:
        raise InputError(f"{spec.name}: the twin models one axis at a time, the study has "
                         f"{len(spec.axes)}")
    axis = spec.axes[0]
    backend = dict(spec.backend)
    kind = str(backend.get("kind", ""))
    law, align = _backend_law(spec.name, backend)
    mapping = _factor_map(spec.name, kind, backend, axis,
                          {f.name: None for f in spec.factors}, law.name)
    declared = _declared_period(backend)
    rows = [(history.start.gains, history.start_keys,
             np.asarray(history.start.y[axis], dtype=float).reshape(1, -1))]
    for m in history.batches:
        rows.append(([c.gains for c in m.batch.candidates], m.keys,
                     np.asarray(m.y[axis], dtype=float)))
    moves, periods = [], []
    for i, (gains, keys, y) in enumerate(rows):
        sets = gains if isinstance(gains, list) else [gains]
        flat = [(r, g, j) for r, g in enumerate(sets) for j in range(len(spec.noise_levels))]
        pairs = list(zip(flat, keys, strict=False))
        if i == 0:
            # The identification moves (run to the end at the starting gains, after the
            # baseline): fitted like any move, at no noise level (not the campaign's motion).
            pairs += [((0, sets[0], -1), key) for key in history.identification_keys]
        for (row, g, j), key in pairs:
            traces = history.traces(key)
            where = f"{spec.name}: experiment {key}"
            if traces is None:
                raise InputError(f"{where} logged no traces (the twin needs the command and "
                                 "feedback of every servo period; on the simulator set "
                                 "[backend] servo_traces = true)")
            arrays = _arrays(where, axis, traces, declared)
            done = j < 0 or bool(np.isfinite(y[row, j]))
            t = np.asarray(traces.get("t", ()), dtype=float)
            servo = np.asarray(traces.get("servo_period_s", ()), dtype=float).reshape(-1)
            if done and declared is not None:
                # An external program: the period its campaign declares, the log its own.
                periods.append((declared, _log_every(backend, declared)))
            elif done and t.size > 1:
                per_log = max(1, round(arrays["command"].size / t.size))
                periods.append(((float(t[1] - t[0])) / per_log, per_log))
            elif done and servo.size == 1 and servo[0] > 0.0:
                # No 50 ms time trace (LinuxCNC): the period from the experiment's metrics.
                ts = float(servo[0])
                periods.append((ts, _log_every(backend, ts)))
            moves.append(Move(key=key, status="done" if done else "tripped",
                              gains={k: float(v) for k, v in g[axis].items()},
                              noise={} if j < 0 else {spec.noise_name:
                                                       float(spec.noise_levels[j])},
                              command=arrays["command"], feedback=arrays["feedback"],
                              output=arrays.get("output")))
    if not periods:
        raise InputError(f"{spec.name}: no finished experiment with a 50 ms log (t) or a "
                         "logged servo period to read the servo period from")
    ts = float(np.median([p[0] for p in periods]))
    log_every = int(np.median([p[1] for p in periods]))
    pos_unit, out_unit = _units(backend, {})
    return AxisTraces(store=spec.name, axis=axis, backend=kind, law=law,
                      factor_map=mapping, moves=tuple(moves), ts_s=ts, log_every=log_every,
                      align=align, fe_limit=float(spec.following_error_limit),
                      position_unit=pos_unit, output_unit=out_unit)
