"""Motor classes CSMG-06 / CSMG-04 / CSMG-02 and their default axes (the paper's groups I-III).

The paper's Samsung CSMG motors have no datasheet at hand; each class is modelled on the
published figures of a comparable Yaskawa Sigma-II AC servomotor (3000 rpm rated, 5000 rpm
maximum, 2048-line encoder x 4 = 8192 counts/rev):

- CSMG-04 <- SGMAH-04A (400 W): 1.27 N·m rated, 3.82 N·m peak, Kt 0.498 N·m/A, 0.173e-4 kg·m².
- CSMG-02 <- SGMAH-02A (200 W): 0.637 N·m rated, 1.91 N·m peak, Kt 0.327 N·m/A, 0.106e-4 kg·m².
- CSMG-06 (600 W): rated torque from P = T·w at 3000 rpm (1.91 N·m), peak 3x rated as for the
  two datasheet motors above (5.73 N·m), rotor inertia 0.40e-4 kg·m² interpolated on the series'
  inertia-per-torque trend. These three are *derived*, not datasheet figures (docs/plant-model.md).

Loads (motor-shaft referred, docs/plant-model.md gives the arithmetic): group I moves a column
on the circular guide (80 kg, 10 mm of travel per motor revolution, horizontal); group II a
carriage up a column (25 kg on a 10 mm-lead ball screw, vertical: gravity); group III a revolute
joint through a 1:100 gearbox. Each drive train's effective stiffness is set from its first
resonance (group I 95 Hz, II 90 Hz, III 80 Hz, inside the 50-150 Hz of such machines); the
drives' speed loops, torque filters and the friction figures are in :data:`CLASS_FIGURES`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from taguchi_tune.errors import InputError
from taguchi_tune.plant import _layout as P

__all__ = ["AxisModel", "MOTOR_NAMES", "axis_model", "pack_axis"]

MOTOR_NAMES = ("CSMG-06", "CSMG-04", "CSMG-02")

_G = 9.81

#: Vibration alarm level: RMS second difference of the speed reference, DAC words (about 0.2 %
#: of full scale per sample squared). Healthy loops stay below a third of it
#: (tests/plant/test_physics.py); a chattering one exceeds it within tens of milliseconds.
VIB_LEVEL_WORDS = 150.0
_RPM = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class AxisModel:
    """Every physical parameter of one axis (motor, drive, load, disturbances, safety).

    Units: SI referred to the motor shaft (rad, rad/s, N·m, kg·m²) unless the name says
    otherwise. Field meanings are those of :mod:`taguchi_tune.plant._layout`; in addition
    ``gravity_torque`` (N·m on the load, + direction; negative for a vertical axis moving up)
    and ``stroke_counts`` (full stroke of the default trajectory, counts).
    """

    motor: str
    group: str
    j_motor: float
    j_load: float
    k_shaft: float
    c_shaft: float
    b_motor: float
    b_load: float
    tau_current: float
    kp_speed: float
    ki_speed: float
    torque_peak: float
    torque_rated: float
    w_full: float
    counts_per_rev: float = 8192.0
    shift: float = 5.0
    dac_max: float = 32767.0
    fc_pos: float = 0.0
    fc_neg: float = 0.0
    stiction_ratio: float = 1.5
    w_stribeck: float = 0.5
    w_eps: float = 0.02
    fric_var: float = 0.0
    fric_period: float = 10.0 * math.pi
    fric_phase: float = 0.0
    cog_amp: float = 0.0
    cog_per_rev: float = 72.0
    ripple_amp: float = 0.0
    ripple_per_rev: float = 24.0
    screw_amp: float = 0.0
    screw_phase: float = 0.0
    offset_w: float = 0.0
    vnoise_w: float = 0.0
    enc_noise: float = 0.0
    quantize: float = 1.0
    dac_round: float = 1.0
    fe_limit: float = 20000.0
    overspeed_w: float = 6000.0 * _RPM
    overload_s: float = 2.0
    delay_sub: float = 8.0
    ball_amp: float = 0.0
    ball_per_rev: float = 4.0
    ball_phase: float = 0.0
    fric_step: float = 0.0
    fric_step_period: float = 4.0 * math.pi
    vib_level: float = 0.0
    vib_tau: float = 0.05
    gravity_torque: float = 0.0
    stroke_counts: float = 81920.0

    def with_overrides(self, **overrides: float) -> AxisModel:
        """Return a copy with some parameters replaced; unknown names are an InputError."""
        names = {f.name for f in fields(self)} - {"motor", "group"}
        for key, value in overrides.items():
            if key not in names:
                known = ", ".join(sorted(names))
                raise InputError(f"unknown axis parameter {key!r} (known: {known})")
            if not isinstance(value, (int, float)) or not math.isfinite(float(value)):
                raise InputError(f"axis parameter {key!r} must be a finite number, got {value!r}")
        values: dict[str, Any] = {k: float(v) for k, v in overrides.items()}
        model = dataclasses.replace(self, **values)
        model.validate()
        return model

    def validate(self) -> None:
        """Raise InputError for a physically impossible parameter (negative inertia ...)."""
        for name in ("j_motor", "j_load", "k_shaft", "torque_peak", "torque_rated", "w_full",
                     "counts_per_rev", "dac_max", "fric_period", "fe_limit", "overspeed_w",
                     "overload_s", "stroke_counts", "fric_step_period", "vib_tau"):
            if not getattr(self, name) > 0.0:
                raise InputError(f"axis parameter {name!r} must be positive, got "
                                 f"{getattr(self, name)!r}")
        for name in ("c_shaft", "b_motor", "b_load", "tau_current", "kp_speed", "ki_speed",
                     "fc_pos", "fc_neg", "w_stribeck", "w_eps", "cog_amp", "ripple_amp",
                     "vnoise_w", "enc_noise", "shift", "delay_sub", "ball_amp", "ball_per_rev",
                     "fric_step", "vib_level"):
            if getattr(self, name) < 0.0:
                raise InputError(f"axis parameter {name!r} must be >= 0, got "
                                 f"{getattr(self, name)!r}")
        if self.stiction_ratio < 1.0:
            raise InputError("axis parameter 'stiction_ratio' must be >= 1")
        if self.torque_peak < self.torque_rated:
            raise InputError("axis parameter 'torque_peak' must be >= 'torque_rated'")

    @property
    def resonance_hz(self) -> float:
        """Anti-resonance-free first mode of the two-mass drive train, Hz."""
        return math.sqrt(self.k_shaft * (1.0 / self.j_motor + 1.0 / self.j_load)) / (2 * math.pi)

    @property
    def counts_per_ms_full_scale(self) -> float:
        """Speed of a full-scale DAC word (10 V) in counts per millisecond."""
        return self.w_full / (2 * math.pi) * self.counts_per_rev / 1000.0

    @property
    def full_feedforward_kf(self) -> float:
        """KF giving 100 % velocity feed-forward: 2**shift · dac_max / (counts/ms at 10 V)."""
        return 2.0**self.shift * self.dac_max / self.counts_per_ms_full_scale


def pack_axis(model: AxisModel, n_sub: int = 8) -> np.ndarray:
    """Packed kernel parameter vector (:mod:`taguchi_tune.plant._layout`) of ``model``.

    ``delay_sub`` is clipped to ``n_sub`` (a delay longer than one sample is not modelled).
    """
    vec = np.empty(P.N_PARAMS)
    for i, name in enumerate(P.NAMES):
        vec[i] = float(getattr(model, name))
    vec[P.DELAY_SUB] = min(vec[P.DELAY_SUB], float(n_sub))
    return vec


def _two_mass(j_motor: float, j_load: float, f_hz: float, zeta: float) -> tuple[float, float]:
    k = (2 * math.pi * f_hz) ** 2 / (1.0 / j_motor + 1.0 / j_load)
    c = 2.0 * zeta * math.sqrt(k * j_motor * j_load / (j_motor + j_load))
    return k, c


def _speed_pi(j_total: float, f_hz: float) -> tuple[float, float]:
    # Velocity-mode drive tuned for a speed-loop crossover f_hz with the integral corner a
    # quarter of it (a common factory tuning rule, e.g. Ellis, Control System Design Guide).
    kp = j_total * 2 * math.pi * f_hz
    return kp, kp * 2 * math.pi * f_hz / 4.0


#: Per-class drive train, drive commissioning and friction (docs/plant-model.md §3 gives the
#: sources and which figure is calibrated to which of the paper's measurements):
#:
#: - ``f_res``: first drive-train resonance, Hz (50-150 Hz for such feed drives);
#: - ``f_speed``: speed-loop crossover on the total inertia, Hz, and ``tau_filter``: torque
#:   reference filter, s. CALIBRATED: group II runs 60 Hz with the filter raised to 2 ms
#:   (as commissioning does against a resonance), which puts its KP optimum at ~190 (the
#:   paper's Table 4, stage 3); group I, of which the paper publishes no Design of Experiment I
#:   stage, keeps the drive's factory speed-loop gain, 40 Hz (Yaskawa Sigma-II Pn100; the
#:   manual's reference range for "medium rigidity" machines, long axes and general machine
#:   tools, is 30-50 Hz, at its low end for large inertia ratios: the column's is the largest
#:   of groups I-II); group III runs a 35 Hz loop with the 1 ms default filter, set for M8's
#:   30:1 inertia range on the assembled machine (its Table 5 / Fig. 12 gains run);
#: - ``fc``: Coulomb friction on the load, N·m motor-referred (group I's 0.45 N·m, 24 % of
#:   rated torque for an 80 kg column on a curved roller guide, is CALIBRATED to Fig. 14's
#:   small group-I improvements inside the documented 10-25 % of rated torque);
#: - ``ball_amp`` / ``ball_per_rev``: rolling-element friction fluctuation, fraction of ``fc``
#:   and periods per revolution. ``ball_amp`` is FITTED to Table 3 by bench/fit_plant.py
#:   (group II, 1.4) inside the documented 0.2-1.5; group I takes the top of that range and
#:   group III 1.2 (no data of its own);
#: - ``runout``: once-per-revolution load torque, fraction of rated torque (3 % default; group
#:   I's 15 %, the column's drive on its curved guide, is CALIBRATED to Fig. 14).
CLASS_FIGURES: dict[str, dict[str, float]] = {
    "CSMG-06": {
        "f_res": 95.0, "f_speed": 40.0, "tau_filter": 2e-3,
        "fc": 0.45, "ball_amp": 1.5, "ball_per_rev": 4.0, "runout": 0.15,
    },
    "CSMG-04": {
        "f_res": 90.0, "f_speed": 60.0, "tau_filter": 2e-3,
        "fc": 0.12, "ball_amp": 1.4, "ball_per_rev": 4.0,
    },
    "CSMG-02": {
        "f_res": 80.0, "f_speed": 35.0, "tau_filter": 1e-3,
        "fc": 0.05, "ball_amp": 1.2, "ball_per_rev": 4.0,
    },
}



def axis_model(motor: str = "CSMG-04") -> AxisModel:
    """The default axis of a motor class (CSMG-06: group I, CSMG-04: II, CSMG-02: III)."""
    lead = 0.010 / (2 * math.pi)  # m of travel per rad of motor
    if motor == "CSMG-06":
        jm, tr, tp = 0.40e-4, 1.91, 5.73
        jl = 80.0 * lead**2 + 0.30e-4
        grav = 0.0
    elif motor == "CSMG-04":
        jm, tr, tp = 0.173e-4, 1.27, 3.82
        jl = 25.0 * lead**2 + 0.30e-4
        grav = -25.0 * _G * lead / 0.9
    elif motor == "CSMG-02":
        jm, tr, tp = 0.106e-4, 0.637, 1.91
        jl = 0.5 / 100.0**2
        grav = 0.0
    else:
        raise InputError(f"unknown motor {motor!r} (known: {', '.join(MOTOR_NAMES)})")
    fig = CLASS_FIGURES[motor]
    fc = fig["fc"]
    k, c = _two_mass(jm, jl, fig["f_res"], 0.05)
    kpv, kiv = _speed_pi(jm + jl, fig["f_speed"])
    model = AxisModel(
        motor=motor, group={"CSMG-06": "I", "CSMG-04": "II", "CSMG-02": "III"}[motor],
        j_motor=jm, j_load=jl, k_shaft=k, c_shaft=c, b_motor=1e-5, b_load=2e-4,
        tau_current=fig["tau_filter"], kp_speed=kpv, ki_speed=kiv, torque_peak=tp,
        torque_rated=tr, w_full=5000.0 * _RPM, fc_pos=fc, fc_neg=0.8 * fc if grav else fc,
        fric_var=0.2, cog_amp=0.015 * tr, ripple_amp=0.02,
        screw_amp=fig.get("runout", 0.03) * tr, offset_w=0.002 * 5000 * _RPM,
        vnoise_w=0.0005 * 5000 * _RPM, enc_noise=0.3, gravity_torque=grav,
        ball_amp=fig["ball_amp"], ball_per_rev=fig["ball_per_rev"], vib_level=VIB_LEVEL_WORDS,
    )
    model.validate()
    return model
