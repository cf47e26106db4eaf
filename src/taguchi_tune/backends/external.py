"""The external-program backend: each experiment is a run of the user's program.

Protocol (``docs/backends.md``): the request goes to the program's stdin as one JSON document
``{"key", "axes", "gains", "noise", "mode", "extra"}``; the program writes one JSON document on
stdout: ``{"y": 0.034}`` or ``{"y": {"M5": 0.03, ...}}``, optionally ``"status": "ok" |
"tripped" | "failed"``, ``"metrics": {...}``, ``"message": "..."`` and ``"traces": {name:
[numbers]}``. Anything the program has to say to a person goes to stderr.

A campaign may declare the controller law the program's factors feed (``[backend] law``, one of
the twin's laws, docs/twin.md §1) with its servo period: the program then returns, with each
experiment, the command, the feedback the law read and the law's output of every servo period
(``{axis}.command``, ``{axis}.feedback``, ``{axis}.output``), and the twin strategy fits the
axis from them (docs/backends.md, "Servo traces for the twin").

Every failure of one experiment (cannot start, timeout, non-zero exit, no or bad JSON, missing or
non-finite y) becomes a *failed* outcome whose message names the problem and quotes the last line
of stderr; nothing raises. On a timeout the whole process group is killed, so helpers that the
program started die with it.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import signal
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from taguchi_tune.backends.base import (
    IDENTIFICATION,
    ExperimentOutcome,
    ExperimentRequest,
    SingleRunBackend,
    request_move,
)
from taguchi_tune.backends.registry import BackendContext, register
from taguchi_tune.backends.traces import STANDARD, TraceNames, describe_traces
from taguchi_tune.control.identification import move_command
from taguchi_tune.control.rest import rest_metrics
from taguchi_tune.errors import InputError
from taguchi_tune.io.names import resolve_from

__all__ = ["DeclaredLaw", "ExternalOptions", "ExternalProgramBackend", "parse_reply"]


class _BadReply(Exception):
    """The program's stdout does not follow the protocol."""


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1][:300] if lines else ""


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _BadReply(f"{what} is not a number ({json.dumps(value)[:60]})")
    if not math.isfinite(value):
        raise _BadReply(f"{what} is not finite ({value})")
    return float(value)


def _document(stdout: str) -> Any:
    # One JSON document; programs that print progress on stdout anyway are forgiven when the
    # document is the last line.
    text = stdout.strip()
    if not text:
        raise _BadReply("printed nothing on stdout (expected one JSON document)")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        last = _last_line(text)
        try:
            return json.loads(last)
        except json.JSONDecodeError:
            raise _BadReply(f"stdout is not valid JSON ({exc.msg} at line {exc.lineno})") from None


def parse_reply(stdout: str, request: ExperimentRequest) -> ExperimentOutcome:
    """Turn a program's stdout into an outcome (raises ``ValueError`` on a protocol violation).

    Parameters
    ----------
    stdout
        What the program printed.
    request
        The request it answered (for the axes a per-axis ``y`` must cover).
    """
    try:
        return _parse(stdout, request)
    except _BadReply as exc:
        raise ValueError(str(exc)) from None


