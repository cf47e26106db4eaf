"""How the backend is wired into HAL: its own-mode additions and the layout it finds.

Own mode adds, after the user's HAL files (docs/backends.md, LinuxCNC, "What own mode adds"):

* ``streamer.0`` first in the servo thread: column 0 a sample index, then one position command
  per axis, connected to the pid command pins;
* per axis a following-error latch: ``wcomp`` (the pid's ``error`` inside ``[min, max]``) ->
  ``not`` -> ``flipflop.set``, whose ``out-not`` drives the pid's ``enable``: a following error
  beyond the limit disables the pid output in the same servo period, and stays latched until the
  backend re-arms it;
* ``timedelta`` (the servo thread's real period, to detect late periods) and ``sampler.0`` last
  in the thread, logging the index, each axis's command, feedback, output, ``saturated`` flag,
  velocity (if mapped) and latch every servo period.

Attach mode loads nothing: the user's HAL provides the streamer and the sampler (same column
roles, found from the netlist by what each stream pin is connected to).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from taguchi_tune.backends.linuxcnc._netlist import Netlist
from taguchi_tune.backends.linuxcnc._options import LinuxCNCOptions
from taguchi_tune.errors import InputError

__all__ = ["AxisColumns", "Layout", "own_additions", "discover", "check_axes",
           "ADDED_COMPONENTS"]

#: Realtime components own mode loads itself (one ``loadrt`` each, so the user's HAL must not).
ADDED_COMPONENTS = ("streamer", "sampler", "timedelta", "wcomp", "not", "flipflop")

#: Queue depths: the streamer is fed a few periods ahead; the sampler holds ~16 s at 1 kHz so a
#: busy machine never loses log rows between two reads.
STREAMER_DEPTH = 1024
SAMPLER_DEPTH = 16384


@dataclass
class AxisColumns:
    """Where one axis sits in the streams (column numbers) and how it trips."""

    stream: int
    command: int
    feedback: int
    output: int | None = None
    saturated: int | None = None
    velocity: int | None = None
    latch: int | None = None
    latch_prefix: str | None = None


@dataclass
class Layout:
    """The stream columns of the session, by role."""

    streamer: int
    sampler: int
    streamer_cfg: str
    sampler_cfg: str
    index: int
    period_ns: int
    axes: dict[str, AxisColumns] = field(default_factory=dict)
    period_col: int | None = None


def pid_instances(net: Netlist) -> list[str]:
    """The ``pid`` instances of the HAL (``pid.x``, ``pid.0``, ...), by their ``command`` pin."""
    return sorted(p.removesuffix(".command") for p, owner in net.pin_owner.items()
                  if owner == "pid" and p.endswith(".command"))


def check_axes(net: Netlist, options: LinuxCNCOptions) -> None:
    """Refuse, in both modes alike, an axis whose pid instance or named pins do not exist.

    Parameters
    ----------
    net
        The HAL's netlist.
    options
        The axes, their pid instances and pins.

    Raises
    ------
    InputError
        ``axis X: no pid pid.y in the HAL (pid instances: pid.x)``, or the missing pin.
    """
    pids = pid_instances(net)
    for axis, ax in options.axes.items():
        if ax.pid not in pids:
            raise InputError(f"axis {axis}: no pid {ax.pid} in the HAL (pid instances: "
                             f"{', '.join(pids) or 'none'})",
                             about=("backend", "axes", axis, "pid"))
        for role in ("command", "feedback", "output", "error", "enable"):
            if not net.has_pin(ax.pin(role)):
                raise InputError(f"axis {axis}: pin {ax.pin(role)} not found in your HAL",
                                 about=("backend", "axes", axis, "pid"))
        if ax.velocity_pin and not net.has_pin(ax.velocity_pin):
            raise InputError(f"axis {axis}: velocity pin {ax.velocity_pin} not found",
                             about=("backend", "axes", axis, "velocity_pin"))


def _command_source(net: Netlist, pin: str) -> tuple[str | None, str]:
    """The pin that really drives ``pin``, following ``mux2`` switches by their ``sel``.

    On a machine, motion normally commands the pid; a tuning HAL switches the command to the
    streamer with a ``mux2`` (``in1`` the streamer, ``sel`` 1). Returns the driving pin and the
    last mux2 ``sel`` pin passed through ("" when none).
    """
    through = ""
    source = net.writer(pin)
    for _ in range(8):  # a chain of switches, never a loop
        if source is None or net.pin_owner.get(source) != "mux2" or \
                not source.endswith(".out"):
            break
        inst = source.removesuffix(".out")
        through = f"{inst}.sel"
        sel = net.pin_value.get(through, "FALSE") in ("TRUE", "1")
        source = net.writer(f"{inst}.in{1 if sel else 0}")
    return source, through


def _latch(axis: str) -> tuple[str, str, str]:
    return f"tt-fe-{axis}", f"tt-fe-out-{axis}", f"tt-trip-{axis}"


def own_additions(net: Netlist, options: LinuxCNCOptions) -> str:
    """The HAL commands own mode runs after the user's files (refusing a HAL it cannot wire).

    Parameters
    ----------
    net
        The netlist after the user's files.
    options
        The axes, their pins and the thread.

    Raises
    ------
    InputError
        When a pin is missing, a command or enable pin is already driven, or the user's HAL
        already loads a component own mode needs.
    """
    clash = [c for c in ADDED_COMPONENTS if c in net.components]
    if clash:
        raise InputError(f"own mode loads {', '.join(clash)} itself; remove it from your HAL "
                         "file(s) or use mode = \"attach\"")
    if options.thread not in net.threads:
        raise InputError(f"thread {options.thread!r} not found in your HAL (threads: "
                         f"{', '.join(net.threads) or 'none'})")
    axes = list(options.axes)
    check_axes(net, options)
    for axis, ax in options.axes.items():
        for role in ("command", "enable"):
            if net.writer(ax.pin(role)):
                raise InputError(f"axis {axis}: {ax.pin(role)} is driven by "
                                 f"{net.writer(ax.pin(role))}; own mode drives it (command from "
                                 "its streamer, enable from its following-error latch)")
    thread = options.thread
    fe, fe_out, trip = zip(*(_latch(a) for a in axes), strict=True)
    sampler_cfg = "f"
    lines = [
        f"loadrt streamer depth={STREAMER_DEPTH} cfg={'f' * (1 + len(axes))}",
        "loadrt timedelta names=tt-period",
        f"loadrt wcomp names={','.join(fe)}",
        f"loadrt not names={','.join(fe_out)}",
        f"loadrt flipflop names={','.join(trip)}",
        f"addf streamer.0 {thread} 1",
    ]
    nets = ["net tt-index streamer.0.pin.0 sampler.0.pin.0"]
    column = 1

    def link(pin: str, signal: str, *others: str) -> None:
        # Reuse the user's signal when the pin already has one: halcmd refuses to move a pin.
        existing = net.pin_signal.get(pin)
        pins = [p for p in (pin, *others) if not existing or net.pin_signal.get(p) != existing]
        nets.append(f"net {existing or signal} {' '.join(pins)}")

    for i, (axis, ax) in enumerate(options.axes.items()):
        a_fe, a_out, a_trip = _latch(axis)
        lines += [f"addf {a_fe} {thread}", f"addf {a_out} {thread}", f"addf {a_trip} {thread}",
                  f"setp {a_fe}.min -1e30", f"setp {a_fe}.max 1e30"]
        link(ax.pin("command"), f"tt-{axis}-command", f"streamer.0.pin.{i + 1}",
             f"sampler.0.pin.{column}")
        link(ax.pin("feedback"), f"tt-{axis}-feedback", f"sampler.0.pin.{column + 1}")
        link(ax.pin("output"), f"tt-{axis}-output", f"sampler.0.pin.{column + 2}")
        sampler_cfg += "fff"
        column += 3
        for pin, kind in ((f"{ax.pid}.saturated", "b"), (ax.velocity_pin, "f")):
            if pin and net.has_pin(pin):
                link(pin, f"tt-{axis}-{pin.rsplit('.', 1)[1]}", f"sampler.0.pin.{column}")
                sampler_cfg += kind
                column += 1
        link(ax.pin("error"), f"tt-{axis}-error", f"{a_fe}.in")
        nets += [f"net tt-{axis}-inside {a_fe}.out {a_out}.in",
                 f"net tt-{axis}-beyond {a_out}.out {a_trip}.set",
                 f"net tt-{axis}-enable {a_trip}.out-not {ax.pin('enable')}",
                 f"net tt-{axis}-tripped {a_trip}.out sampler.0.pin.{column}"]
        sampler_cfg += "b"
        column += 1
    nets.append(f"net tt-period tt-period.out sampler.0.pin.{column}")
    sampler_cfg += "s"
    lines.insert(1, f"loadrt sampler depth={SAMPLER_DEPTH} cfg={sampler_cfg}")
    lines += [f"addf tt-period {thread}", f"addf sampler.0 {thread}", *nets,
              "setp sampler.0.enable 0"]
    return "\n".join(lines) + "\n"


def discover(net: Netlist, options: LinuxCNCOptions, streamer: int, sampler: int) -> Layout:
    """Find each stream column's role from what it is connected to.

    Parameters
    ----------
    net
        The running HAL's netlist.
    options
        The axes and their pins.
    streamer, sampler
        The instance numbers to use.

    Raises
    ------
    InputError
        When the streamer or sampler is missing, or an axis cannot be commanded or logged.
    """
    check_axes(net, options)
    s_prefix, l_prefix = f"streamer.{streamer}", f"sampler.{sampler}"
    s_pins, l_pins = net.stream_pins(s_prefix), net.stream_pins(l_prefix)
    if not s_pins:
        raise InputError(f"no {s_prefix} in the HAL: load a streamer whose column 0 is a sample "
                         "index and whose next columns feed the pid command pins")
    if not l_pins:
        raise InputError(f"no {l_prefix} in the HAL: load a sampler that logs the index and "
                         "each axis's command and feedback")
    if options.thread not in net.threads:
        raise InputError(f"thread {options.thread!r} not found in the HAL")
    funcs = net.threads[options.thread][1]
    for needed in (s_prefix, l_prefix):
        if needed not in funcs:
            raise InputError(f"{needed} is not in thread {options.thread}")

    def column_of(pin: str, pins: list[str]) -> int | None:
        for k, p in enumerate(pins):
            if p == pin or net.connected(p, pin):
                return k
        return None

    index = column_of(s_pins[0], l_pins)
    if index is None:
        raise InputError(f"{s_pins[0]} (the sample index) is not logged by {l_prefix}")
    if set(net.stream_cfg(s_prefix)) != {"f"}:
        raise InputError(f"{s_prefix} must stream floats only (cfg=" + "f" * len(s_pins) + ")")
    axes = {}
    for axis, ax in options.axes.items():
        source, through = _command_source(net, ax.pin("command"))
        stream = next((k for k, p in enumerate(s_pins) if p == source), None)
        if stream is None and through:
            raise InputError(f"axis {axis}: {ax.pin('command')} comes through {through} from "
                             f"{source or 'nothing'}, not from a column of {s_prefix} (set "
                             f"{through.rsplit('.', 1)[0]}.sel to the streamer's input)")
        if stream is None or stream == 0:
            raise InputError(f"axis {axis}: {ax.pin('command')} is not fed by a column of "
                             f"{s_prefix} (column 0 is the sample index)")
        command = column_of(ax.pin("command"), l_pins)
        feedback = column_of(ax.pin("feedback"), l_pins)
        if command is None or feedback is None:
            raise InputError(f"axis {axis}: {l_prefix} must log {ax.pin('command')} and "
                             f"{ax.pin('feedback')}")
        if ax.velocity_pin and column_of(ax.velocity_pin, l_pins) is None:
            raise InputError(f"axis {axis}: velocity pin {ax.velocity_pin} is not logged by "
                             f"{l_prefix} (connect it to one of its columns, or leave "
                             "velocity_pin out)")
        a_trip = _latch(axis)[2]
        latch = column_of(f"{a_trip}.out", l_pins) if net.has_pin(f"{a_trip}.out") else None
        axes[axis] = AxisColumns(
            stream=stream, command=command, feedback=feedback,
            output=column_of(ax.pin("output"), l_pins),
            saturated=column_of(f"{ax.pid}.saturated", l_pins),
            velocity=column_of(ax.velocity_pin, l_pins) if ax.velocity_pin else None,
            latch=latch, latch_prefix=a_trip if latch is not None else None)
    fed = {0, *(a.stream for a in axes.values())}
    idle = [k for k in range(len(s_pins)) if k not in fed]
    if idle:
        raise InputError(f"{s_prefix} columns {idle} feed no campaign axis; the backend would "
                         "have to stream something into them")
    period_col = next((k for k, p in enumerate(l_pins) for q in net.peers(p)
                       if net.pin_owner.get(q) == "timedelta" and q.endswith(".out")), None)
    return Layout(streamer=streamer, sampler=sampler, streamer_cfg=net.stream_cfg(s_prefix),
                  sampler_cfg=net.stream_cfg(l_prefix), index=index,
                  period_ns=net.threads[options.thread][0], axes=axes, period_col=period_col)
