"""``run_lanes``: the typed, validated front of the compiled kernel, for one axis or a machine.

This is the call the Eclipse machine (``plant/eclipse/``) and :func:`taguchi_tune.plant.simulate`
share. Shapes use ``L`` lanes, ``A`` axes per lane, ``N`` control samples (lanes padded to the
longest; ``n_steps`` says how many each lane runs) and ``S`` segments of ``segment_steps``
samples for the slowly time-varying inputs. See :mod:`taguchi_tune.plant._kernel` for the model
and the timeline of one sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from taguchi_tune._memo import Memo
from taguchi_tune.errors import InputError
from taguchi_tune.plant import _layout as P
from taguchi_tune.plant._kernel import BLOCK_COLUMNS, MAX_AXES, STATUS_NAMES, run_kernel
from taguchi_tune.plant._numerics import discretize_segments

__all__ = ["LaneTraces", "deal_lanes", "max_threads", "run_lanes", "run_on_threads"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LaneTraces:
    """Raw kernel output of one :func:`run_lanes` call.

    Attributes
    ----------
    log_pos, log_load
        ``[L, A, n_log]`` encoder position and load position (counts) every ``log_every``
        samples, from sample 0; entries past a lane's last sample are NaN.
    trace
        ``[L, A, n_trace, 4]`` every ``trace_every`` samples: encoder counts, DAC word, motor
        speed (counts/s), motor torque (N·m); ``n_trace = 0`` when ``trace_every = 0``.
    max_abs_error, sum_sq_error, n_samples
        ``[L, A]`` following-error accumulators at every sample (counts).
    status, trip_step, trip_axis
        ``[L]``: status code (0 ok; see :data:`STATUS_NAMES`), last sample run of a tripped
        lane and the axis that tripped it (-1 when ok).
    """

    log_pos: Array
    log_load: Array
    trace: Array
    max_abs_error: Array
    sum_sq_error: Array
    n_samples: Array
    status: NDArray[np.int64]
    trip_step: NDArray[np.int64]
    trip_axis: NDArray[np.int64]
    log_every: int
    trace_every: int

    def status_name(self, lane: int) -> str:
        """``"ok"`` or the trip reason of ``lane`` (``"following_error"``, ``"overspeed"`` ...)."""
        return STATUS_NAMES[int(self.status[lane])]


def max_threads() -> int:
    """The threads a batched kernel call uses by default: numba's thread count
    (``NUMBA_NUM_THREADS``; the simulator's and the twin's kernels)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def _as(name: str, value: ArrayLike, shape: tuple[int, ...]) -> Array:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} holds a non-finite value")
    return arr


def _shared_plants(
    tab: NDArray[np.int64], par: Array, isc: Array, ck: Array, cc: Array, dt: float
) -> tuple[NDArray[np.uint8], NDArray[np.int64], Array, Array]:
    """Per-path precomputations of the kernel: which segments are coupled, and the plant
    matrices of every segment for each path whose lanes all have the same axis parameters
    (e.g. the 27 runs of a machine stage on one feedrate's path: one ``expm`` per inertia
    change and path instead of per lane). A path of one lane too: its matrices are kept
    (:func:`_segment_plants`), so a sequential strategy's one-run calls on the same path
    discretise once. Other lanes discretise in the kernel (``-1``), with the same bits."""
    coupled = (np.any(ck != 0.0, axis=(2, 3)) | np.any(cc != 0.0, axis=(2, 3))).astype(np.uint8)
    plant = np.full(tab.size, -1, dtype=np.int64)
    shared: list[tuple[int, int]] = []
    for t in np.unique(tab):
        lanes = np.flatnonzero(tab == t)
        if isc.shape[2] > 1 and np.all(par[lanes] == par[lanes[0]]):
            plant[lanes] = len(shared)
            shared.append((int(t), int(lanes[0])))
    n_axes, n_seg = isc.shape[1], isc.shape[2]
    seg_phi = np.zeros((max(len(shared), 1), n_axes, n_seg if shared else 1, 5, 5))
    seg_gam = np.zeros((max(len(shared), 1), n_axes, n_seg if shared else 1, 5, 3))
    for i, (t, lane) in enumerate(shared):
        seg_phi[i], seg_gam[i] = _segment_plants(par[lane], isc[t], dt)
    return coupled, plant, seg_phi, seg_gam


