"""The Eclipse simulator's adapter: the simulated Eclipse (docs/design.md §3) as a backend.

The one backend that knows the machine of Lee & Kim (2000): its eight axes, its motor classes
and the noise levels the paper ran them at (Section 4, Table 2: 1350 / 4000 / 6800 pulse/50 ms
per axis; Section 5: 0.6 / 1.2 / 2.4 m/min on the machine path), which it declares as its
default noise (:data:`DEFAULT_NOISE`, used where a campaign file names none). Its kind is
``simulator``.

* ``mode="axis"`` requests (Design of Experiment I, fixed rod disconnected) run each axis alone,
  a full stroke up and down at ``noise["feedrate"]`` pulse/50 ms, with that axis's own unit
  parameters (:meth:`~taguchi_tune.plant.eclipse.MachineModel.axis_models`): M5 in the campaign
  is the same motor and drive train as M5 on the machine.
* ``mode="machine"`` requests (Design of Experiment II) run all eight axes connected on the
  representative machining path at ``noise["feedrate_m_per_min"]``.

A whole batch goes through one kernel call per mode (the simulator is batched and parallel), and
the outcomes are yielded in request order. Every run's noise is seeded from the campaign seed and
the experiment's key, so results are reproducible and independent of batching — which is what
makes a killed-and-resumed campaign end exactly like an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from taguchi_tune.backends.base import (
    ExperimentBackend,
    ExperimentOutcome,
    ExperimentRequest,
    request_move,
)
from taguchi_tune.backends.registry import BackendContext, register
from taguchi_tune.backends.traces import describe_traces
from taguchi_tune.control.identification import (
    ChirpMove,
    StepMove,
    move_command,
    move_label,
    move_peaks,
)
from taguchi_tune.control.rest import rest_metrics
from taguchi_tune.control.trajectory import from_samples
from taguchi_tune.errors import InputError, warn_extreme
from taguchi_tune.paper import FEEDRATE_M_PER_MIN, FEEDRATE_PULSE_50MS

__all__ = ["EclipseSimulatorBackend", "SimulatorBackend", "EclipseSimulatorOptions",
           "SimulatorOptions", "DEFAULT_NOISE", "experiment_seed"]

#: The noise of each request mode unless the campaign file gives its own (docs/campaigns.md,
#: "Noise"): the paper's feedrates, per axis (pulse/50 ms) and on the machine path (m/min).
DEFAULT_NOISE: dict[str, dict[str, tuple[float, ...]]] = {
    "axis": {"feedrate": FEEDRATE_PULSE_50MS},
    "machine": {"feedrate_m_per_min": FEEDRATE_M_PER_MIN},
}


def experiment_seed(campaign_seed: int, key: str) -> int:
    """A run's noise seed from the campaign seed and the experiment key (stable across runs)."""
    return (int(campaign_seed) * 1_000_003 + zlib.crc32(key.encode())) % (2**63)


def _gains(values: Mapping[str, float]) -> Any:
    from taguchi_tune.control.gains import Gains

    return Gains(kp=values["KP"], ki=values["KI"], kl=values["KL"], kf=values["KF"],
                 kd=values.get("KD", 0.0))


def _f32(values: Any) -> np.ndarray:
    return np.asarray(values, dtype=np.float32)


