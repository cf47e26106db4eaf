"""The twin's generic model of an axis: drive, mechanics, feedback (docs/twin.md §2).

Not the built-in simulator's model: a small family that any velocity- or torque-mode servo axis
fits, in the backend's own units (position unit ``pos`` of the feedback, output unit ``out`` of
the controller law). Per control period the law's output ``u`` (limited to ``out_max``) is held
over ``n_sub`` sub-steps, the first ``delay`` periods of it still the previous output
(computation and transport delay; fractions blend the two), and drives one of three modes:

- ``"velocity"``: a velocity-mode drive, ``r = gain·u + offset`` with a velocity dead band
  (Coulomb friction seen as velocity droop: ``|r| <= deadband`` gives 0, else ``r ∓ deadband``)
  through one or two first-order lags ``tau1``, ``tau2`` (0: none) to the motor speed; with
  ``deadband_after = 1`` the dead band acts on the lagged speed instead (a droop of the
  motor's speed, after the drive's lag, as a HAL chain ``lowpass -> deadzone`` has it);
- ``"speed_pi"``: the same reference into a speed PI loop (``kpv``, ``kiv``) whose acceleration
  command, limited to ``accel_max`` and lagged by ``tau1``, drives a mass with Coulomb
  (``coulomb``, with sticking at rest) and viscous (``viscous``) friction and a constant
  load (``load``, gravity);
- ``"torque"``: ``a = gain·u + offset`` (acceleration per output unit) on that same mass.

Optionally the feedback sees the load through a two-mass resonance (``res_hz``, ``res_zeta``:
the load follows the motor through a spring-damper mode) and is quantised to ``quantum``
(``floor(x / q + 1e-6)·q``, an encoder's counts, to a millionth of a count). Every parameter
has a unit and physical bounds (:data:`PARAMS`); :class:`TwinModel` validates them.

A **position-periodic disturbance** (docs/twin.md §2) repeats along the stroke: harmonics
``h = 1..H`` of a spatial ``period`` (e.g. one screw revolution), each with a part that does not
depend on the direction of motion (a load: run-out, cogging) and one that changes sign with it
(a friction that varies along the stroke: rolling elements entering the loaded zone),

    d(x, v) = Σ_h  a_h sin(2πhx/λ) + b_h cos(2πhx/λ) + sign(v)·(c_h sin(2πhx/λ) + d_h cos(2πhx/λ)),

an acceleration (``{pos}/s^2``) in the speed_pi and torque modes, a speed (``{pos}/s``) added
to the drive's reference in the velocity mode. ``ripple`` holds ``(a_h, b_h, c_h, d_h)`` per
harmonic, at most :data:`MAX_HARMONICS` of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.errors import InputError

__all__ = ["MAX_HARMONICS", "MODES", "PARAMS", "ParamSpec", "TwinModel", "N_MODEL_PARAMS"]

MODES = ("velocity", "speed_pi", "torque")


@dataclass(frozen=True)
class ParamSpec:
    """One model parameter: its unit (``pos``/``out`` replaced by the backend's units), bounds
    and meaning."""

    name: str
    unit: str
    lower: float
    upper: float
    doc: str

    def unit_in(self, pos: str, out: str) -> str:
        """The unit written in the backend's position and output units."""
        return self.unit.replace("{pos}", pos).replace("{out}", out)


#: Packed order of the kernel's model vector (the mode is entry 0, then these).
PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("gain", "{pos}/s per {out}", 0.0, math.inf,
              "drive gain: speed (velocity modes) or acceleration (torque mode, per s) per "
              "unit of controller output"),
    ParamSpec("offset", "{pos}/s", -math.inf, math.inf, "drive input offset, as a speed"),
    ParamSpec("tau1", "s", 0.0, 1.0, "first lag (velocity mode) or acceleration lag (others)"),
    ParamSpec("tau2", "s", 0.0, 1.0, "second velocity lag (velocity mode; 0: none)"),
    ParamSpec("deadband", "{pos}/s", 0.0, math.inf, "velocity dead band (Coulomb droop)"),
    ParamSpec("kpv", "1/s", 0.0, math.inf, "speed-loop proportional gain (speed_pi)"),
    ParamSpec("kiv", "1/s^2", 0.0, math.inf, "speed-loop integral gain (speed_pi)"),
    ParamSpec("accel_max", "{pos}/s^2", 0.0, math.inf, "acceleration limit (0: none)"),
    ParamSpec("coulomb", "{pos}/s^2", 0.0, math.inf, "Coulomb friction as a deceleration"),
    ParamSpec("viscous", "1/s", 0.0, math.inf, "viscous friction per unit speed"),
    ParamSpec("out_max", "{out}", 0.0, math.inf, "output saturation (0: none)"),
    ParamSpec("res_hz", "Hz", 0.0, 5000.0, "two-mass resonance seen by the feedback (0: none)"),
    ParamSpec("res_zeta", "1", 0.0, 2.0, "damping ratio of that resonance"),
    ParamSpec("quantum", "{pos}", 0.0, math.inf, "feedback quantisation step (0: none)"),
    ParamSpec("delay", "periods", 0.0, 1.0, "delay of the output, in control periods"),
    ParamSpec("load", "{pos}/s^2", -math.inf, math.inf,
              "constant load (gravity) as an acceleration (speed_pi and torque modes)"),
    ParamSpec("deadband_after", "1", 0.0, 1.0,
              "velocity mode: 1 puts the dead band after the lags (on the motor's speed), "
              "0 before them (on the drive's input)"),
)
#: Harmonics of the position-periodic disturbance the kernel simulates at most.
MAX_HARMONICS = 8
#: Packed: the mode, :data:`PARAMS`, the disturbance's period, then 4 coefficients a harmonic.
N_MODEL_PARAMS = 1 + len(PARAMS) + 1 + 4 * MAX_HARMONICS
_INDEX = {p.name: i + 1 for i, p in enumerate(PARAMS)}
#: Where the disturbance's period sits in the packed vector (its coefficients follow).
PERIOD_INDEX = 1 + len(PARAMS)