#: Plant matrices of recent (axis parameters, inertia schedule, dt): a campaign's machine
#: stages run the same few paths (one per feedrate) with the same drives, so every stage after
#: the first finds them here (~0.03 s a stage). A handful of entries of a few MB each.
_SEGMENT_PLANTS: Memo[tuple[Array, Array]] = Memo(8)  # run_lanes may run on several threads


def _segment_plants(par: Array, isc: Array, dt: float) -> tuple[Array, Array]:
    """:func:`discretize_segments` of one path's axes, reused when the same inputs recur
    (the key is their exact bytes, so a reused result is the one the call would give)."""
    key = b"".join((np.float64(dt).tobytes(), np.int64(isc.shape[1]).tobytes(),
                    np.ascontiguousarray(par).tobytes(), np.ascontiguousarray(isc).tobytes()))
    hit = _SEGMENT_PLANTS.get(key)
    if hit is not None:
        return hit
    n_axes, n_seg = isc.shape
    phi = np.zeros((n_axes, n_seg, 5, 5))
    gam = np.zeros((n_axes, n_seg, 5, 3))
    discretize_segments(par, isc, dt, phi, gam)
    phi.setflags(write=False)  # shared by later calls: read only
    gam.setflags(write=False)
    _SEGMENT_PLANTS.put(key, (phi, gam))
    return phi, gam


def deal_lanes(order: NDArray[np.int64], steps: NDArray[np.int64], n_threads: int
          ) -> list[NDArray[np.int64]]:
    """Deal the lanes, longest first, each to the thread with the fewest samples so far (the
    threads then get nearly equal work, also for a few lanes of three lengths, as a machine
    stage has); each thread's list stays longest first."""
    total = [0] * n_threads
    parts: list[list[int]] = [[] for _ in range(n_threads)]
    for lane in order.tolist():
        i = total.index(min(total))
        parts[i].append(lane)
        total[i] += int(steps[lane])
    return [np.array(p, dtype=np.int64) for p in parts if p]


def run_on_threads(kernel: Callable[..., None], steps: NDArray[np.int64], n_threads: int,
                   *args: Any) -> None:
    """Run ``kernel(lanes, *args)`` over every lane on ``n_threads`` threads.

    The lanes (``steps``: the samples of each) are dealt longest first to the least loaded
    thread (:func:`deal_lanes`); each thread's call gets its own lane indices and writes only
    their rows of the outputs in ``args`` (a ``nogil`` kernel: the threads run at once).
    """
    order = np.argsort(-steps, kind="stable").astype(np.int64)
    if n_threads <= 1:
        kernel(order, *args)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=n_threads) as pool:
        jobs = [pool.submit(kernel, part, *args)
                for part in deal_lanes(order, steps, n_threads)]
        for job in jobs:
            job.result()


#: Largest ``K[a, a] ts^2 / J_load`` the per-sample coupling takes: (omega ts)^2 of the load
#: on the coupling spring. Held once per sample, the coupling stays stable up to omega ts ~ 1
#: (measured on the Eclipse: 0.83 runs, 1.17 diverges); 0.8 leaves a margin.
MAX_COUPLING_RATE = 0.8


def _check_coupling_rate(
    tab: NDArray[np.int64], par: Array, isc: Array, ck: Array, ts: float
) -> None:
    """Refuse a coupling too stiff for its once-per-sample evaluation (an InputError)."""
    diag = np.einsum("tsaa->tsa", ck)
    if not np.any(diag):
        return
    for t in np.unique(tab):
        j_load = par[tab == t][:, :, P.J_LOAD].min(axis=0)  # [A]
        rate = diag[t] * ts * ts / (j_load[None, :] * isc[t].T)
        worst = float(np.max(rate))
        if worst > MAX_COUPLING_RATE:
            raise InputError(
                f"coupling too stiff for the once-per-sample evaluation: K ts^2 / J_load = "
                f"{worst:.2f} > {MAX_COUPLING_RATE} (omega ts = {np.sqrt(worst):.2f}); use a "
                "softer coupling or a shorter sample time")