def _parse(stdout: str, request: ExperimentRequest) -> ExperimentOutcome:
    doc = _document(stdout)
    if not isinstance(doc, dict):
        raise _BadReply("the reply is not a JSON object")
    status = doc.get("status", "ok")
    if status not in ("ok", "done", "tripped", "failed"):
        raise _BadReply(f"unknown status {status!r} (expected ok, tripped or failed)")
    message = doc.get("message", "")
    if not isinstance(message, str):
        message = json.dumps(message)
    metrics = doc.get("metrics", {})
    if not isinstance(metrics, dict):
        raise _BadReply("metrics is not a JSON object")
    traces = None
    if doc.get("traces") is not None:
        if not isinstance(doc["traces"], dict):
            raise _BadReply("traces is not a JSON object")
        try:
            traces = {str(k): np.asarray(v, dtype=float) for k, v in doc["traces"].items()}
        except (TypeError, ValueError):
            raise _BadReply("traces must map names to lists of numbers") from None
    raw_y = doc.get("y")
    y: float | None = None
    y_axes: dict[str, float] | None = None
    if isinstance(raw_y, dict):
        y_axes = {str(axis): _number(v, f"y of axis {axis}") for axis, v in raw_y.items()}
        missing = [axis for axis in request.axes if axis not in y_axes]
        unknown = [axis for axis in y_axes if axis not in request.axes]
        if missing or unknown:
            raise _BadReply(f"y per axis: missing {missing}, not requested {unknown}")
    elif raw_y is not None:
        y = _number(raw_y, "y")
    for axis, value in ([("", y)] if y is not None else []) + list((y_axes or {}).items()):
        if value < 0:
            # The index y (and every error metric) is a sum of magnitudes: never negative.
            raise _BadReply(f"y{' of axis ' + axis if axis else ''} is negative ({value:g})")
    if status == "failed":
        return ExperimentOutcome("failed", y, y_axes, metrics, traces, message or "failed")
    if status == "tripped":
        return ExperimentOutcome("tripped", y, y_axes, metrics, traces, message or "tripped")
    if y is None and y_axes is None:
        raise _BadReply('no "y" in the reply')
    return ExperimentOutcome("done", y, y_axes, metrics, traces, message)