@dataclass(frozen=True)
class TwinModel:
    """A parameter set of the model family (every field in the units of :data:`PARAMS`).

    Parameters
    ----------
    mode
        ``"velocity"``, ``"speed_pi"`` or ``"torque"``.
    """

    mode: str = "velocity"
    gain: float = 1.0
    offset: float = 0.0
    tau1: float = 0.0
    tau2: float = 0.0
    deadband: float = 0.0
    kpv: float = 0.0
    kiv: float = 0.0
    accel_max: float = 0.0
    coulomb: float = 0.0
    viscous: float = 0.0
    out_max: float = 0.0
    res_hz: float = 0.0
    res_zeta: float = 0.0
    quantum: float = 0.0
    delay: float = 0.0
    load: float = 0.0
    deadband_after: float = 0.0
    #: Spatial period of the position-periodic disturbance, in ``{pos}`` (0: none).
    period: float = 0.0
    #: ``(a_h, b_h, c_h, d_h)`` of harmonics ``h = 1, 2, ...`` flattened (see the module).
    ripple: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"unknown twin mode {self.mode!r} (known: {', '.join(MODES)})")
        for spec in PARAMS:
            value = getattr(self, spec.name)
            if not isinstance(value, int | float) or math.isnan(value) or not (
                    spec.lower <= value <= spec.upper) or math.isinf(value):
                raise InputError(f"twin parameter {spec.name} = {value!r} is outside "
                                 f"[{spec.lower:g}, {spec.upper:g}] ({spec.unit})")
        if self.mode == "speed_pi" and self.kpv <= 0:
            raise InputError("a speed_pi twin needs kpv > 0")
        if not (math.isfinite(self.period) and self.period >= 0.0):
            raise InputError(f"twin disturbance period = {self.period!r} must be >= 0")
        if len(self.ripple) % 4 or len(self.ripple) > 4 * MAX_HARMONICS or not all(
                math.isfinite(c) for c in self.ripple):
            raise InputError(f"twin disturbance: at most {MAX_HARMONICS} harmonics of 4 finite "
                             f"coefficients each, got {len(self.ripple)} values")

    @property
    def harmonics(self) -> int:
        """Harmonics of the position-periodic disturbance (0: none)."""
        return len(self.ripple) // 4 if self.period > 0.0 else 0

    def with_ripple(self, period: float, ripple: tuple[float, ...]) -> TwinModel:
        """A copy with another position-periodic disturbance."""
        return replace(self, period=float(period), ripple=tuple(float(c) for c in ripple))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameter names, in packed order."""
        return tuple(p.name for p in PARAMS)

    def with_values(self, values: Mapping[str, float]) -> TwinModel:
        """A copy with some parameters replaced (unknown names are an InputError)."""
        unknown = sorted(set(values) - set(_INDEX))
        if unknown:
            raise InputError(f"unknown twin parameter {unknown[0]!r}")
        changes: dict[str, Any] = {k: float(v) for k, v in values.items()}
        return replace(self, **changes)

    def values(self) -> dict[str, float]:
        """Parameter name -> value."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)
                if f.name in _INDEX}

    def pack(self) -> NDArray[np.float64]:
        """The kernel's model vector (length :data:`N_MODEL_PARAMS`)."""
        out = np.zeros(N_MODEL_PARAMS)
        out[0] = MODES.index(self.mode)
        for name, i in _INDEX.items():
            out[i] = getattr(self, name)
        out[PERIOD_INDEX] = self.period
        out[PERIOD_INDEX + 1: PERIOD_INDEX + 1 + len(self.ripple)] = self.ripple
        return out


def index_of(name: str) -> int:
    """Position of a parameter in the packed vector."""
    return _INDEX[name]
