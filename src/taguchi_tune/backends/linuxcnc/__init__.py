"""LinuxCNC backend: tune LinuxCNC's own HAL ``pid`` component on a real HAL (docs/backends.md).

``[backend] kind = "linuxcnc"``; see :class:`LinuxCNCOptions` for the table and
:class:`LinuxCNCBackend` for what one experiment does. Importing this package registers the kind.
"""

from taguchi_tune.backends.linuxcnc._backend import LinuxCNCBackend, build_linuxcnc
from taguchi_tune.backends.linuxcnc._machine import initial_gains
from taguchi_tune.backends.linuxcnc._options import (
    PID_PARAMETERS,
    ZERO_MEANS_NO_LIMIT,
    AxisOptions,
    LinuxCNCOptions,
)
from taguchi_tune.backends.registry import register

__all__ = [
    "PID_PARAMETERS",
    "ZERO_MEANS_NO_LIMIT",
    "AxisOptions",
    "LinuxCNCBackend",
    "LinuxCNCOptions",
    "build_linuxcnc",
]

register("linuxcnc", LinuxCNCOptions, build_linuxcnc,
         "LinuxCNC's HAL pid on a real HAL (own: start it; attach: a running one)",
         initial=initial_gains)
