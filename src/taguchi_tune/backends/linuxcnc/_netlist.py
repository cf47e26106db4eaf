"""The HAL netlist as ``halcmd -s show`` prints it: which pin sits on which signal.

Only names and types are read from this text (values go through the agent at full precision).
The backend uses it to find how the user's HAL is wired (attach mode), to wire its own additions
without clashing with the user's signals (own mode), and to refuse, before anything runs, a HAL
in which an axis cannot be commanded, logged or tripped.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from taguchi_tune.backends.linuxcnc._rtapi import halcmd

__all__ = ["Netlist", "read_netlist", "STREAM_TYPES"]

#: HAL type -> the letter of a ``streamer`` / ``sampler`` ``cfg`` string.
STREAM_TYPES = {"float": "f", "bit": "b", "s32": "s", "u32": "u"}


@dataclass
class Netlist:
    """Pins (type, direction, signal) and signals (their pins), by name."""

    pin_type: dict[str, str] = field(default_factory=dict)
    pin_owner: dict[str, str] = field(default_factory=dict)
    pin_dir: dict[str, str] = field(default_factory=dict)
    pin_signal: dict[str, str] = field(default_factory=dict)
    #: Values as ``halcmd show`` prints them (text, 7 digits): for a check, never a measurement.
    pin_value: dict[str, str] = field(default_factory=dict)
    signal_pins: dict[str, list[str]] = field(default_factory=dict)
    functions: list[str] = field(default_factory=list)
    threads: dict[str, tuple[int, list[str]]] = field(default_factory=dict)
    params: set[str] = field(default_factory=set)
    components: list[str] = field(default_factory=list)

    def has_pin(self, name: str) -> bool:
        """Whether the pin exists."""
        return name in self.pin_type

    def settable(self, name: str) -> bool:
        """Whether ``name`` is a parameter, or a pin no signal drives (``hal.set_p`` can set
        both; the pid's gains are pins in LinuxCNC 2.9 and parameters before)."""
        return name in self.params or (name in self.pin_type and name not in self.pin_signal)

    def peers(self, pin: str) -> list[str]:
        """The other pins on ``pin``'s signal (empty when it is not connected)."""
        signal = self.pin_signal.get(pin)
        return [p for p in self.signal_pins.get(signal, []) if p != pin] if signal else []

    def writer(self, pin: str) -> str | None:
        """The OUT (or I/O) pin driving ``pin``'s signal, if any."""
        for p in self.peers(pin) + [pin]:
            if self.pin_dir.get(p) in ("OUT", "I/O") and p != pin:
                return p
        return None

    def connected(self, a: str, b: str) -> bool:
        """Whether two pins share a signal."""
        sa = self.pin_signal.get(a)
        return sa is not None and sa == self.pin_signal.get(b)

    def stream_pins(self, prefix: str) -> list[str]:
        """``prefix.pin.0``, ``prefix.pin.1``, ... in column order (a streamer or sampler)."""
        pins = [p for p in self.pin_type if p.startswith(prefix + ".pin.")]
        return sorted(pins, key=lambda p: int(p.rsplit(".", 1)[1]))

    def stream_cfg(self, prefix: str) -> str:
        """The ``cfg`` string of a streamer / sampler instance, from its pins' types."""
        return "".join(STREAM_TYPES[self.pin_type[p]] for p in self.stream_pins(prefix))


def parse(pins_text: str, signals_text: str, functs_text: str = "",
          comps_text: str = "", threads_text: str = "", params_text: str = "") -> Netlist:
    """A :class:`Netlist` from ``halcmd -s show pin`` / ``sig`` / ``funct`` / ``comp`` /
    ``thread`` / ``param`` text."""
    net = Netlist()
    for line in pins_text.splitlines():
        parts = line.split()
        # "<owner> <type> <dir> <value> <name> [<== sig | ==> sig | <=> sig]"
        if len(parts) < 5 or parts[1] not in STREAM_TYPES:
            continue
        name = parts[4]
        net.pin_type[name] = parts[1]
        net.pin_value[name] = parts[3]
        net.pin_owner[name] = parts[0]
        net.pin_dir[name] = parts[2]
        if len(parts) >= 7 and parts[5] in ("<==", "==>", "<=>"):
            net.pin_signal[name] = parts[6]
    for line in signals_text.splitlines():
        parts = line.split()
        # "<type> <value> <signal> (<arrow> <pin>)*"
        if len(parts) < 3 or parts[0] not in STREAM_TYPES:
            continue
        net.signal_pins[parts[2]] = parts[4::2]
    for line in functs_text.splitlines():
        parts = line.split()
        # "<owner> <codeaddr> <arg> <FP> <users> <name>"
        if len(parts) == 6 and parts[4].isdigit():
            net.functions.append(parts[5])
    for line in comps_text.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0].isdigit():
            net.components.append(parts[2])
    for line in threads_text.splitlines():
        parts = line.split()
        # "<period ns> <FP> <name> <time> <tmax> <funct>*"
        if len(parts) >= 5 and parts[0].isdigit():
            net.threads[parts[2]] = (int(parts[0]), parts[5:])
    for line in params_text.splitlines():
        parts = line.split()
        # "<owner> <type> <RO|RW> <value> <name>"
        if len(parts) == 5 and parts[2] in ("RO", "RW"):
            net.params.add(parts[4])
    return net


def read_netlist(env: Mapping[str, str]) -> Netlist:
    """The netlist of the running HAL."""
    return parse(halcmd(["-s", "show", "pin"], env), halcmd(["-s", "show", "sig"], env),
                 halcmd(["-s", "show", "funct"], env), halcmd(["-s", "show", "comp"], env),
                 halcmd(["-s", "show", "thread"], env), halcmd(["-s", "show", "param"], env))