class EclipseSimulatorBackend(ExperimentBackend):
    """Runs experiments on the built-in Eclipse simulator (kind ``simulator``).

    Parameters
    ----------
    seed
        The campaign seed: unit-to-unit variation and every run's noise derive from it.
    unit_variation
        Whether identical motors differ unit to unit (the paper's Table 5).
    motors
        Axes outside the Eclipse (any name) simulated alone as the named motor class.
    keep_traces
        Store the 50 ms traces of every experiment (position and velocity error per axis;
        tool-tip contour error for machine runs).
    servo_traces
        Also store what a real backend logs every servo period (every axis of a machine
        run too), under
        LinuxCNC's names: ``AXIS.command``, ``AXIS.feedback`` (the encoder), ``AXIS.output``
        (the DAC word), with the metrics ``servo_periods_logged`` and ``motion_s`` (the
        traces the twin is fitted on, docs/twin.md).
    """

    name = "simulator"
    #: Seeded: the same request gives the same outcome (experiment keys seed the noise).
    deterministic = True
    #: The safety limits it enforces (a following-error trip, docs/plant-model.md).
    SAFETY = ("following_error_limit",)
    #: Identification moves of axis runs (``extra["identification"]``): the move's command
    #: (counts, from where the stroke starts) replaces the stroke.
    identification_kinds = frozenset({"step", "chirp"})

    def __init__(self, seed: int = 0, unit_variation: bool = True,
                 motors: Mapping[str, str] | None = None, keep_traces: bool = True,
                 servo_traces: bool = False) -> None:
        from taguchi_tune.plant.eclipse import ACTUATED_AXES, MachineModel

        self.seed = int(seed)
        self.keep_traces = keep_traces
        self.servo_traces = servo_traces
        variation = 0.03 if unit_variation else 0.0
        self.model = MachineModel(unit_seed=self.seed, unit_variation=variation)
        self._axes = dict(zip(ACTUATED_AXES, self.model.axis_models(), strict=True))
        self.motors = dict(motors or {})
        self._speed_checked: set[tuple[str, float]] = set()
        # Per axis, its unit's parameters that differ from the motor's catalogue model: fixed
        # with the backend, and a comparison of every field (~1 ms) per request otherwise.
        self._unit_changes: dict[str, dict[str, float]] = {}

    #: The metrics of each mode's outcomes (besides ``y``), see :meth:`responses`.
    RESPONSES = {"axis": ("max_following_error", "rms_following_error", "overshoot",
                          "settling_s", "rest_swing"),
                 "machine": ("max_following_error", "rms_following_error",
                             "max_contour_error_mm", "rms_contour_error_mm")}

    def checks_rest(self, mode: str) -> str | None:
        """Axis runs always (their stroke's 0.3 s dwells); machine runs only with the
        servo-period log (``servo_traces``, the twin's Design of Experiment II)."""
        if mode == "machine" and not self.servo_traces:
            return "the simulator's machine runs log no servo-period traces"
        return None

    def responses(self, mode: str) -> tuple[str, ...] | None:
        """The metrics an axis or machine run reports (a quality characteristic may use one)."""
        return self.RESPONSES.get(mode, ())

    def describe(self) -> dict[str, Any]:
        """The plant and its settings, for reports."""
        return {"name": self.name,
                "plant": "simulated Eclipse parallel-mechanism machine tool (8 servo axes)",
                "machine": "eclipse", "unit_seed": self.model.unit_seed,
                "unit_variation": self.model.unit_variation,
                "units": {"position": "counts", "velocity": "pulse/50 ms",
                          "feedrate": "pulse/50 ms", "feedrate_m_per_min": "m/min"},
                "details": [["plant", "built-in Eclipse simulator"],
                            ["unit seed", str(self.model.unit_seed)],
                            ["unit variation", f"{self.model.unit_variation:g}"]],
                # The 50 ms log of every run (the paper's index is taken from it); machine
                # runs add the tool path and its contour error (tool.x/y/z, tool.tilt_deg,
                # contour_error_mm, in mm and degrees).
                **describe_traces({"t": "time", "{axis}.command": "command",
                                   "{axis}.position_error": "following_error",
                                   "{axis}.velocity_error": "velocity_error",
                                   **({"{axis}.feedback": "feedback", "{axis}.output": "output"}
                                      if self.servo_traces else {})},
                                  # servo_traces: command, feedback and output every servo
                                  # period (the rest on "t", the 50 ms log)
                                  period_s=servo_period_s() if self.servo_traces else None)}

    def check(self, requests: Sequence[ExperimentRequest]) -> None:
        """Refuse factors, axes, motors, noise and modes the simulator cannot run."""
        from taguchi_tune.plant import MOTOR_NAMES, POSITION_LOOP
        from taguchi_tune.plant.eclipse import ACTUATED_AXES

        # The factors the simulated position loop understands (docs/plant-model.md).
        factors = tuple(f.name for f in POSITION_LOOP)
        for r in requests:
            for gains in r.gains.values():
                unknown = [g for g in gains if g not in factors]
                if unknown:
                    raise InputError(f"the simulator does not know factor(s) "
                                     f"{', '.join(unknown)} (its position loop has "
                                     f"{', '.join(factors)})",
                                     about=("factors", unknown[0]))
                missing = [g for g in ("KP", "KI", "KL", "KF") if g not in gains]
                if missing:
                    raise InputError(f"the simulator needs factor(s) {', '.join(missing)}",
                                     about=("factors",))
            for name in r.safety:
                if name not in self.SAFETY:
                    raise InputError(f"the simulator cannot enforce the safety limit {name}",
                                     about=("safety", name))
            if r.mode == "machine":
                if set(r.axes) != set(ACTUATED_AXES):
                    raise InputError("machine runs of the simulated Eclipse move all of "
                                     f"{', '.join(ACTUATED_AXES)}; this campaign has "
                                     f"{', '.join(r.axes)} (disable [doe2] or name them all)",
                                     about=("doe2", "enabled"))
                self._positive(r, "feedrate_m_per_min")
                for axis in r.axes:
                    motor = self.motors.get(axis)
                    if motor is not None and motor != self._axes[axis].motor:
                        raise InputError(f"axis {axis} of the Eclipse is a "
                                         f"{self._axes[axis].motor}, not a {motor}",
                                         about=("axis", axis, "motor"))
                if r.safety:
                    raise InputError("the simulated Eclipse's machine runs use each drive's own "
                                     "following-error trip; [safety] limits apply to axis "
                                     "runs only: remove them or disable [doe2]",
                                     about=("safety",))
                continue
            self._positive(r, "feedrate")
            for axis in r.axes:
                motor = self.motors.get(axis)
                if motor is not None and motor not in MOTOR_NAMES:
                    raise InputError(f"axis {axis}: unknown motor {motor!r} (the simulator has "
                                     f"{', '.join(MOTOR_NAMES)})", about=("axis", axis, "motor"))
                if axis in self._axes:
                    if motor is not None and motor != self._axes[axis].motor:
                        raise InputError(f"axis {axis} of the Eclipse is a "
                                         f"{self._axes[axis].motor}, not a {motor}",
                                         about=("axis", axis, "motor"))
                elif motor is None:
                    raise InputError(f"axis {axis} is not an Eclipse axis "
                                     f"({', '.join(ACTUATED_AXES)}): name its motor class",
                                     about=("axis", axis))
                self._warn_beyond_full_speed(axis, r.noise["feedrate"])
                move = request_move(r)
                if move is not None:
                    self._check_move(r, axis, move)

    def _check_move(self, r: ExperimentRequest, axis: str, move: StepMove | ChirpMove) -> None:
        """An identification move the axis can follow: within its stroke and its motor's full
        speed (above it the drive's command saturates: the move would identify the
        saturation)."""
        from taguchi_tune.plant import axis_model
        from taguchi_tune.plant.units import counts_to_rad

        model = self._axes[axis] if axis in self._axes else axis_model(self.motors[axis])
        cmd = move_command(move, servo_period_s())
        _, _, speed, _ = move_peaks(cmd, servo_period_s())
        where = f"experiment {r.key}: {move_label(move)}"
        if counts_to_rad(speed, model.counts_per_rev) > model.w_full:
            raise InputError(f"{where} commands {speed:.0f} counts/s, above the "
                             f"{model.motor}'s full speed "
                             f"({model.w_full * model.counts_per_rev / (2 * np.pi):.0f} counts/s):"
                             " lower its amplitude or lengthen its rise or sweep",
                             about=("doe1", "identification", "moves"))
        if float(np.max(np.abs(cmd))) > model.stroke_counts:
            raise InputError(f"{where} moves {float(np.max(np.abs(cmd))):.0f} counts from the "
                             f"start, beyond the axis's stroke ({model.stroke_counts:.0f} "
                             "counts)", about=("doe1", "identification", "moves"))

    def _warn_beyond_full_speed(self, axis: str, feedrate: float) -> None:
        # Legal (a study of saturation may want it) but extreme: the drive's full-scale speed
        # command is the motor's maximum speed, so such a stroke cannot be followed.
        from taguchi_tune.plant import axis_model
        from taguchi_tune.plant.units import counts_to_rad, pulse50_to_counts_per_s

        motor = self._axes[axis].motor if axis in self._axes else self.motors.get(axis)
        if motor is None or (axis, feedrate) in self._speed_checked:
            return
        self._speed_checked.add((axis, feedrate))  # every request of a stage repeats them
        model = axis_model(motor)
        speed = counts_to_rad(pulse50_to_counts_per_s(feedrate), model.counts_per_rev)
        if speed > model.w_full:
            warn_extreme(f"axis {axis}: feedrate {feedrate:g} pulse/50 ms is "
                         f"{speed / model.w_full:.0%} of the {motor}'s full speed: the drive's "
                         "command saturates, y measures the saturation and runs may trip")

    @staticmethod
    def _positive(r: ExperimentRequest, name: str) -> None:
        if name not in r.noise:
            raise InputError(f"the simulator's {r.mode} runs need the noise factor {name!r}, "
                             f"got {', '.join(r.noise) or 'none'}", about=("noise", r.mode))
        if r.noise[name] <= 0:
            raise InputError(f"noise {name} must be positive, got {r.noise[name]:g}",
                             about=("noise", r.mode))

    # ------------------------------------------------------------------------- axis runs
    def _overrides(self, axis: str, safety: Mapping[str, float]) -> tuple[str, dict[str, float]]:
        from taguchi_tune.plant import axis_model

        if axis not in self._axes:
            changed = {}
            if "following_error_limit" in safety:
                changed["fe_limit"] = float(safety["following_error_limit"])
            return self.motors[axis], changed
        unit = self._axes[axis]
        if axis not in self._unit_changes:
            base = axis_model(unit.motor)
            self._unit_changes[axis] = {
                f.name: float(value) for f in dataclasses.fields(unit)
                if isinstance(value := getattr(unit, f.name), int | float)
                and not isinstance(value, bool) and value != getattr(base, f.name)}
        changed = dict(self._unit_changes[axis])
        if "following_error_limit" in safety:
            changed["fe_limit"] = float(safety["following_error_limit"])
        return unit.motor, changed

    def _run_axis(self, requests: Sequence[ExperimentRequest]) -> list[ExperimentOutcome]:
        from taguchi_tune.plant import AxisRequest, simulate

        sims = []
        for r in requests:
            (axis,) = r.axes
            motor, overrides = self._overrides(axis, r.safety)
            move = request_move(r)
            # An identification move from where the stroke starts (0), in place of the stroke.
            trajectory = None if move is None else from_samples(
                move_command(move, servo_period_s()), servo_period_s())
            sims.append(AxisRequest(motor=motor, gains=_gains(r.gains[axis]),
                                    feedrate=float(r.noise["feedrate"]), axis=axis,
                                    seed=experiment_seed(self.seed, r.key),
                                    overrides=overrides, trajectory=trajectory))
        outcomes = []
        for r, res in zip(requests, simulate(sims), strict=True):
            (axis,) = r.axes
            metrics = {"max_following_error": res.max_following_error,
                       "rms_following_error": res.rms_following_error,
                       "overshoot": res.overshoot, "settling_s": res.settling_s,
                       "y_partial": res.y}
            if res.rest_swing is not None:
                metrics |= {"rest_swing": res.rest_swing, "not_at_rest": res.not_at_rest}
            traces = None
            if self.keep_traces:
                traces = {
                    "t": _f32(res.log_t_s),
                    f"{axis}.command": _f32(res.log_command),
                    f"{axis}.position_error": _f32(res.log_command - res.log_position),
                    f"{axis}.velocity_error": _f32(res.log_velocity_command
                                                   - res.log_velocity_actual),
                }
            if self.servo_traces:
                # As LinuxCNC's backend logs them: every servo period, the command replaces
                # the 50 ms one (the report reads only the errors and "t").
                traces = (traces or {}) | {f"{axis}.command": res.command,
                                           f"{axis}.feedback": res.position,
                                           f"{axis}.output": res.dac}
                metrics |= {"servo_periods_logged": int(res.command.size),
                            "motion_s": float(res.command.size * res.request.ts_s)}
            if res.status == "ok":
                outcomes.append(ExperimentOutcome(status="done", y=res.y, metrics=metrics,
                                                  traces=traces))
            else:
                outcomes.append(ExperimentOutcome(status="tripped", metrics=metrics,
                                                  traces=traces,
                                                  message=f"{axis} tripped: {res.trip_reason}"))
        return outcomes

    # ---------------------------------------------------------------------- machine runs
    def _run_machine(self, requests: Sequence[ExperimentRequest]) -> list[ExperimentOutcome]:
        from taguchi_tune.plant.eclipse import MachineRequest, simulate_machine

        sims = [MachineRequest(gains={a: _gains(g) for a, g in r.gains.items()},
                               feedrate_m_per_min=float(r.noise["feedrate_m_per_min"]),
                               connected=True, seed=experiment_seed(self.seed, r.key))
                for r in requests]
        outcomes = []
        # servo_traces: the full-rate trace of every axis (encoder counts and DAC word each
        # servo period); logging changes no result (tests/backends/test_simulator_traces.py).
        runs = simulate_machine(sims, self.model, trace_every=1 if self.servo_traces else 0)
        for r, res in zip(requests, runs, strict=True):
            metrics: dict[str, Any] = {
                "max_following_error": res.max_following_error,
                "rms_following_error": res.rms_following_error,
                "max_contour_error_mm": res.max_contour_error_mm,
                "rms_contour_error_mm": res.rms_contour_error_mm,
                "y_partial": res.y,
            }
            traces = None
            if self.keep_traces:
                traces = self._machine_traces(r, res)
            if self.servo_traces:
                servo, ts = self._machine_servo_traces(r, res)
                traces = (traces or {}) | servo
                n = int(next(iter(servo.values())).size)
                metrics |= {"servo_periods_logged": n, "motion_s": float(n * ts)}
                if res.ok:
                    metrics |= rest_metrics(
                        {a: (servo[f"{a}.command"], servo[f"{a}.feedback"])
                         for a in r.axes if f"{a}.command" in servo}, ts)
            if res.ok:
                outcomes.append(ExperimentOutcome(status="done", y_axes=res.y, metrics=metrics,
                                                  traces=traces))
            else:
                outcomes.append(ExperimentOutcome(
                    status="tripped", metrics=metrics | {"trip_axis": res.trip_axis},
                    traces=traces, message=f"{res.trip_axis} tripped: {res.trip_reason}"))
        return outcomes

    def _machine_servo_traces(self, request: ExperimentRequest, res: Any
                              ) -> tuple[dict[str, np.ndarray], float]:
        """Every axis's command, encoder and DAC word every servo period, as LinuxCNC's
        backend names them (what the twin of each axis is fitted on in Design of Experiment
        II; a tripped run's up to the trip), and the servo period (s)."""
        from taguchi_tune.plant.eclipse import ACTUATED_AXES

        path = self.model.path(float(request.noise["feedrate_m_per_min"]))
        n = int(res.trace.shape[1])
        # The kernel traces every sample up to the longest lane's end; past this path's
        # end (and past a trip) the rows are NaN: a run's own samples only.
        finite = np.isfinite(res.trace[:, :n, 0]).all(axis=0)
        n = int(np.argmin(finite)) if not finite.all() else n
        n = min(n, path.counts.shape[0])
        out: dict[str, np.ndarray] = {}
        for i, axis in enumerate(ACTUATED_AXES):  # the kernel's order
            out[f"{axis}.command"] = np.ascontiguousarray(path.counts[:n, i], dtype=np.float64)
            out[f"{axis}.feedback"] = np.ascontiguousarray(res.trace[i, :n, 0], dtype=np.float64)
            out[f"{axis}.output"] = np.ascontiguousarray(res.trace[i, :n, 1], dtype=np.float64)
        return out, float(path.ts_s)

    def _machine_traces(self, request: ExperimentRequest, res: Any) -> dict[str, np.ndarray]:
        traces: dict[str, np.ndarray] = {"t": _f32(res.time_s),
                                         "contour_error_mm": _f32(res.contour_error_mm)}
        dt_log = float(res.time_s[1] - res.time_s[0]) if len(res.time_s) > 1 else 0.05
        scale = 0.05 / dt_log  # velocities in pulse/50 ms, as the paper's index
        # All axes at once (rows of (8, n) arrays): each row's values are those of the same
        # operations on that axis alone.
        cmd = res.command_counts
        err = cmd - res.actual_counts
        commands, errors = _f32(cmd), _f32(err)
        speeds = _f32(np.diff(err, axis=1, prepend=err[:, :1]) * scale)
        for i, axis in enumerate(request.axes):
            traces[f"{axis}.command"] = commands[i]
            traces[f"{axis}.position_error"] = errors[i]
            traces[f"{axis}.velocity_error"] = speeds[i]
        # The commanded tool path at the log times: poses are [x, y, z mm, tilt, side, spin rad].
        path = self.model.path(float(request.noise["feedrate_m_per_min"]))
        index = np.clip(np.rint(res.time_s / path.ts_s).astype(int), 0, len(path.time_s) - 1)
        poses = path.poses[index]
        for j, name in enumerate(("x", "y", "z")):
            traces[f"tool.{name}"] = _f32(poses[:, j])
        traces["tool.tilt_deg"] = _f32(np.degrees(poses[:, 3]))
        return traces

    # ---------------------------------------------------------------------------- batch
    def _run_mode(self, mode: str, batch: Sequence[ExperimentRequest]) -> list[ExperimentOutcome]:
        try:
            return (self._run_axis if mode == "axis" else self._run_machine)(batch)
        except Exception as exc:  # noqa: BLE001 - the contract: failures are outcomes
            # ExperimentOutcome itself refuses a non-finite y (a failed batch here).
            return [ExperimentOutcome.failed(f"simulator: {type(exc).__name__}: {exc}")
                    for _ in batch]

    def iter_results(
        self, requests: Sequence[ExperimentRequest]
    ) -> Iterator[tuple[int, ExperimentOutcome]]:
        """Run the batch (kernel calls per mode) and yield outcomes in request order.

        Axis runs go in one kernel call (16 single-axis lanes fill a lane block). Machine runs
        of a large batch go in chunks simulated one after the other on a worker thread while
        the caller commits the chunks before (docs/benchmarks.md, "Outside the kernel"): the
        kernel and the contour error release the GIL, so the store's writes run beside them
        instead of after them. Every lane is simulated on its own (its own noise, no state
        shared with the other lanes of its call), so the outcomes are those of one call for
        the batch; a chunk that raises fails its own runs only.
        """
        groups: dict[str, list[int]] = {"axis": [], "machine": []}
        for i, r in enumerate(requests):
            groups[r.mode].append(i)
        for mode, indices in groups.items():
            if not indices:
                continue
            size = len(indices) if mode == "axis" else _machine_chunk(len(indices))
            chunks = [indices[k:k + size] for k in range(0, len(indices), size)]
            if len(chunks) == 1:
                yield from zip(indices, self._run_mode(mode, [requests[i] for i in indices]),
                               strict=True)
                continue
            with ThreadPoolExecutor(max_workers=1, thread_name_prefix="simulator") as pool:
                futures = [pool.submit(self._run_mode, mode, [requests[i] for i in chunk])
                           for chunk in chunks]
                try:
                    for chunk, future in zip(chunks, futures, strict=True):
                        yield from zip(chunk, future.result(), strict=True)
                finally:  # the caller stopped early (an interrupt): simulate no more chunks
                    for future in futures:
                        future.cancel()


