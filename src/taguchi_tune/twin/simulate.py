"""The typed front of the twin's kernel: strokes, lanes and their results (docs/twin.md §3)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.errors import InputError
from taguchi_tune.plant._lanes import max_threads, run_on_threads
from taguchi_tune.twin._kernel import run_twin_kernel
from taguchi_tune.twin.laws import Law
from taguchi_tune.twin.model import TwinModel

__all__ = ["LANES_PER_THREAD", "Stroke", "LaneResults", "run_lanes"]

#: Fewest lanes a thread of :func:`run_lanes` gets (below it, fewer threads).
LANES_PER_THREAD = 32

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Stroke:
    """One commanded move, as a backend commands it at a noise level (a logged command table).

    Attributes
    ----------
    noise
        The noise level (e.g. ``{"feedrate": 4000.0}``).
    command
        Command per control period, in the backend's position unit.
    fb0
        The feedback at rest before the move.
    ts_s
        Control period, s.
    log_every
        Periods per point of the paper's 50 ms log (index y).
    """

    noise: Mapping[str, float]
    command: Array
    fb0: float
    ts_s: float
    log_every: int

    @property
    def distance(self) -> float:
        """L of the index y: the total commanded travel."""
        return float(np.sum(np.abs(np.diff(self.command))))

    @property
    def peak_per_log(self) -> float:
        """|θ̇max| of the index y: the commanded peak speed per log period."""
        return float(np.max(np.abs(np.diff(self.command)))) * self.log_every


@dataclass(frozen=True)
class LaneResults:
    """Per lane: max |e|, RMS e, y, tripped, periods run; ``feedback``/``output`` when traced."""

    max_following_error: Array
    rms_following_error: Array
    y: Array
    tripped: NDArray[np.bool_]
    n_run: NDArray[np.int64]
    feedback: Array | None
    output: Array | None


def _per_stroke(what: str, tables: Sequence[Array | None] | None, n_strokes: int,
                n_max: int) -> Array:
    """A ``[strokes, periods]`` table of per-period inputs (zero where ``None`` or after a
    table's end; ``[strokes, 0]`` for none)."""
    if tables is None:
        return np.zeros((n_strokes, 0))
    if len(tables) != n_strokes:
        raise InputError(f"one {what} (or None) per stroke")
    width = max((np.size(r) for r in tables if r is not None), default=0)
    out = np.zeros((n_strokes, min(width, n_max)))
    for i, r in enumerate(tables):
        if r is not None:
            r = np.asarray(r, dtype=np.float64).reshape(-1)[:out.shape[1]]
            if not np.all(np.isfinite(r)):
                raise InputError(f"the {what} of stroke {i} is not finite")
            out[i, :r.size] = r
    return out


def run_lanes(law: Law, lane_params: Sequence[Mapping[str, float]],
              models: TwinModel | Sequence[TwinModel], strokes: Sequence[Stroke],
              lane_strokes: Sequence[int], *, align: int, fe_limit: float = 0.0,
              n_sub: int = 4, traces: bool = False,
              integ0: Sequence[float] | None = None,
              residual: Sequence[Array | None] | None = None,
              disturbance: Sequence[Array | None] | None = None,
              threads: int | None = None) -> LaneResults:
    """Simulate lanes of (law parameters, model, stroke) in one compiled call.

    Parameters
    ----------
    law
        The law with its fixed parameters; ``lane_params[i]`` replaces some per lane (gains).
    models
        One model for every lane, or one per lane.
    strokes, lane_strokes
        The command tables, and which one each lane runs.
    align
        0: the logged feedback of period k is the one the law read; 1: the one after it.
    fe_limit
        Following error that trips a lane (0: none).
    n_sub
        Model sub-steps per period.
    traces
        Return every lane's feedback (as logged) and law output per period.
    integ0
        Per lane, the law's integrator state before the run (default 0: empty).
    residual
        Per stroke, a following error added to the model's every period (``None``: none;
        shorter than the stroke: none after its end): the machine's error the family does not
        model (:meth:`taguchi_tune.twin.twin.Twin.with_residual`).
    disturbance
        Per stroke, an input disturbance per period, in the ripple's units (a speed in the
        velocity mode, an acceleration in the others; :mod:`taguchi_tune.twin.model`).
    threads
        Worker threads (default: numba's thread count, ``NUMBA_NUM_THREADS``, as the
        simulator's kernel); the lanes are dealt longest first to the least loaded thread.
        Every lane's result is the same for any number of threads.
    """
    n = len(lane_params)
    if n == 0 or len(lane_strokes) != n:
        raise InputError("run_lanes needs one stroke index per lane, at least one lane")
    if not strokes:
        raise InputError("run_lanes needs at least one stroke")
    ts = strokes[0].ts_s
    log_every = strokes[0].log_every
    if any(s.ts_s != ts or s.log_every != log_every for s in strokes):
        raise InputError("all strokes of one call must share the control period")
    base = law.full()
    names = list(base)
    law_par = np.zeros((n, law.pack().size))
    law_par[:] = law.pack()
    for i, params in enumerate(lane_params):
        for key, value in params.items():
            if key not in base:
                raise InputError(f"law {law.name}: unknown parameter {key!r}")
            law_par[i, names.index(key)] = float(value)
    if not np.all(np.isfinite(law_par)):
        raise InputError("a gain is not a finite number")
    model_list = [models] * n if isinstance(models, TwinModel) else list(models)
    if len(model_list) != n:
        raise InputError("one model per lane, or one for all")
    model_par = np.stack([m.pack() for m in model_list])
    n_max = max(s.command.size for s in strokes)
    cmd = np.empty((len(strokes), n_max))
    for i, s in enumerate(strokes):
        cmd[i, : s.command.size] = s.command
        cmd[i, s.command.size:] = s.command[-1]
    tab = np.asarray(lane_strokes, dtype=np.int64)
    if np.any(tab < 0) or np.any(tab >= len(strokes)):
        raise InputError("a lane names a stroke that does not exist")
    steps = np.array([s.command.size for s in strokes], dtype=np.int64)
    fb0 = np.array([s.fb0 for s in strokes])
    dist = np.array([max(s.distance, 1e-300) for s in strokes])
    vmax = np.array([max(s.peak_per_log, 1e-300) for s in strokes])
    i0 = np.zeros(n) if integ0 is None else np.asarray(integ0, dtype=np.float64).reshape(-1)
    if i0.shape != (n,) or not np.all(np.isfinite(i0)):
        raise InputError(f"integ0 must be {n} finite values")
    res_tab = _per_stroke("residual", residual, len(strokes), n_max)
    dis_tab = _per_stroke("disturbance", disturbance, len(strokes), n_max)
    stats = np.zeros((n, 5))
    trace = np.zeros((n, n_max if traces else 0, 2))
    args = (law.code, law_par, model_par, tab, cmd, steps, fb0, dist, vmax, i0,
            float(fe_limit), float(ts), int(n_sub), int(log_every), int(align),
            res_tab, dis_tab, stats, trace)
    n_threads = max(1, min(max_threads() if threads is None else int(threads), n))
    # A thread pool per call costs more than it saves below a few dozen lanes a thread (the
    # fit's calls: a dozen moves each, hundreds of calls); the sweeps have thousands.
    run_on_threads(run_twin_kernel, steps[tab], min(n_threads, max(1, n // LANES_PER_THREAD)),
                   *args)
    n_run = stats[:, 2].astype(np.int64)
    return LaneResults(
        max_following_error=stats[:, 0].copy(),
        rms_following_error=np.sqrt(stats[:, 1] / np.maximum(n_run, 1)),
        y=stats[:, 3].copy(), tripped=stats[:, 4] > 0.5, n_run=n_run,
        feedback=trace[:, :, 0].copy() if traces else None,
        output=trace[:, :, 1].copy() if traces else None)