class DeclaredLaw(BaseModel):
    """The controller law an external program's factors feed, as the campaign declares it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    #: Fixed settings of the law that are not factors (its defaults otherwise).
    settings: dict[str, float] = Field(default_factory=dict)
    #: Campaign factor -> law parameter, where the names differ.
    parameters: dict[str, str] = Field(default_factory=dict)

    def parameter(self, factor: str) -> str:
        """The law parameter a factor sets."""
        return self.parameters.get(factor, factor)


class ExternalProgramBackend(SingleRunBackend):
    """Run each experiment as a subprocess speaking JSON on stdin/stdout.

    Parameters
    ----------
    command
        The program and its arguments, as a list or a shell-like string (split with
        :func:`shlex.split`; no shell is involved).
    timeout_s
        Wall-clock limit per experiment; beyond it the process group gets SIGTERM, then
        SIGKILL after ``grace_s``.
    grace_s
        Seconds between SIGTERM and SIGKILL (a rig program stops its motion on SIGTERM).
    workers
        How many programs may run at the same time (the default 1 suits one rig).
    cwd
        Working directory of the program (default: the current one).
    env
        Variables added to (or replacing those of) the current environment.
    law
        The controller law the factors feed (``None``: not declared; the twin cannot read the
        program's traces).
    """

    name = "external"

    def __init__(
        self,
        command: Sequence[str] | str,
        timeout_s: float = 600.0,
        workers: int = 1,
        cwd: str | os.PathLike[str] | None = None,
        env: Mapping[str, str] | None = None,
        grace_s: float = 5.0,
        law: DeclaredLaw | None = None,
    ) -> None:
        super().__init__(workers)
        self.law = law
        self.command = shlex.split(command) if isinstance(command, str) else list(command)
        if not self.command:
            raise ValueError("the external program's command is empty")
        if timeout_s <= 0:
            raise ValueError("timeout_s must be positive")
        self.timeout_s = float(timeout_s)
        self.grace_s = float(grace_s)
        self.cwd = None if cwd is None else os.fspath(cwd)
        self.env = None if env is None else {**os.environ, **env}

    def describe(self) -> dict[str, Any]:
        """Command, timeout, workers, the declared law and the trace names a program may return
        (docs/backends.md)."""
        details = [["program", shlex.join(self.command)],
                   ["working directory", self.cwd or os.getcwd()],
                   ["timeout", f"{self.timeout_s:g} s"]]
        law = {}
        if self.law is not None:
            law = {"law": self.law.model_dump()}
            details.append(["controller law", self.law.name])
        return {**super().describe(), "plant": f"the program {self.command[0]}",
                "command": self.command, "timeout_s": self.timeout_s, "details": details,
                **law, **describe_traces(STANDARD)}

    def check(self, requests: Sequence[ExperimentRequest]) -> None:
        """Refuse a program that cannot be started (missing, not executable) before any run.

        Factors, axes, noise and safety limits are the program's to interpret: it receives
        them all in every request (docs/backends.md) and must refuse what it cannot do. Where
        the campaign declares the law the factors feed, every factor must set one of the law's
        parameters.
        """
        if self.law is not None:
            from taguchi_tune.twin.laws import LAWS

            known = LAWS[self.law.name]
            for factor in sorted({f for r in requests for g in r.gains.values() for f in g}):
                target = self.law.parameter(factor)
                if target not in known:
                    raise InputError(
                        f"factor {factor!r} sets {target!r}, which the declared {self.law.name} "
                        f"law does not have (its parameters: {', '.join(known)}; map it with "
                        f"[backend] parameters = {{{factor} = \"...\"}})",
                        about=("backend", "law"))
        for r in requests:
            request_move(r)  # a move's table checked (its kind against identification)
        program = self.command[0]
        if self.cwd is not None and not os.path.isdir(self.cwd):
            raise InputError(f"the external program's working directory {self.cwd} does not "
                             "exist", about=("backend", "cwd"))
        if os.sep in program:
            path = program if os.path.isabs(program) else os.path.join(self.cwd or ".", program)
            if not os.path.isfile(path):
                raise InputError(f"the external program {program} does not exist",
                                 about=("backend", "command"))
            if not os.access(path, os.X_OK):
                raise InputError(f"the external program {program} is not executable "
                                 f"(chmod +x {program}, or run it through its interpreter)",
                                 about=("backend", "command"))
        elif shutil.which(program, path=(self.env or os.environ).get("PATH")) is None:
            raise InputError(f"the external program {program!r} is not on the PATH",
                             about=("backend", "command"))

    #: The period of the program's servo traces (``[backend] servo_period_s``, with a declared
    #: law): of its identification moves' commands and of the traces the rest check reads.
    servo_period_s: float | None = None

    def checks_rest(self, mode: str) -> str | None:
        """With a declared law (and its ``servo_period_s``) the program's servo traces are
        read (:meth:`_rest`); without, they are not."""
        if self.servo_period_s is None:
            return ("the program's servo traces are read only with a declared law ([backend] "
                    "law = ... and servo_period_s)")
        return None

    def request_document(self, request: ExperimentRequest) -> dict[str, Any]:
        """The JSON document the program reads: the request, and for an identification move
        its command, one relative position per servo period (``extra.identification.command``,
        docs/backends.md), so that no program has to build the move itself."""
        doc = request.to_dict()
        move = request_move(request)
        if move is not None and self.servo_period_s is not None:
            doc["extra"][IDENTIFICATION] = dict(request.extra[IDENTIFICATION]) | {
                "command": move_command(move, self.servo_period_s).tolist(),
                "period_s": self.servo_period_s}
        return doc

    def run_one(self, request: ExperimentRequest) -> ExperimentOutcome:
        """Start the program, send the request, wait for and parse its reply."""
        payload = json.dumps(self.request_document(request))
        try:
            proc = subprocess.Popen(
                self.command,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                cwd=self.cwd,
                env=self.env,
                text=True,
                start_new_session=True,  # its own process group, killed as one on timeout
            )
        except OSError as exc:
            return ExperimentOutcome.failed(f"cannot start {self.command[0]}: {exc.strerror}")
        try:
            stdout, stderr = proc.communicate(payload, timeout=self.timeout_s)
        except subprocess.TimeoutExpired:
            _stop_group(proc, self.grace_s)
            stdout, stderr = _drain(proc)
            return ExperimentOutcome.failed(
                _with_stderr(f"timed out after {self.timeout_s:g} s", stderr)
            )
        except BaseException:
            _kill_group(proc)
            _drain(proc)
            raise
        if proc.returncode != 0:
            if proc.returncode < 0:
                try:
                    what = f"killed by signal {signal.Signals(-proc.returncode).name}"
                except ValueError:
                    what = f"killed by signal {-proc.returncode}"
            else:
                what = f"exited with status {proc.returncode}"
            return ExperimentOutcome.failed(_with_stderr(f"program {what}", stderr))
        try:
            outcome = _parse(stdout, request)
        except _BadReply as exc:
            return ExperimentOutcome.failed(_with_stderr(f"bad reply: {exc}", stderr))
        return self._rest(request, outcome)

    def _rest(self, request: ExperimentRequest, outcome: ExperimentOutcome
              ) -> ExperimentOutcome:
        """The outcome with whether each axis came to rest (:mod:`taguchi_tune.control.rest`),
        from the servo-period command and feedback a program with a declared law returns;
        as it was when the program reports ``rest_swing`` itself or returns no such traces."""
        if (outcome.status != "done" or not outcome.traces or self.servo_period_s is None
                or "rest_swing" in outcome.metrics):
            return outcome
        names = TraceNames(dict(STANDARD))
        axes = {}
        for axis in request.axes:
            command = names.signal(outcome.traces, axis, "command")
            feedback = names.signal(outcome.traces, axis, "feedback")
            if command is not None and feedback is not None and len(command) == len(feedback):
                axes[axis] = (command, feedback)
        checked = rest_metrics(axes, self.servo_period_s) if axes else {}
        return replace(outcome, metrics={**outcome.metrics, **checked}) if checked else outcome


def _with_stderr(message: str, stderr: str) -> str:
    last = _last_line(stderr or "")
    return f"{message} (stderr: {last})" if last else message


def _drain(proc: subprocess.Popen[str]) -> tuple[str, str]:
    # After the kill; a grandchild that left the process group may still hold the pipes open,
    # so do not wait for end-of-file for long.
    try:
        return proc.communicate(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return "", ""


def _stop_group(proc: subprocess.Popen[str], grace_s: float) -> None:
    # SIGTERM first, so that a rig program can stop its motion and release the hardware.
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        pass
    _kill_group(proc)


def _kill_group(proc: subprocess.Popen[str]) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


class ExternalOptions(BaseModel):
    """``[backend] kind = "external"``: the program, its environment and limits."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    kind: Literal["external"] = "external"
    #: ``"python3 rig.py --port 1"`` (split like a shell, no shell) or ``["python3", ...]``.
    command: str | list[str]
    env: dict[str, str] = Field(default_factory=dict)
    timeout_s: float = Field(default=600.0, gt=0, le=7 * 24 * 3600)
    grace_s: float = Field(default=5.0, ge=0, le=3600)
    workers: int = Field(default=1, ge=1, le=64)
    #: Working directory (default: the campaign file's folder).
    cwd: str | None = None
    #: The controller law the factors feed (docs/twin.md §1): what the twin strategy
    #: simulates, from the servo-period traces the program then returns.
    law: Literal["linuxcnc_pid", "mmc", "pidf"] | None = None
    #: Fixed settings of the law that are not factors (``{maxoutput = 10}``).
    law_settings: dict[str, float] = Field(default_factory=dict)
    #: Campaign factor -> law parameter, where the names differ (``{KP = "Pgain"}``).
    parameters: dict[str, str] = Field(default_factory=dict)
    #: The program's servo period, s: the period of its servo traces (with ``law``).
    servo_period_s: float | None = Field(default=None, gt=0, le=1.0)
    #: The period of the log the program takes its index y from, s (the twin takes its own
    #: index from the same log).
    log_period_s: float = Field(default=0.05, gt=0, le=10.0)
    #: The identification moves the program runs (``["step", "chirp"]``, docs/backends.md):
    #: it then receives the move's table and its command, one relative position per servo
    #: period, in ``extra.identification`` (with ``law``: the servo period is its own).
    identification: list[Literal["step", "chirp"]] = Field(default_factory=list)

    @field_validator("env")
    @classmethod
    def _environment(cls, env: dict[str, str]) -> dict[str, str]:
        # The operating system takes NAME=VALUE strings: a name with "=" or a NUL byte anywhere
        # makes every start fail (after the store was created), so they are refused here.
        for name, value in env.items():
            if not name:
                raise ValueError("an environment variable needs a name (got an empty one)")
            if "=" in name or "\x00" in name or not name.isprintable():
                raise ValueError(f"environment variable name {name!r} may not hold '=', a NUL "
                                 "byte or a control character")
            if "\x00" in value:
                raise ValueError(f"the value of environment variable {name} holds a NUL byte")
        return env

    @field_validator("command")
    @classmethod
    def _not_empty(cls, value: str | list[str]) -> str | list[str]:
        try:
            parts = shlex.split(value) if isinstance(value, str) else list(value)
        except ValueError as exc:
            raise ValueError(f"cannot split the command: {exc}") from None
        if not parts or not parts[0].strip():
            raise ValueError("the command is empty")
        return value

    @field_validator("law_settings", "parameters")
    @classmethod
    def _of_the_law(cls, value: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        law = info.data.get("law")
        if not value:
            return value
        if law is None:
            raise ValueError(f"{info.field_name} names parameters of a controller law: "
                             "declare it with law = \"linuxcnc_pid\", \"mmc\" or \"pidf\"")
        from taguchi_tune.twin.laws import LAWS

        names = list(value) if info.field_name == "law_settings" else list(value.values())
        bad = [n for n in names if n not in LAWS[law]]
        if bad:
            raise ValueError(f"the {law} law has no parameter {bad[0]!r} (its parameters: "
                             f"{', '.join(LAWS[law])})")
        return value

    @model_validator(mode="after")
    def _law(self) -> ExternalOptions:
        if self.identification and self.law is None:
            raise ValueError("identification moves are for the twin, which reads a declared "
                             "law's servo traces: declare it with law = ... and "
                             "servo_period_s")
        if self.law is None:
            if self.servo_period_s is not None:
                raise ValueError("servo_period_s is the period of the servo traces of a "
                                 "declared law: declare it with law = ...")
            return self
        if self.servo_period_s is None:
            raise ValueError(f"law = {self.law!r} needs the program's servo period: "
                             "servo_period_s = 0.001 (the period of its servo traces)")
        if self.log_period_s < self.servo_period_s:
            raise ValueError(f"log_period_s ({self.log_period_s:g} s) is shorter than the "
                             f"servo period ({self.servo_period_s:g} s)")
        return self

    def declared_law(self) -> DeclaredLaw | None:
        """The declared law, or ``None``."""
        if self.law is None:
            return None
        return DeclaredLaw(name=self.law, settings=self.law_settings,
                           parameters=self.parameters)


def _build(options: ExternalOptions, context: BackendContext) -> ExternalProgramBackend:
    # A relative program path or working directory names a place inside the campaign file's
    # folder (recorded absolute); an absolute one is taken as written.
    parts = shlex.split(options.command) if isinstance(options.command, str) \
        else list(options.command)
    try:
        if "/" in parts[0]:
            parts[0] = str(resolve_from(context.base_dir, parts[0]))
    except InputError as exc:
        raise InputError(exc.detail, about=("backend", "command")) from None
    try:
        cwd = (str(resolve_from(context.base_dir, options.cwd)) if options.cwd
               else str(context.base_dir))
    except InputError as exc:
        raise InputError(exc.detail, about=("backend", "cwd")) from None
    backend = ExternalProgramBackend(parts, timeout_s=options.timeout_s,
                                     workers=options.workers, cwd=cwd, env=options.env,
                                     grace_s=options.grace_s, law=options.declared_law())
    # A declared law comes with the period of the program's servo traces: its identification
    # moves' commands and the rest check read it.
    backend.servo_period_s = options.servo_period_s
    if options.identification:
        assert options.servo_period_s is not None  # (the options' own check)
        backend.identification_kinds = frozenset(options.identification)
    return backend


register("external", ExternalOptions, _build,
         "any program: one JSON request on stdin, one JSON reply on stdout")
