"""The assembled machine's parameters: the eight axes with unit-to-unit variation, and the loads
the platform puts on them along a path (docs/eclipse-model.md).

The three motor classes come from :mod:`taguchi_tune.plant._catalogue`. Identical motors are not
identical machines: each unit's inertia, friction and drive parameters are drawn once from the
machine's ``unit_seed`` (a few per cent, normal, clipped at two sigma), and its disturbance
phases uniformly, so that the three CSMG-04 axes want slightly different gains (the paper's
Table 5). The loads along a path are evaluated once per kernel segment and cached per feedrate.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.errors import InputError
from taguchi_tune.plant._catalogue import AxisModel, axis_model
from taguchi_tune.plant.eclipse._coupling import (
    CouplingModel,
    gravity_torques,
    internal_stiffness,
    reflected_inertia,
)
from taguchi_tune.plant.eclipse._geometry import ACTUATED_AXES, AXIS_GROUPS, EclipseGeometry
from taguchi_tune.plant.eclipse._path import JointPath, PathLimits, machining_path

__all__ = ["MachineLoads", "MachineModel", "path_loads"]

_VARIED = ("j_motor", "j_load", "fc_pos", "fc_neg", "b_motor", "b_load", "kp_speed", "ki_speed",
           "w_full", "k_shaft")
#: Spread of a varied parameter relative to ``unit_variation`` (1 where not named). The drive's
#: speed per volt (``w_full``) is set by parameter and limited by the analog chain's gain
#: tolerance (the controller's DAC reference and the drive's input amplifier, of the order of
#: 1 %), not by manufacturing spread like inertia, friction or stiffness: 1/3 of the 3 %
#: (docs/eclipse-model.md, section 4). At 3 % the Design of Experiment I unit M5 (w_full
#: -5 %, 1.7 sigma) had its full feed-forward at KF 1617 instead of 1536.
_SPREAD = {"w_full": 1.0 / 3.0}


@dataclass(frozen=True)
class MachineModel:
    """Everything that defines one Eclipse machine besides the gains.

    Parameters
    ----------
    geometry
        Dimensions, limits and transmissions.
    coupling
        Structural stiffness and damping of the closed loop.
    unit_seed
        Seed of this machine's unit-to-unit variation (fixed for a machine; the run noise has
        its own seed per request).
    unit_variation
        Relative standard deviation of the varied unit parameters.
    limits
        Motion limits of the machining path.
    segment_steps
        Control samples per kernel segment over which the configuration-dependent loads are
        held (20 ms: the platform moves under 1 mm and 0.5 degree in that time).
    inertia_step
        Relative step in which each axis's load-inertia factor is held (geometric grid). The
        kernel re-discretises an axis's plant whenever the factor changes; 2 % steps keep that
        rare (a few hundred times per run instead of every segment) for an inertia error
        under 1 %, well inside the unit-to-unit variation.
    commissioning_feedrate
        Feedrate (m/min) of the machining path along which the drives' speed loops were
        commissioned with the rod connected (:meth:`connected_axis_models`).
    commissioning_percentile
        Percentile of each axis's share of the platform inertia along that path for which its
        speed loop is set (90: the heavy end of the range, see :meth:`connected_axis_models`).
    """

    geometry: EclipseGeometry = dataclasses.field(default_factory=EclipseGeometry)
    coupling: CouplingModel = dataclasses.field(default_factory=CouplingModel)
    unit_seed: int = 2000
    unit_variation: float = 0.03
    limits: PathLimits = dataclasses.field(default_factory=PathLimits)
    segment_steps: int = 20
    inertia_step: float = 0.02
    commissioning_feedrate: float = 1.2
    commissioning_percentile: float = 90.0

    def axis_models(self) -> tuple[AxisModel, ...]:
        """The eight axis models M1..M8, each unit with its own variation (rod disconnected)."""
        return _axis_models(self.unit_seed, self.unit_variation)

    def connected_axis_models(self) -> tuple[AxisModel, ...]:
        """The eight axes as their drives are commissioned on the assembled machine (cached).

        A velocity-mode drive's speed loop is tuned for the inertia its motor actually drives
        (the drive's load-inertia ratio, e.g. Yaskawa SGDH Pn103, identified by auto-tuning on
        the installed axis). With the fixed rod connected that is the axis's own load plus its
        share of the platform, which varies with the posture; the drive is set for the median
        share along the machining path at :attr:`commissioning_feedrate`. The speed-loop
        gains scale with the total inertia (:func:`taguchi_tune.plant._catalogue._speed_pi`:
        ``Kpv = J 2 pi f``), so the speed loop keeps its 60 Hz crossover at that posture
        instead of dropping to 15-30 Hz under the platform, which no commissioning engineer
        would leave (docs/eclipse-model.md, section 4).
        """
        return _connected_axis_models(self)

    def unit_overrides(self, axis: str) -> dict[str, float]:
        """The parameters in which unit ``axis`` differs from its motor class's default axis.

        Pass them as ``AxisRequest(motor=AXIS_GROUPS[axis], axis=axis, overrides=...)`` to run
        that one unit alone with the single-axis simulator (fixed rod disconnected, Design of
        Experiment I), e.g. the paper's M5 full stroke up and down.

        Parameters
        ----------
        axis
            ``"M1"`` .. ``"M8"``.
        """
        if axis not in ACTUATED_AXES:
            raise InputError(f"unknown axis {axis!r} (known: {', '.join(ACTUATED_AXES)})")
        unit = self.axis_models()[ACTUATED_AXES.index(axis)]
        names = (*_VARIED, "fric_phase", "screw_phase")
        return {name: float(getattr(unit, name)) for name in names}

    def path(self, feedrate_m_per_min: float) -> JointPath:
        """The representative machining path at a feedrate (cached)."""
        return _cached_path(self, float(feedrate_m_per_min))

    def loads(self, feedrate_m_per_min: float) -> MachineLoads:
        """Segment-wise loads of the connected platform along :meth:`path` (cached)."""
        return _cached_loads(self, float(feedrate_m_per_min))


@functools.lru_cache(maxsize=8)
def _axis_models(unit_seed: int, variation: float) -> tuple[AxisModel, ...]:
    models = []
    for index, axis in enumerate(ACTUATED_AXES):
        base = axis_model(AXIS_GROUPS[axis])
        rng = np.random.default_rng([unit_seed, index])
        # The same draws as with one spread for all, scaled per parameter (_SPREAD).
        spread = np.array([_SPREAD.get(name, 1.0) for name in _VARIED])
        normal = np.clip(rng.standard_normal(len(_VARIED)), -2.0, 2.0)
        factors = 1.0 + variation * spread * normal
        changes = {name: getattr(base, name) * f for name, f in zip(_VARIED, factors, strict=True)}
        changes["fric_phase"] = rng.uniform(0.0, 2.0 * math.pi)
        changes["screw_phase"] = rng.uniform(0.0, 2.0 * math.pi)
        models.append(base.with_overrides(**changes))
    return tuple(models)


@dataclass(frozen=True)
class MachineLoads:
    """Per-segment loads of the connected platform on M1..M8, motor-referred.

    Attributes
    ----------
    added_inertia
        ``(8, S)`` diagonal of the reflected platform inertia, kg·m².
    torque
        ``(8, S)`` gravity of the platform plus the off-diagonal inertia coupling driven by the
        other axes' commanded accelerations, N·m (+ joint direction).
    stiffness, damping
        ``(S, 8, 8)`` internal-force matrices (N·m/rad, N·m·s/rad).
    """

    added_inertia: NDArray[np.float64]
    torque: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]


def path_loads(path: JointPath, model: MachineModel) -> MachineLoads:
    """Evaluate the platform's loads along a path at the middle of each kernel segment.

    The diagonal of the reflected inertia ``Mq`` scales each axis's load inertia (it acts on
    the axis's own acceleration); the off-diagonal terms act through the *commanded*
    accelerations of the other axes as a known load torque ``-sum_b!=a Mq[a, b] qddot_b`` (the
    axes track their commands to a small fraction, so this is the coupling torque to first
    order). Velocity-product (Coriolis) terms are neglected: at 2.4 m/min they are below 1 %
    of the gravity load (docs/eclipse-model.md).

    Parameters
    ----------
    path
        The timed nose path and its joint commands.
    model
        The machine (geometry, masses, segment length of the kernel).
    """
    seg = model.segment_steps
    n = path.time_s.size
    n_seg = (n - 1) // seg + 1
    mid = np.minimum(np.arange(n_seg) * seg + seg // 2, n - 1)
    poses = path.poses[mid]
    geom = model.geometry
    mq = reflected_inertia(poses, geom)
    motor_q = path.joints[:, :8] * geom.motor_rad_per_unit()
    # Commanded motor accelerations averaged over each segment: velocity change / duration.
    vel = np.gradient(motor_q, path.ts_s, axis=0)
    starts = np.minimum(np.arange(n_seg) * seg, n - 1)
    ends = np.minimum(starts + seg, n - 1)
    span = np.maximum(ends - starts, 1) * path.ts_s
    acc = (vel[ends] - vel[starts]) / span[:, None]
    off = mq - np.einsum("sii->si", mq)[:, :, None] * np.eye(8)
    torque = gravity_torques(poses, geom) - np.einsum("sab,sb->sa", off, acc)
    k = internal_stiffness(poses, geom, model.coupling.k_struct_n_per_mm)
    return MachineLoads(
        added_inertia=np.einsum("sii->is", mq).copy(),
        torque=torque.T.copy(),
        stiffness=k,
        damping=k * model.coupling.damping_s,
    )


@functools.lru_cache(maxsize=8)
def _connected_axis_models(model: MachineModel) -> tuple[AxisModel, ...]:
    loads = _cached_loads(model, float(model.commissioning_feedrate))
    share = np.percentile(loads.added_inertia, model.commissioning_percentile, axis=1)
    out = []
    for unit, extra in zip(model.axis_models(), share, strict=True):
        scale = float((unit.j_motor + unit.j_load + extra) / (unit.j_motor + unit.j_load))
        out.append(unit.with_overrides(kp_speed=unit.kp_speed * scale,
                                       ki_speed=unit.ki_speed * scale))
    return tuple(out)


@functools.lru_cache(maxsize=16)
def _cached_path(model: MachineModel, feedrate: float) -> JointPath:
    return machining_path(feedrate, model.geometry, model.limits)


@functools.lru_cache(maxsize=16)
def _cached_loads(model: MachineModel, feedrate: float) -> MachineLoads:
    return path_loads(_cached_path(model, feedrate), model)
