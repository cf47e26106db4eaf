"""``taguchi-tune linuxcnc check``: a HAL and INI against a campaign, moving nothing.

Own mode loads the HAL files (``halcmd -i INI -f ...``) and the backend's additions exactly as
``run`` would, but never starts a thread, then unloads; attach mode only reads the running
HAL's netlist. Either way nothing is set and nothing moves. Every named pid instance, pin and
tuned parameter must exist (and be settable), the streams must be wired, the INI must hold the
keys the campaign reads, and every planned experiment must pass the backend's own ``check``
(bounds, feedrate against ``MAX_VELOCITY``, acceleration, travel) -- the same messages as
``run`` gives (docs/linuxcnc.md).
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.linuxcnc._checks import RequestChecks
from taguchi_tune.backends.linuxcnc._machine import MachineIni
from taguchi_tune.backends.linuxcnc._options import LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._session import HalSession
from taguchi_tune.control.factors import Factor

__all__ = ["check_hal"]


class _Dry(RequestChecks):
    def __init__(self, options: LinuxCNCOptions, factors: Sequence[Factor],
                 session: HalSession, machine: MachineIni, start: dict[str, float]) -> None:
        self.options = options
        self.factors = {f.name: f for f in factors}
        self.session = session
        self.machine = machine
        self._start = start
        self._warned = False
        self.ts_s = session.layout.period_ns * 1e-9


def check_hal(options: LinuxCNCOptions, base_dir: Path, factors: Sequence[Factor],
              requests: Sequence[ExperimentRequest]) -> list[str]:
    """Check the campaign's HAL (and INI) without moving anything; what was found, as lines.

    Parameters
    ----------
    options, base_dir
        The ``[backend]`` table and the folder its paths are relative to.
    factors
        The campaign's factors.
    requests
        The campaign's planned experiments (their first of every study is enough).

    Raises
    ------
    InputError
        The first problem, in one line naming the missing pin, parameter, instance or key.
    RuntimeFailure
        When the HAL is held by another campaign, or own mode finds a HAL already running.
    """
    machine = MachineIni.load(options, base_dir)
    parameters = {axis: list(dict.fromkeys(p for f in factors
                                           if (p := ax.parameter(f.name)) is not None))
                  for axis, ax in options.axes.items()}
    with tempfile.TemporaryDirectory(prefix="taguchi-tune-check-") as state:
        session = HalSession(options, base_dir, Path(state), parameters, dry=True)
        try:
            net = session.net
            assert net is not None
            start = {a: float(net.pin_value.get(options.axes[a].pin("command"), "0"))
                     for a in options.axes}
            _Dry(options, factors, session, machine, start).check(requests)
            layout = session.layout
        finally:
            session.close()
    lines = [f"HAL ({options.mode} mode): thread {options.thread} "
             f"({layout.period_ns} ns), streamer.{layout.streamer} cfg={layout.streamer_cfg}, "
             f"sampler.{layout.sampler} cfg={layout.sampler_cfg}"]
    if machine.ini is not None:
        lines.append(f"INI: {machine.ini.path}")
    for axis, ax in options.axes.items():
        logged = [role for role, col in (("output", layout.axes[axis].output),
                                         ("saturated", layout.axes[axis].saturated),
                                         ("velocity", layout.axes[axis].velocity)) if col]
        lines.append(f"axis {axis}: {ax.pid}, streamed on column {layout.axes[axis].stream}, "
                     f"logged: command, feedback{''.join(', ' + r for r in logged)}")
        gains = []
        for param in parameters[axis]:
            ref = machine.ref(axis, param)
            gains.append(f"{param} <- {ref}" if ref else param)
        lines.append(f"  tuned: {', '.join(gains) or '(none)'}")
        limit = machine.limit_at(axis, 0.0)
        travel = machine.travel(axis)
        if limit:
            lines.append(f"  following-error limit from {limit[1]} (MIN_FERROR at rest)")
        if travel:
            lines.append(f"  travel [{travel[0]:g}, {travel[1]:g}] ({travel[2]}), starts at "
                         f"{start[axis]:g}")
    lines.append(f"{len(requests)} planned experiments checked; nothing was moved")
    return lines
