"""Waiting for the axes to come to rest before a move, watching the following error meanwhile.

Every experiment must start from rest: the paper's index y measures from the first logged
point, so motion left from the previous experiment would count against this one
(docs/backends.md, "One experiment", step 3). The wait polls each axis's command and feedback
every 5 ms through the agent, at most ``settle_s``. New gains act from the moment they are set,
so an axis they cannot hold may trip while it waits: the wait watches the following error as
the move does (own mode's latch, attach mode's limit) and says so, with the largest error it
saw, instead of letting a trip before the first logged sample pass as a small error.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

from taguchi_tune.backends.linuxcnc._options import LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._wiring import Layout

__all__ = ["Settled", "settle", "POLL_S"]

#: Poll period of the wait (s): also the resolution of a trip's error seen while waiting.
POLL_S = 0.005


class _Values(Protocol):
    def get(self, names: list[str]) -> dict[str, float]: ...

    def set(self, values: dict[str, float]) -> dict[str, float]: ...


@dataclass(frozen=True)
class Settled:
    """How the wait before a move ended.

    Attributes
    ----------
    waited_s
        Time waited.
    capped
        ``True`` when it ended at ``settle_s`` with an axis still moving.
    moving
        The largest feedback change in the last poll period (position units): what kept it
        from ending sooner when ``capped``.
    max_error
        The largest ``|command - feedback|`` seen while waiting.
    tripped
        ``"axis X: ..."`` when the following-error limit was crossed while waiting, else ``""``.
    """

    waited_s: float
    capped: bool
    moving: float
    max_error: float
    tripped: str = ""


def settle(values: _Values, options: LinuxCNCOptions, layout: Layout,
           limits: dict[str, float | None], enables: dict[str, float]) -> Settled:
    """Wait until no axis's feedback moved more than ``settle_tolerance`` in a poll period,
    twice in a row, or ``settle_s``; stop at once on a following-error trip.

    Parameters
    ----------
    values
        The HAL session (``get`` / ``set`` at full precision).
    options, layout
        Pins, tolerance and cap; which axes have own mode's latch.
    limits
        Each axis's following-error limit (``None``: none).
    enables
        Attach mode: the axes whose ``enable`` the backend may clear on a trip.
    """
    axes = list(layout.axes)
    fb = {a: options.axes[a].pin("feedback") for a in axes}
    cmd = {a: options.axes[a].pin("command") for a in axes}
    latch = {a: f"{c.latch_prefix}.out" for a, c in layout.axes.items() if c.latch_prefix}
    names = [*fb.values(), *cmd.values(), *latch.values()]
    started = time.monotonic()
    calm, moving, worst = 0, 0.0, 0.0
    last = values.get(names)
    while True:
        errors = {a: abs(last[cmd[a]] - last[fb[a]]) for a in axes}
        worst = max(worst, *errors.values())
        for a in axes:
            if a in latch and last[latch[a]]:
                return Settled(time.monotonic() - started, False, moving, worst,
                               f"axis {a}: following-error latch tripped")
            limit = limits.get(a)
            if a not in latch and limit is not None and errors[a] > limit:
                if a in enables:
                    values.set({options.axes[a].pin("enable"): 0})
                return Settled(time.monotonic() - started, False, moving, worst,
                               f"axis {a}: following error {errors[a]:.6g}")
        if time.monotonic() - started >= options.settle_s:
            return Settled(time.monotonic() - started, options.settle_s > 0, moving, worst)
        time.sleep(POLL_S)
        now = values.get(names)
        moving = max(abs(now[fb[a]] - last[fb[a]]) for a in axes)
        calm = calm + 1 if moving <= options.settle_tolerance else 0
        last = now
        if calm >= 2:
            return Settled(time.monotonic() - started, False, moving,
                           max(worst, *(abs(now[cmd[a]] - now[fb[a]]) for a in axes)))
