"""Reading ``halcmd -s show`` text, and wiring own mode's additions (no HAL needed)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hal_helpers import options

from taguchi_tune.backends.linuxcnc._netlist import parse
from taguchi_tune.backends.linuxcnc._wiring import own_additions
from taguchi_tune.errors import InputError

PINS = """\
pid float IN 20 pid.x.Pgain
pid float IN 0 pid.x.command
pid float OUT 0 pid.x.error
pid bit   IN TRUE pid.x.enable
pid float IN 0 pid.x.feedback <== x-pos-fb
pid float OUT 0 pid.x.output ==> x-vel-cmd
pid bit   OUT FALSE pid.x.saturated
integ float OUT 0 axis.x.out ==> x-pos-fb
"""
SIGNALS = """\
float  0  x-pos-fb <== axis.x.out ==> pid.x.feedback
float  0  x-vel-cmd <== pid.x.output
"""
THREADS = "1000000 YES servo-thread        0 0 pid.x.do-pid-calcs axis.x\n"
COMPS = "    8  RT    pid                                                   ready\n"


def test_parse_reads_pins_signals_threads() -> None:
    net = parse(PINS, SIGNALS, "", COMPS, THREADS, "pid float RW 0 pid.x.legacy\n")
    assert net.pin_signal["pid.x.feedback"] == "x-pos-fb"
    assert net.writer("pid.x.feedback") == "axis.x.out"
    assert net.writer("pid.x.command") is None
    assert net.threads["servo-thread"] == (1000000, ["pid.x.do-pid-calcs", "axis.x"])
    assert net.components == ["pid"]
    assert net.settable("pid.x.Pgain") and net.settable("pid.x.legacy")
    assert not net.settable("pid.x.feedback")


def test_own_additions_reuse_signals_and_refuse_clashes(tmp_path: Path) -> None:
    net = parse(PINS, SIGNALS, "", COMPS, THREADS)
    hal = own_additions(net, options(tmp_path))
    assert "net x-pos-fb sampler.0.pin.2" in hal  # the user's signal, not a second one
    assert "net tt-X-command pid.x.command streamer.0.pin.1 sampler.0.pin.1" in hal
    assert "net tt-X-enable tt-trip-X.out-not pid.x.enable" in hal
    assert "loadrt sampler depth=16384 cfg=ffffbbs" in hal
    driven = parse(PINS.replace("pid.x.command", "pid.x.command <== jog")
                   + "siggen float OUT 0 siggen.0.sine ==> jog\n",
                   SIGNALS + "float 0 jog <== siggen.0.sine ==> pid.x.command\n", "", COMPS,
                   THREADS)
    with pytest.raises(InputError, match="pid.x.command is driven by siggen.0.sine"):
        own_additions(driven, options(tmp_path))
    clash = parse(PINS, SIGNALS, "", COMPS + "   11  RT    streamer   ready\n", THREADS)
    with pytest.raises(InputError, match="own mode loads streamer itself"):
        own_additions(clash, options(tmp_path))