def servo_period_s() -> float:
    """The servo period of the simulated axes: the requests' ``ts_s`` (the 1 ms position loop
    of docs/plant-model.md), the sample period of the ``servo_traces``."""
    from taguchi_tune.plant import AxisRequest

    (ts,) = (f.default for f in dataclasses.fields(AxisRequest) if f.name == "ts_s")
    return float(ts)  # type: ignore[arg-type]


def _machine_chunk(n_runs: int) -> int:
    """Machine runs per kernel call in a batch of ``n_runs``: a stage's 27 in thirds, larger
    batches by 32 (each call keeps both threads' lane blocks full but for its last lanes;
    the first chunk, which nothing overlaps, stays short)."""
    return n_runs if n_runs < 18 else min(32, -(-n_runs // 3))


#: The name stores, tests and programs written before know the adapter by.
SimulatorBackend = EclipseSimulatorBackend


class EclipseSimulatorOptions(BaseModel):
    """``[backend] kind = "simulator"``: the built-in Eclipse (docs/plant-model.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["simulator"] = "simulator"
    machine: Literal["eclipse"] = "eclipse"
    #: Identical motors differ unit to unit (the paper's Table 5).
    unit_variation: bool = True
    #: Store every servo period's command, feedback and output (what the twin fits on).
    servo_traces: bool = False


SimulatorOptions = EclipseSimulatorOptions


def _build(options: EclipseSimulatorOptions,
           context: BackendContext) -> EclipseSimulatorBackend:
    motors = {a: str(o["motor"]) for a, o in context.axes.items() if o.get("motor")}
    return EclipseSimulatorBackend(seed=context.seed, unit_variation=options.unit_variation,
                            motors=motors, servo_traces=options.servo_traces)


register("simulator", EclipseSimulatorOptions, _build,
         "the built-in simulated Eclipse machine tool and its servo axes", noise=DEFAULT_NOISE)
