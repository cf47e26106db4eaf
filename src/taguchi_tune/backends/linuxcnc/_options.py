"""The ``[backend] kind = "linuxcnc"`` table: how a campaign meets a HAL (docs/backends.md).

Two modes:

* ``own`` -- the backend starts HAL from the user's HAL files (pid loops and plant or bench
  rig), adds its streamer, sampler and following-error latches, keeps HAL loaded for the whole
  campaign and unloads it at the end;
* ``attach`` -- a HAL the user runs; the backend only sets the pid parameters it tunes, streams
  the motion through the ``streamer`` the user's HAL connects to the pid command pins, logs
  through the user's ``sampler``, and restores every original value at the end.

Each campaign axis maps to one LinuxCNC ``pid`` instance: which campaign factor sets which pid
parameter, the command / feedback / output pins, the stroke, and the units carried into the
report.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from taguchi_tune.backends.linuxcnc._ini import parse_ref

__all__ = [
    "PID_PARAMETERS",
    "ZERO_MEANS_NO_LIMIT",
    "AxisOptions",
    "LinuxCNCOptions",
]

#: The tunable inputs of LinuxCNC's ``pid`` component (hal/components/pid.c; pins in 2.9).
PID_PARAMETERS = (
    "Pgain", "Igain", "Dgain", "bias", "FF0", "FF1", "FF2", "FF3", "deadband",
    "maxerror", "maxerrorI", "maxerrorD", "maxcmdD", "maxcmdDD", "maxcmdDDD", "maxoutput",
)

#: pid parameters for which LinuxCNC reads 0 as "no limit" (pid.c: ``if (maxerrorI != 0.0)``).
#: A window that reaches 0 on one of them is not a smaller limit but none at all.
ZERO_MEANS_NO_LIMIT = (
    "maxerror", "maxerrorI", "maxerrorD", "maxcmdD", "maxcmdDD", "maxcmdDDD", "maxoutput",
)

_FROZEN = ConfigDict(extra="forbid", frozen=True)


class AxisOptions(BaseModel):
    """One campaign axis: its pid instance, factor mapping, pins and stroke.

    Parameters
    ----------
    pid
        The pid instance's HAL name, e.g. ``"pid.x"`` or ``"pid.0"``.
    parameters
        Campaign factor -> pid parameter (``{"KP": "Pgain"}``). Factors not listed whose names
        are pid parameters (``Pgain``, ``FF1``, ``maxerrorI``, ...) map to themselves.
    command_pin, feedback_pin, output_pin, error_pin, enable_pin
        Default to the pid instance's own ``command``, ``feedback``, ``output``, ``error`` and
        ``enable`` pins.
    velocity_pin
        A pin carrying the axis's measured velocity, logged every servo period; without it the
        velocity is the feedback's difference per servo period.
    stroke
        Length of the Design of Experiment I stroke (up, dwell, back), position units.
    ini_keys
        pid parameter -> INI key (``{Pgain = "[JOINT_0]P"}``), where the HAL's ``setp`` lines
        do not say it (docs/linuxcnc.md).
    ini_section
        The INI section of this axis's joint (``"JOINT_0"``) for ``FERROR``, ``MIN_FERROR``,
        ``MAX_VELOCITY``, ``MAX_ACCELERATION``, ``MIN_LIMIT``, ``MAX_LIMIT``; default: the
        section its gains are read from.
    travel
        ``[min, max]`` absolute positions no move may leave (default: the INI's
        ``MIN_LIMIT`` / ``MAX_LIMIT`` when there is an INI, else unchecked).
    """

    model_config = _FROZEN

    pid: str
    parameters: dict[str, str] = Field(default_factory=dict)
    command_pin: str | None = None
    feedback_pin: str | None = None
    output_pin: str | None = None
    error_pin: str | None = None
    enable_pin: str | None = None
    velocity_pin: str | None = None
    stroke: float = Field(default=20.0, gt=0)
    ini_keys: dict[str, str] = Field(default_factory=dict)
    ini_section: str | None = None
    travel: tuple[float, float] | None = None

    @field_validator("ini_keys")
    @classmethod
    def _known_keys(cls, value: dict[str, str]) -> dict[str, str]:
        for param, ref in value.items():
            if param not in PID_PARAMETERS:
                raise ValueError(f"ini_keys: {param!r} is not a pid parameter")
            if parse_ref(ref) is None:
                raise ValueError(f"ini_keys.{param} = {ref!r}: write it as halcmd does, "
                                 "\"[JOINT_0]P\"")
        return value

    @field_validator("travel")
    @classmethod
    def _ordered_travel(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is not None and not value[0] < value[1]:
            raise ValueError("travel must be [min, max] with min < max")
        return value

    @field_validator("parameters")
    @classmethod
    def _known_parameters(cls, value: dict[str, str]) -> dict[str, str]:
        for factor, param in value.items():
            if param not in PID_PARAMETERS:
                raise ValueError(f"factor {factor!r} maps to {param!r}, not a pid parameter "
                                 f"(known: {', '.join(PID_PARAMETERS)})")
        return value

    def pin(self, role: str) -> str:
        """The HAL pin of ``role`` (command, feedback, output, error, enable)."""
        given = getattr(self, f"{role}_pin")
        return str(given) if given else f"{self.pid}.{role}"

    def parameter(self, factor: str) -> str | None:
        """The pid parameter a campaign factor sets, or ``None``."""
        if factor in self.parameters:
            return self.parameters[factor]
        return factor if factor in PID_PARAMETERS else None


class LinuxCNCOptions(BaseModel):
    """The ``[backend]`` table of a LinuxCNC campaign (validated, frozen, unknown keys refused).

    Parameters
    ----------
    kind
        ``"linuxcnc"``.
    mode
        ``"own"`` (start HAL from ``hal_files``) or ``"attach"`` (a running HAL).
    hal_files
        Own mode: the user's HAL files, loaded in order (relative to the campaign file).
    ini
        The machine's INI file (relative to the campaign file): own mode loads the HAL files
        with ``halcmd -i INI`` so ``[JOINT_0]P`` references resolve; its ``FERROR`` /
        ``MIN_FERROR``, ``MAX_VELOCITY``, ``MAX_ACCELERATION`` and ``MIN_LIMIT`` /
        ``MAX_LIMIT`` bound every experiment; ``initial = "ini"`` and ``apply --ini`` read
        and write its gains (docs/linuxcnc.md).
    axes
        Campaign axis -> :class:`AxisOptions`.
    thread
        The servo thread the pid functions run in.
    streamer, sampler
        Attach mode: the instance numbers of the ``streamer`` (column 0: sample index, then one
        command per axis) and ``sampler`` the user's HAL provides.
    feedrate_noise
        The campaign's noise factor that is the feedrate (position units per minute).
    acceleration, jerk, profile, dwell_s
        The commanded motion: trapezoidal or S-curve, position units/s^2 (and /s^3).
    path
        Machine runs: waypoints relative to the start, one row per point, one column per axis
        in ``axes`` order (the path is run out and back at the tangential feedrate). Default:
        the straight line to every axis's ``stroke`` and back.
    log_period_s
        Sampling period of the paper's index y (Lee & Kim 2000 log every 50 ms); the servo-period
        log is decimated to it for y only.
    timeout_s
        Per experiment; default twice the motion time plus 5 s.
    position_unit
        ``"mm"``, ``"inch"`` or ``"deg"``: velocity is per second, feedrate per minute.
    rtapi_uid, rtapi_fifo_path
        The RTAPI environment when running as root (``RTAPI_UID`` an unprivileged uid; default
        ``SUDO_UID`` or ``nobody``; ``RTAPI_FIFO_PATH`` a socket path that does not exist yet;
        default in a private folder under the system temporary folder).
    python
        The Python that LinuxCNC's ``hal`` module belongs to.
    lock_file
        One campaign per HAL: HAL's shared memory is one per machine, so is this lock.
    max_lost_samples
        Sampler overruns (lost log rows) tolerated before an experiment is failed.
    settle_tolerance, settle_s
        Before each move the backend waits, at most ``settle_s``, until no axis's feedback has
        moved more than ``settle_tolerance`` (position units) in 5 ms, twice in a row (0.0005
        mm in 5 ms: 0.1 mm/s).
    return_feedrate
        Feed (the feedrate's unit) of the move back to the start after a trip, made with the
        HAL's own gains. Default: the gentlest feedrate the campaign has asked for so far (the
        starting gains are often the ones that tripped, and they hold best there); never above
        the experiment's own feedrate.
    """

    model_config = _FROZEN

    kind: Literal["linuxcnc"]
    mode: Literal["own", "attach"] = "own"
    hal_files: list[str] = Field(default_factory=list)
    ini: str | None = None
    axes: dict[str, AxisOptions]
    thread: str = "servo-thread"
    streamer: int = Field(default=0, ge=0, le=7)
    sampler: int = Field(default=0, ge=0, le=7)
    feedrate_noise: str = "feedrate"
    acceleration: float = Field(default=1000.0, gt=0)
    jerk: float = Field(default=50000.0, gt=0)
    profile: Literal["trapezoid", "scurve"] = "trapezoid"
    dwell_s: float = Field(default=0.1, ge=0)
    path: list[list[float]] | None = None
    log_period_s: float = Field(default=0.05, gt=0)
    timeout_s: float | None = Field(default=None, gt=0)
    position_unit: Literal["mm", "inch", "deg"] = "mm"
    rtapi_uid: int | None = Field(default=None, ge=1)
    rtapi_fifo_path: str | None = None
    python: str = "/usr/bin/python3"
    lock_file: str = "/tmp/taguchi-tune-hal.lock"
    max_lost_samples: int = Field(default=0, ge=0)
    settle_tolerance: float = Field(default=0.0005, gt=0)
    settle_s: float = Field(default=1.0, ge=0)
    return_feedrate: float | None = Field(default=None, gt=0)

    @model_validator(mode="after")
    def _consistent(self) -> LinuxCNCOptions:
        if not self.axes:
            raise ValueError("axes: at least one axis must map to a pid instance")
        if self.mode == "own" and not self.hal_files:
            raise ValueError("hal_files: own mode starts HAL from your HAL file(s); name them")
        if self.mode == "attach" and self.hal_files:
            raise ValueError("hal_files: attach mode never loads anything; leave it out")
        pids = [a.pid for a in self.axes.values()]
        if len(set(pids)) != len(pids):
            raise ValueError("axes: two axes map to the same pid instance")
        if self.path is not None:
            if len(self.path) < 2 or any(len(p) != len(self.axes) for p in self.path):
                raise ValueError(f"path: at least two points of {len(self.axes)} coordinates "
                                 "(one per axis, in axes order)")
        return self

    @property
    def velocity_unit(self) -> str:
        """Velocity unit (position unit per second)."""
        return f"{self.position_unit}/s"

    @property
    def feedrate_unit(self) -> str:
        """Feedrate unit (position unit per minute), as CNC feedrates are given."""
        return f"{self.position_unit}/min"