def run_lanes(
    commands: ArrayLike,
    n_steps: ArrayLike,
    params: ArrayLike,
    gains: ArrayLike,
    *,
    inertia_scale: ArrayLike | None = None,
    ext_torque: ArrayLike | None = None,
    coupling: ArrayLike | None = None,
    coupling_damping: ArrayLike | None = None,
    segment_steps: int = 10,
    seeds: ArrayLike | None = None,
    ts_s: float = 1e-3,
    n_sub: int = 8,
    log_every: int = 50,
    trace_every: int = 0,
    threads: int | None = None,
    tables: ArrayLike | None = None,
) -> LaneTraces:
    """Simulate lanes of axes in one compiled, parallel kernel call.

    Parameters
    ----------
    commands
        ``[L, A, N]`` command position per control sample, encoder counts (absolute).
    n_steps
        ``[L]`` samples each lane runs (``1 <= n_steps <= N``).
    params
        ``[L, A, N_PARAMS]`` packed axis parameters (:mod:`taguchi_tune.plant._layout`;
        build them with :func:`taguchi_tune.plant.pack_axis`).
    gains
        ``[L, A, 5]`` position-loop gains KP, KI, KL, KF, KD (docs/plant-model.md §1).
    inertia_scale
        ``[L, A, S]`` load-inertia multiplier per segment (default 1).
    ext_torque
        ``[L, A, S]`` external torque on the load (gravity), N·m motor-referred, positive in
        the axis's + direction (default 0).
    coupling, coupling_damping
        ``[L, S, A, A]`` symmetric coupling stiffness (N·m/rad) and damping (N·m·s/rad) acting
        on the load-side deviations from the commands (default 0: independent axes),
        evaluated once per control sample; ``K[a, a] ts^2 / J_load`` above
        :data:`MAX_COUPLING_RATE` is refused (InputError: the held coupling would diverge).
    segment_steps
        Control samples per segment; samples past the last segment use the last one.
    seeds
        ``[L]`` integer seeds of the per-lane noise generators (default 0).
    ts_s, n_sub
        Control period (s) and plant sub-steps per period (the drive's speed loop runs at
        ``n_sub / ts_s``).
    log_every, trace_every
        Decimation of the position log (50 for the paper's 50 ms at 1 ms) and of the full
        trace (1: every sample; 0: none).
    tables
        ``[L]`` integers: lane ``l`` takes its path inputs (``commands``, ``inertia_scale``,
        ``ext_torque``, ``coupling``, ``coupling_damping``) from entry ``tables[l]`` of their
        first axis, so that lanes on one path (e.g. 27 gain rows on the machining path) share
        one copy; those inputs then have ``T = max(tables) + 1`` entries instead of ``L``.
        Default: lane ``l`` uses entry ``l``.
    threads
        Worker threads for this call (default: numba's thread count, ``NUMBA_NUM_THREADS``,
        i.e. the cores); results are identical for any value.

    Returns
    -------
    LaneTraces
    """
    cmd = np.ascontiguousarray(commands, dtype=np.float64)
    if cmd.ndim != 3 or min(cmd.shape) < 1:
        raise InputError(f"commands must be [lanes, axes, steps], got shape {cmd.shape}")
    n_tab, n_axes, n_max = cmd.shape
    if tables is None:
        tab = np.arange(n_tab, dtype=np.int64)
    else:
        tab = np.ascontiguousarray(tables, dtype=np.int64).reshape(-1)
        if tab.size < 1 or np.any(tab < 0) or np.any(tab >= n_tab):
            raise InputError(f"tables must index the {n_tab} entries of commands")
    n_lanes = tab.size
    if n_axes > MAX_AXES:
        raise InputError(f"a lane has at most {MAX_AXES} axes, commands have {n_axes}")
    if not np.all(np.isfinite(cmd)):
        raise InputError("commands hold a non-finite value")
    steps = np.ascontiguousarray(n_steps, dtype=np.int64).reshape(-1)
    if steps.shape != (n_lanes,) or np.any(steps < 1) or np.any(steps > n_max):
        raise InputError(f"n_steps must be {n_lanes} values in 1..{n_max}")
    if not (ts_s > 0.0 and np.isfinite(ts_s)):
        raise InputError(f"ts_s must be a positive time, got {ts_s}")
    if int(n_sub) < 1 or int(segment_steps) < 1 or int(log_every) < 1 or int(trace_every) < 0:
        raise InputError("n_sub, segment_steps and log_every must be >= 1, trace_every >= 0")
    par = _as("params", params, (n_lanes, n_axes, P.N_PARAMS))
    for idx, label in ((P.J_MOTOR, "j_motor"), (P.J_LOAD, "j_load"), (P.K_SHAFT, "k_shaft"),
                       (P.TORQUE_PEAK, "torque_peak"), (P.TORQUE_RATED, "torque_rated"),
                       (P.W_FULL, "w_full"), (P.COUNTS_PER_REV, "counts_per_rev"),
                       (P.DAC_MAX, "dac_max"), (P.FRIC_PERIOD, "fric_period")):
        if np.any(par[..., idx] <= 0.0):
            raise InputError(f"parameter {label} must be positive")
    if np.any(par[..., P.DELAY_SUB] < 0) or np.any(par[..., P.DELAY_SUB] > n_sub):
        raise InputError(f"delay_sub must be within 0..n_sub ({n_sub})")
    gn = _as("gains", gains, (n_lanes, n_axes, 5))
    if np.any(gn[..., 2] < 0.0):
        raise InputError("KL (the integrator-sum limit) must be >= 0")
    # The segment count comes from the first segment-wise input given ([L, A, S] or
    # [L, S, A, A]); every other one must agree with it.
    n_seg = 1
    for value, axis in ((inertia_scale, 2), (ext_torque, 2), (coupling, 1),
                        (coupling_damping, 1)):
        if value is not None:
            shape = np.shape(value)
            if len(shape) <= axis:
                raise InputError(f"a segment-wise input has shape {shape}: too few dimensions")
            n_seg = int(shape[axis])
            break
    isc = _as("inertia_scale", np.ones((n_tab, n_axes, n_seg)) if inertia_scale is None
              else inertia_scale, (n_tab, n_axes, n_seg))
    if np.any(isc <= 0.0):
        raise InputError("inertia_scale must be positive")
    ext = _as("ext_torque", np.zeros((n_tab, n_axes, n_seg)) if ext_torque is None
              else ext_torque, (n_tab, n_axes, n_seg))
    cshape = (n_tab, n_seg, n_axes, n_axes)
    ck = _as("coupling", np.zeros(cshape) if coupling is None else coupling, cshape)
    cc = _as("coupling_damping", np.zeros(cshape) if coupling_damping is None
             else coupling_damping, cshape)
    for name, mat in (("coupling", ck), ("coupling_damping", cc)):
        # One pass of max |M - M^T| (np.allclose builds several temporaries: ~0.1 s a stage).
        if mat.size and float(np.max(np.abs(mat - np.swapaxes(mat, 2, 3)))) > 1e-9 * max(
                1.0, float(np.max(np.abs(mat)))):
            raise InputError(f"{name} matrices must be symmetric")
    _check_coupling_rate(tab, par, isc, ck, float(ts_s))
    sd = np.zeros(n_lanes, dtype=np.int64) if seeds is None else np.ascontiguousarray(
        seeds, dtype=np.int64).reshape(-1)
    if sd.shape != (n_lanes,):
        raise InputError(f"seeds must be {n_lanes} integers")

    n_log = (n_max - 1) // log_every + 1
    n_trace = (n_max - 1) // trace_every + 1 if trace_every > 0 else 0
    log_pos = np.full((n_lanes, n_axes, n_log), np.nan)
    log_load = np.full((n_lanes, n_axes, n_log), np.nan)
    trace = np.full((n_lanes, n_axes, max(n_trace, 1), 4), np.nan)
    stats = np.zeros((n_lanes, n_axes, 3))
    status = np.zeros(n_lanes, dtype=np.int64)
    trip_step = np.zeros(n_lanes, dtype=np.int64)
    trip_axis = np.zeros(n_lanes, dtype=np.int64)

    coupled, plant, seg_phi, seg_gam = _shared_plants(tab, par, isc, ck, cc, ts_s / n_sub)
    n_threads = max(1, min(max_threads() if threads is None else int(threads), n_lanes))
    args = (tab, cmd, steps, par, gn, isc, ext, ck, cc, coupled, plant, seg_phi, seg_gam,
            int(segment_steps), sd, float(ts_s),
            int(n_sub), int(log_every), int(trace_every), log_pos, log_load, trace, stats,
            status, trip_step, trip_axis, BLOCK_COLUMNS)
    run_on_threads(run_kernel, steps, n_threads, *args)
    return LaneTraces(
        log_pos=log_pos, log_load=log_load, trace=trace[:, :, :n_trace],
        max_abs_error=stats[..., 0], sum_sq_error=stats[..., 1], n_samples=stats[..., 2],
        status=status, trip_step=trip_step, trip_axis=trip_axis,
        log_every=int(log_every), trace_every=int(trace_every),
    )
