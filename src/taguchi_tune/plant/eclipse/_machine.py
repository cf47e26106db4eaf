"""Simulate the assembled Eclipse: eight coupled servo axes along a tool path in one kernel call.

Each request is one lane of :func:`taguchi_tune.plant._lanes.run_lanes` holding the eight axes
M1..M8 (docs/eclipse-model.md). Connected (the paper's Design of Experiment II), the lane
carries the platform's reflected inertia, gravity, inertia coupling and internal-force
stiffness (:mod:`._model`); disconnected (fixed rod off, Design of Experiment I), each axis
moves its own load only. One tripped axis trips its lane, as a real controller stops the
machine. The index y is the paper's (eq. 1) per axis; the contour error is the distance of the
actual tool tip (forward kinematics of the actual joint positions) from the commanded path.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune._memo import Memo
from taguchi_tune.control import Gains, index_y
from taguchi_tune.errors import InputError
from taguchi_tune.paper import TABLE1_GAINS
from taguchi_tune.plant._catalogue import pack_axis
from taguchi_tune.plant._lanes import LaneTraces, max_threads, run_lanes
from taguchi_tune.plant._simulate import TRIPPED_Y_FLOOR
from taguchi_tune.plant.eclipse._contour import contour_error_mm
from taguchi_tune.plant.eclipse._geometry import ACTUATED_AXES, AXIS_GROUPS
from taguchi_tune.plant.eclipse._model import MachineLoads, MachineModel, path_loads
from taguchi_tune.plant.eclipse._path import JointPath

__all__ = ["MachineRequest", "MachineResult", "simulate_machine", "table1_gains"]

_N_SUB = 8
_LOG_EVERY = 50  # the paper's 50 ms logging at the 1 ms sample time


def table1_gains() -> dict[str, Gains]:
    """Each axis's group gains from the paper's Table 1 (the vendor's initial tuning)."""
    out = {}
    for axis in ACTUATED_AXES:
        kp, ki, kl, kf = TABLE1_GAINS[AXIS_GROUPS[axis]]
        out[axis] = Gains(kp=kp, ki=ki, kl=kl, kf=kf)
    return out


@dataclass(frozen=True)
class MachineRequest:
    """One machine run: gains of the eight axes on the machining path at one feedrate.

    Parameters
    ----------
    gains
        ``{"M1": Gains, ..., "M8": Gains}``; all eight are required.
    feedrate_m_per_min
        Tangential feedrate of the spindle nose (the paper: 0.6, 1.2, 2.4).
    connected
        Fixed rod connected (axes coupled through the platform) or not (each axis alone).
    seed
        Seed of this run's noise (encoder, drive); the machine's unit variation is fixed by
        :attr:`MachineModel.unit_seed`.
    path
        A custom joint path (e.g. :func:`~taguchi_tune.plant.eclipse.path_from_csv`); default
        the representative machining path at ``feedrate_m_per_min``.
    """

    gains: Mapping[str, Gains]
    feedrate_m_per_min: float
    connected: bool = True
    seed: int = 0
    path: JointPath | None = None

    def __post_init__(self) -> None:
        missing = [a for a in ACTUATED_AXES if a not in self.gains]
        unknown = [a for a in self.gains if a not in ACTUATED_AXES]
        if missing or unknown:
            raise InputError(
                f"machine gains need exactly the axes {', '.join(ACTUATED_AXES)}"
                + (f"; missing {', '.join(missing)}" if missing else "")
                + (f"; unknown {', '.join(map(str, unknown))}" if unknown else "")
            )
        if not self.feedrate_m_per_min > 0:
            raise InputError(f"feedrate must be positive (got {self.feedrate_m_per_min} m/min)")


@dataclass(frozen=True)
class MachineResult:
    """The outcome of one machine run.

    Attributes
    ----------
    request
        The request that produced it.
    status
        Per axis ``"ok"`` or ``"tripped"`` (one trip stops all eight axes).
    trip_reason, trip_axis
        Why and by which axis the machine tripped (``None`` when ok).
    y
        Per axis, the paper's index y over the logged data; a tripped run reports at least
        :data:`taguchi_tune.plant.TRIPPED_Y_FLOOR` for every axis.
    max_following_error, rms_following_error
        Per axis, over every control sample run (counts).
    time_s
        Logging times (every 50 ms) ``(n,)``.
    command_counts, actual_counts
        ``(8, n)`` commanded and measured (encoder) positions at the logging times.
    contour_error_mm
        ``(n,)`` distance of the actual tool tip from the commanded path.
    trace
        ``(8, m, 4)`` full-rate trace (counts, DAC word, motor speed counts/s, torque N·m) when
        requested, else empty.
    """

    request: MachineRequest
    status: dict[str, str]
    trip_reason: str | None
    trip_axis: str | None
    y: dict[str, float]
    max_following_error: dict[str, float]
    rms_following_error: dict[str, float]
    time_s: NDArray[np.float64]
    command_counts: NDArray[np.float64]
    actual_counts: NDArray[np.float64]
    contour_error_mm: NDArray[np.float64]
    trace: NDArray[np.float64]

    @property
    def ok(self) -> bool:
        """Whether the run finished without a trip."""
        return self.trip_reason is None

    @property
    def max_contour_error_mm(self) -> float:
        """Largest tool-tip contour error along the path."""
        return float(np.max(self.contour_error_mm)) if self.contour_error_mm.size else 0.0

    @property
    def rms_contour_error_mm(self) -> float:
        """RMS tool-tip contour error along the path."""
        e = self.contour_error_mm
        return float(np.sqrt(np.mean(e * e))) if e.size else 0.0

    def summary(self) -> list[dict[str, Any]]:
        """One row per axis in the ``simulate --json`` layout (docs/eclipse-model.md)."""
        return [
            {
                "axis": axis,
                "feedrate": self.request.feedrate_m_per_min,
                "connected": self.request.connected,
                "status": self.status[axis],
                "y": self.y[axis],
                "max_following_error": self.max_following_error[axis],
                "rms_following_error": self.rms_following_error[axis],
            }
            for axis in ACTUATED_AXES
        ]

    def to_pandas(self) -> Any:
        """The logged traces as a DataFrame: time, per-axis command/actual/error, contour."""
        import pandas as pd

        data: dict[str, NDArray[np.float64]] = {"time_s": self.time_s}
        for i, axis in enumerate(ACTUATED_AXES):
            data[f"{axis}_command"] = self.command_counts[i]
            data[f"{axis}_actual"] = self.actual_counts[i]
            data[f"{axis}_error"] = self.command_counts[i] - self.actual_counts[i]
        data["contour_error_mm"] = self.contour_error_mm
        frame = pd.DataFrame(data)
        frame.attrs["feedrate_m_per_min"] = self.request.feedrate_m_per_min
        return frame


def _lane_inputs(
    request: MachineRequest, model: MachineModel
) -> tuple[JointPath, MachineLoads | None]:
    if request.path is not None:
        path = request.path
        return path, (path_loads(path, model) if request.connected else None)
    path = model.path(request.feedrate_m_per_min)
    return path, (model.loads(request.feedrate_m_per_min) if request.connected else None)


def _contours(
    n_log_max: int, raw: LaneTraces, steps: NDArray[np.int64], paths: Sequence[JointPath],
    model: MachineModel, threads: int = 1,
) -> list[NDArray[np.float64]]:
    """Each lane's logged contour error; lanes on the same path share batched FK calls.

    The points are split into ``threads`` chunks evaluated in parallel (numpy's array
    operations and the compiled distance search release the GIL); every point's error is
    computed on its own, so the result is the same for any number of threads.
    """
    counts_per_unit = model.geometry.counts_per_unit()
    n_lanes = len(paths)
    idx: list[NDArray[np.int64]] = []
    for lane in range(n_lanes):
        tripped = int(raw.status[lane]) != 0
        last = int(raw.trip_step[lane]) if tripped else int(steps[lane]) - 1
        idx.append(np.arange(min(last // _LOG_EVERY + 1, n_log_max)) * _LOG_EVERY)
    out: list[NDArray[np.float64]] = [np.zeros(0)] * n_lanes
    groups: dict[int, list[int]] = {}
    for lane, path in enumerate(paths):
        groups.setdefault(id(path), []).append(lane)
    jobs = []
    for lanes in groups.values():
        joints = np.concatenate([raw.log_load[lane, :, : idx[lane].size].T for lane in lanes])
        samples = np.concatenate([idx[lane] for lane in lanes])
        jobs.append((lanes, joints / counts_per_unit, samples))
    chunks = [(g, part) for g, (_, joints, _) in enumerate(jobs)
              for part in np.array_split(np.arange(joints.shape[0]), max(threads, 1))
              if part.size]

    def evaluate(chunk: tuple[int, NDArray[np.int64]]) -> NDArray[np.float64]:
        g, part = chunk
        lanes, joints, samples = jobs[g]
        return contour_error_mm(paths[lanes[0]], samples[part], joints[part], model.geometry)

    if threads > 1 and len(chunks) > 1:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            errors = list(pool.map(evaluate, chunks))
    else:
        errors = [evaluate(chunk) for chunk in chunks]
    for g, (lanes, _, _) in enumerate(jobs):
        error = np.concatenate([e for (h, _), e in zip(chunks, errors, strict=True) if h == g])
        bounds = np.cumsum([0] + [idx[lane].size for lane in lanes])
        for j, lane in enumerate(lanes):
            out[lane] = error[bounds[j] : bounds[j + 1]]
    return out


def _index_y_axes(
    actual: NDArray[np.float64], command: NDArray[np.float64],
    scales: Sequence[tuple[float, float]],
) -> list[float]:
    """Per axis (rows of ``(8, n)`` logs), :func:`taguchi_tune.control.index_y` at once.

    The same operations row by row (each row's sums are numpy's pairwise sums along a
    contiguous row, as for the 1-D array there), so every value is index_y's, bit for bit
    (tests/plant/eclipse/test_machine.py); one call instead of eight per run.
    """
    # C order, so that each row's sum runs along the row (pairwise), not across the rows
    actual = np.ascontiguousarray(actual)
    command = np.ascontiguousarray(command)
    a = actual - actual[:, :1]
    c = command - command[:, :1]
    va = np.diff(a, axis=1, prepend=a[:, :1])
    vc = np.diff(c, axis=1, prepend=c[:, :1])
    position = np.sum(np.abs(a - c), axis=1)
    speed = np.sum(np.abs(va - vc), axis=1)
    n = a.shape[1]
    return [float((position[i] / distance + speed[i] / abs(peak)) / n)
            for i, (distance, peak) in enumerate(scales)]


#: Per path object, its index scales: a campaign's machine stages run the model's few cached
#: paths (one per feedrate) again and again. Keyed by identity (a weak reference checks that
#: the object is still the one), as paths are frozen once built.
_SCALES: dict[int, tuple[weakref.ref[JointPath], list[tuple[float, float]]]] = {}


def _path_scales(path: JointPath) -> list[tuple[float, float]]:
    hit = _SCALES.get(id(path))
    if hit is not None and hit[0]() is path:
        return hit[1]
    value = _index_scales(path.counts)
    if len(_SCALES) >= 64:
        _SCALES.clear()
    _SCALES[id(path)] = (weakref.ref(path), value)
    return value


def _index_scales(counts: NDArray[np.float64]) -> list[tuple[float, float]]:
    """Per axis, the index y's L and |θ̇max| of a commanded path (counts, one column per axis).

    Both depend on the path only, so the lanes on one path compute them once.
    """
    out = []
    for i in range(counts.shape[1]):
        distance = float(np.sum(np.abs(np.diff(counts[:, i]))))
        logged = counts[:: _LOG_EVERY, i]
        peak = float(np.max(np.abs(np.diff(logged)))) if logged.size > 1 else 0.0
        out.append((max(distance, 1.0), max(peak, 1.0)))
    return out


#: The kernel's path inputs of recent table lists (a list of (path, connection) pairs per
#: model): a sequential strategy's trials and a study's re-evaluations run the same three
#: feedrates' paths call after call, so their inputs (a few MB) are built once, not per call.
#: Keyed by identity (weak references check that the paths are still the ones), as paths are
#: frozen once built; the kernel only reads these arrays. At most 8 lists and 64 MB (a long
#: custom path's inputs are built per call, as before, rather than held).
_Tables = tuple[NDArray[np.float64], ...]
_TABLES: Memo[tuple[list[weakref.ref[JointPath]], _Tables]] = Memo(
    8, max_bytes=64 << 20, size=lambda hit: sum(a.nbytes for a in hit[1]))


def _path_tables(
    model: MachineModel,
    entries: tuple[tuple[tuple[JointPath, MachineLoads | None], bool], ...],
) -> _Tables:
    """Commands, inertia scale, external torque, coupling stiffness and damping of the tables
    ``entries`` (one ``((path, loads), connected)`` each, in table order), for
    :func:`~taguchi_tune.plant._lanes.run_lanes`; the same arrays for the same tables."""
    key = (model, *((id(path), connected) for (path, _), connected in entries))
    hit = _TABLES.get(key)
    if hit is not None and all(ref() is path for ref, ((path, _), _) in zip(
            hit[0], entries, strict=True)):
        return hit[1]
    n_tab, n_axes = len(entries), len(ACTUATED_AXES)
    n_max = max(path.counts.shape[0] for (path, _), _ in entries)
    n_seg = (n_max - 1) // model.segment_steps + 1
    axes = model.axis_models()
    own_gravity = np.array([a.gravity_torque for a in axes])
    j_load = np.array([a.j_load for a in axes])
    commands = np.empty((n_tab, n_axes, n_max))
    inertia = np.ones((n_tab, n_axes, n_seg))
    torque = np.repeat(own_gravity[None, :, None], n_tab, 0).repeat(n_seg, 2)
    stiff = np.zeros((n_tab, n_seg, n_axes, n_axes))
    damp = np.zeros((n_tab, n_seg, n_axes, n_axes))
    for t, ((path, loads), _) in enumerate(entries):
        n = path.counts.shape[0]
        commands[t, :, :n] = path.counts.T
        commands[t, :, n:] = path.counts[-1][:, None]
        if loads is not None:
            s = loads.torque.shape[1]
            factor = np.log1p(loads.added_inertia / j_load[:, None])
            step = np.log1p(model.inertia_step)
            inertia[t, :, :s] = np.exp(np.round(factor / step) * step)
            inertia[t, :, s:] = inertia[t, :, s - 1 : s]
            torque[t, :, :s] += loads.torque
            torque[t, :, s:] = torque[t, :, s - 1 : s]
            stiff[t, :s], stiff[t, s:] = loads.stiffness, loads.stiffness[-1]
            damp[t, :s], damp[t, s:] = loads.damping, loads.damping[-1]
    value = (commands, inertia, torque, stiff, damp)
    _TABLES.put(key, ([weakref.ref(path) for (path, _), _ in entries], value))
    return value


def simulate_machine(
    requests: Sequence[MachineRequest],
    model: MachineModel | None = None,
    trace_every: int = 0,
    threads: int | None = None,
) -> list[MachineResult]:
    """Run machine requests in one batched kernel call (one lane of eight axes per request).

    Parameters
    ----------
    requests
        The runs; e.g. one Design of Experiment II stage is 9 gain rows x 3 feedrates.
    model
        The machine (default :class:`MachineModel`); paths and loads are cached per feedrate.
    trace_every
        Keep the full-rate trace every so many samples (0: none).
    threads
        Cap on the kernel's worker threads.

    Returns
    -------
    list of MachineResult
        In the order of ``requests``.
    """
    if not requests:
        return []
    model = model or MachineModel()
    memo: dict[int, tuple[JointPath, MachineLoads | None]] = {}
    inputs = []
    for r in requests:  # custom paths: loads once per path object and connection
        key = id(r.path) * 2 + int(r.connected) if r.path is not None else None
        if key is None or key not in memo:
            lane_input = _lane_inputs(r, model)
            if key is not None:
                memo[key] = lane_input
        inputs.append(lane_input if key is None else memo[key])
    n_lanes, n_axes = len(requests), len(ACTUATED_AXES)
    seg = model.segment_steps
    axes = model.axis_models()
    # Connected, the drives run with the speed-loop tuning of the assembled machine.
    packed_by_mode = {
        connected: np.stack([pack_axis(a, _N_SUB) for a in (
            model.connected_axis_models() if connected else axes)])
        for connected in {r.connected for r in requests}
    }
    packed = np.stack([packed_by_mode[r.connected] for r in requests])

    # One table of path inputs per (path, connection): the lanes of a stage share them.
    table_of: dict[tuple[int, bool], int] = {}
    tables = np.empty(n_lanes, dtype=np.int64)
    for lane, (req, (path, _)) in enumerate(zip(requests, inputs, strict=True)):
        tables[lane] = table_of.setdefault((id(path), req.connected), len(table_of))
    first = {t: lane for lane, t in reversed(list(enumerate(tables.tolist())))}
    entries = tuple((inputs[first[t]], requests[first[t]].connected) for t in range(len(first)))
    commands, inertia, torque, stiff, damp = _path_tables(model, entries)
    steps = np.array([p.counts.shape[0] for p, _ in inputs], dtype=np.int64)
    gains = np.array([[req.gains[a].as_tuple() for a in ACTUATED_AXES] for req in requests],
                     dtype=np.float64).reshape(n_lanes, n_axes, 5)

    raw = run_lanes(
        commands, steps, packed, gains,
        inertia_scale=inertia, ext_torque=torque, coupling=stiff, coupling_damping=damp,
        segment_steps=seg, seeds=[r.seed for r in requests], ts_s=inputs[0][0].ts_s,
        n_sub=_N_SUB, log_every=_LOG_EVERY, trace_every=trace_every, threads=threads,
        tables=tables,
    )
    n_threads = max_threads() if threads is None else max(int(threads), 1)
    contours = _contours(raw.log_pos.shape[2], raw, steps, [p for p, _ in inputs], model,
                         n_threads)
    results = []
    for lane, (req, (path, _)) in enumerate(zip(requests, inputs, strict=True)):
        tripped = int(raw.status[lane]) != 0
        idx = np.arange(contours[lane].size) * _LOG_EVERY
        n_log = idx.size
        cmd = path.counts[idx].T
        act = raw.log_pos[lane, :, :n_log]
        scales = _path_scales(path)  # per path: the lanes of a stage share it
        y, fmax, frms = {}, {}, {}
        y_axes = (_index_y_axes(act, cmd, scales) if n_log else
                  [index_y(act[i], cmd[i], *scales[i]) for i in range(n_axes)])
        for i, axis in enumerate(ACTUATED_AXES):
            y[axis] = y_axes[i]
            if tripped:  # as for one axis: a run cut short never looks better than a full one
                y[axis] = max(y[axis], TRIPPED_Y_FLOOR)
            n_s = max(raw.n_samples[lane, i], 1.0)
            fmax[axis] = float(raw.max_abs_error[lane, i])
            frms[axis] = float(np.sqrt(raw.sum_sq_error[lane, i] / n_s))
        contour = contours[lane]
        reason = raw.status_name(lane) if tripped else None
        trip_axis = ACTUATED_AXES[int(raw.trip_axis[lane])] if tripped else None
        results.append(
            MachineResult(
                request=req,
                status={a: ("tripped" if tripped else "ok") for a in ACTUATED_AXES},
                trip_reason=reason,
                trip_axis=trip_axis,
                y=y,
                max_following_error=fmax,
                rms_following_error=frms,
                time_s=idx.astype(np.float64) * path.ts_s,
                command_counts=cmd,
                actual_counts=act,
                contour_error_mm=contour,
                trace=raw.trace[lane] if trace_every else np.zeros((n_axes, 0, 4)),
            )
        )
    return results
