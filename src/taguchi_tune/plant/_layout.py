"""Packed per-axis parameter vector of the compiled kernel: one index per physical parameter.

The kernel (:mod:`taguchi_tune.plant._kernel`) takes, for every lane and axis, a float64 vector
``params[lane, axis, :]`` of length :data:`N_PARAMS`. The indices below name its entries. All
quantities are referred to the motor shaft (SI: rad, rad/s, N·m, kg·m²) unless the name says
otherwise; positions seen by the controller are encoder counts. :func:`taguchi_tune.plant.
pack_axis` builds such a vector from an :class:`~taguchi_tune.plant.AxisModel`.
"""

from __future__ import annotations

__all__ = [
    "J_MOTOR", "J_LOAD", "K_SHAFT", "C_SHAFT", "B_MOTOR", "B_LOAD", "TAU_CURRENT", "KP_SPEED",
    "KI_SPEED", "TORQUE_PEAK", "TORQUE_RATED", "W_FULL", "COUNTS_PER_REV", "SHIFT", "DAC_MAX",
    "FC_POS", "FC_NEG", "STICTION_RATIO", "W_STRIBECK", "W_EPS", "FRIC_VAR", "FRIC_PERIOD",
    "FRIC_PHASE", "COG_AMP", "COG_PER_REV", "RIPPLE_AMP", "RIPPLE_PER_REV", "SCREW_AMP",
    "SCREW_PHASE", "OFFSET_W", "VNOISE_W", "ENC_NOISE", "QUANTIZE", "DAC_ROUND", "FE_LIMIT",
    "OVERSPEED_W", "OVERLOAD_S", "DELAY_SUB", "BALL_AMP", "BALL_PER_REV", "BALL_PHASE",
    "FRIC_STEP", "FRIC_STEP_PERIOD", "VIB_LEVEL", "VIB_TAU", "N_PARAMS", "NAMES",
]

J_MOTOR = 0  # rotor + coupling hub inertia, kg·m²
J_LOAD = 1  # load inertia reflected to the motor shaft (screw, table/column, gearbox), kg·m²
K_SHAFT = 2  # torsional stiffness motor <-> load (coupling + screw + nut), N·m/rad
C_SHAFT = 3  # damping of that spring, N·m·s/rad
B_MOTOR = 4  # viscous friction on the motor side, N·m·s/rad
B_LOAD = 5  # viscous friction on the load side, N·m·s/rad
TAU_CURRENT = 6  # current (torque) loop lag time constant, s (0: ideal torque source)
KP_SPEED = 7  # drive speed-loop proportional gain, N·m/(rad/s)
KI_SPEED = 8  # drive speed-loop integral gain, N·m/rad
TORQUE_PEAK = 9  # drive torque limit (peak torque), N·m
TORQUE_RATED = 10  # rated (continuous) torque, N·m, for the I²t overload trip
W_FULL = 11  # speed commanded by a full-scale DAC word (10 V), rad/s
COUNTS_PER_REV = 12  # encoder counts per motor revolution (2048 lines x 4)
SHIFT = 13  # controller output shift: u = (...) / 2**shift
DAC_MAX = 14  # largest DAC word (16-bit: 32767 <-> 10 V)
FC_POS = 15  # Coulomb friction moving in + direction, load side, N·m
FC_NEG = 16  # Coulomb friction moving in - direction, load side, N·m
STICTION_RATIO = 17  # breakaway / Coulomb friction (Stribeck peak), >= 1
W_STRIBECK = 18  # Stribeck velocity (load side, motor-referred), rad/s
W_EPS = 19  # velocity over which sign(w) is regularised, rad/s
FRIC_VAR = 20  # relative friction variation along the stroke (0.1 = +-10 %)
FRIC_PERIOD = 21  # spatial period of that variation, motor rad
FRIC_PHASE = 22  # its phase, rad
COG_AMP = 23  # cogging torque amplitude, N·m
COG_PER_REV = 24  # cogging periods per motor revolution
RIPPLE_AMP = 25  # torque ripple, fraction of the produced torque
RIPPLE_PER_REV = 26  # ripple periods per motor revolution
SCREW_AMP = 27  # once-per-revolution load torque (screw run-out / misalignment), N·m
SCREW_PHASE = 28  # its phase, rad
OFFSET_W = 29  # drive input offset, as a speed, rad/s
VNOISE_W = 30  # velocity-command noise (standard deviation, per control sample), rad/s
ENC_NOISE = 31  # encoder noise before quantization, counts (standard deviation)
QUANTIZE = 32  # 1: encoder reads floor(counts); 0: exact position
DAC_ROUND = 33  # 1: round and clamp the DAC word; 0: continuous, unbounded output
FE_LIMIT = 34  # following-error trip limit, counts
OVERSPEED_W = 35  # overspeed trip, rad/s
OVERLOAD_S = 36  # I²t capacity: seconds at peak torque (from cold) before the overload trip
DELAY_SUB = 37  # computation delay in plant sub-steps (n_sub = one full sample)
BALL_AMP = 38  # rolling-element friction fluctuation, fraction of the Coulomb level
BALL_PER_REV = 39  # its periods per motor revolution (ball passing in the nut and guides)
BALL_PHASE = 40  # its phase, rad
FRIC_STEP = 41  # friction steps along the stroke (tight spots, wipers), fraction of Coulomb
FRIC_STEP_PERIOD = 42  # spatial period of those steps (half high, half low), motor rad
VIB_LEVEL = 43  # vibration alarm: RMS second difference of the DAC word, words (0: off)
VIB_TAU = 44  # averaging time of the vibration detector, s
N_PARAMS = 45

NAMES: tuple[str, ...] = (
    "j_motor", "j_load", "k_shaft", "c_shaft", "b_motor", "b_load", "tau_current", "kp_speed",
    "ki_speed", "torque_peak", "torque_rated", "w_full", "counts_per_rev", "shift", "dac_max",
    "fc_pos", "fc_neg", "stiction_ratio", "w_stribeck", "w_eps", "fric_var", "fric_period",
    "fric_phase", "cog_amp", "cog_per_rev", "ripple_amp", "ripple_per_rev", "screw_amp",
    "screw_phase", "offset_w", "vnoise_w", "enc_noise", "quantize", "dac_round", "fe_limit",
    "overspeed_w", "overload_s", "delay_sub", "ball_amp", "ball_per_rev", "ball_phase",
    "fric_step", "fric_step_period", "vib_level", "vib_tau",
)
assert len(NAMES) == N_PARAMS
