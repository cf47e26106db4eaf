"""The assumed geometry of the Eclipse and the spindle-nose pose (the paper's section 3, Figs. 3-4).

The paper gives no dimensions; the numbers below are a consistent PRS-type design after Ryu et
al. (1998) and Kim, Park, Kim & Park (1997), chosen so that the vertical posture (Fig. 4a) and
the 90-degree tilt with the three columns side by side (Fig. 4b) are both well inside the
workspace and far from the chains' singularities. ``docs/eclipse-model.md`` gives the reasoning.

Frames: the machine frame has its origin at the centre of the fixed circular guide, ``z`` up,
lengths in mm. The platform frame has its origin at the centroid of the three spherical joints,
which lie in its ``xy`` plane at radius ``platform_radius_mm``; the spindle axis is the platform's
``-z`` axis and the spindle nose sits ``nose_offset_mm`` along it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ACTUATED_AXES",
    "AXIS_GROUPS",
    "EclipseGeometry",
    "Pose",
    "rotation_matrix",
    "rotation_angles",
]

#: The eight actuated joints in the paper's numbering (section 3): M1-M3 columns on the guide,
#: M4-M6 carriages on the columns, M7-M8 revolute joints on the carriages of chains 1 and 2.
ACTUATED_AXES: tuple[str, ...] = ("M1", "M2", "M3", "M4", "M5", "M6", "M7", "M8")

#: Motor group of each axis (the paper's section 3: CSMG-06, CSMG-04, CSMG-02).
AXIS_GROUPS: dict[str, str] = {
    "M1": "CSMG-06",
    "M2": "CSMG-06",
    "M3": "CSMG-06",
    "M4": "CSMG-04",
    "M5": "CSMG-04",
    "M6": "CSMG-04",
    "M7": "CSMG-02",
    "M8": "CSMG-02",
}

ENCODER_COUNTS_PER_REV = 8192  # 2048-line encoder in x4 quadrature (docs/plant-model.md §1)


@dataclass(frozen=True)
class EclipseGeometry:
    """Dimensions, joint limits and transmissions of the Eclipse model.

    Parameters
    ----------
    guide_radius_mm
        Radius ``R`` of the fixed circular guide on which the three columns run (M1-M3).
    column_height_mm
        Height of the column slideways; the carriage stroke is ``[stroke_min_mm, stroke_max_mm]``.
    stroke_min_mm, stroke_max_mm
        Carriage travel limits along the columns (M4-M6), measured from the guide plane.
    link_length_mm
        Length ``l`` of the rigid link from a carriage's revolute joint to its spherical joint.
    platform_radius_mm
        Radius of the circle through the three spherical joints on the spindle platform.
    nose_offset_mm
        Distance from the platform centre to the spindle nose along the spindle axis.
    home_angles_deg
        Column angles on the guide and platform-frame angles of the spherical joints in the
        vertical home posture (the paper's Fig. 4a): chains 120 degrees apart.
    psi_limits_deg
        Allowed range of the link angle below the horizontal; the chain is singular at 0 and the
        link would fold under the carriage beyond 90.
    min_joint_radius_mm
        Least distance of a spherical joint from the guide axis (the column angle is undefined on
        the axis itself).
    guide_travel_mm_per_rev
        Column travel along the guide per motor revolution (pinion on a ring gear behind a
        gearbox), M1-M3; 10 mm as in the group-I axis of the motor catalogue.
    screw_lead_mm
        Ball-screw lead of the carriage drives, M4-M6.
    revolute_ratio
        Reduction of the revolute-joint drives (harmonic drive), M7-M8.
    platform_mass_kg
        Mass of the spindle platform with the spindle.
    platform_inertia_kgm2
        Principal moments of inertia of the platform about its centre, platform frame.
    """

    guide_radius_mm: float = 550.0
    column_height_mm: float = 1500.0
    stroke_min_mm: float = 150.0
    stroke_max_mm: float = 1400.0
    link_length_mm: float = 600.0
    platform_radius_mm: float = 150.0
    nose_offset_mm: float = 250.0
    home_angles_deg: tuple[float, float, float] = (0.0, 120.0, 240.0)
    psi_limits_deg: tuple[float, float] = (10.0, 80.0)
    min_joint_radius_mm: float = 20.0
    guide_travel_mm_per_rev: float = 10.0
    screw_lead_mm: float = 10.0
    revolute_ratio: float = 100.0
    platform_mass_kg: float = 60.0
    platform_inertia_kgm2: tuple[float, float, float] = (1.2, 1.2, 1.8)

    def __post_init__(self) -> None:
        positive = {
            "guide_radius_mm": self.guide_radius_mm,
            "link_length_mm": self.link_length_mm,
            "platform_radius_mm": self.platform_radius_mm,
            "guide_travel_mm_per_rev": self.guide_travel_mm_per_rev,
            "screw_lead_mm": self.screw_lead_mm,
            "revolute_ratio": self.revolute_ratio,
            "platform_mass_kg": self.platform_mass_kg,
        }
        for name, value in positive.items():
            if not value > 0:
                raise ValueError(f"EclipseGeometry.{name} must be positive (got {value})")
        if not 0 <= self.stroke_min_mm < self.stroke_max_mm <= self.column_height_mm:
            raise ValueError("EclipseGeometry stroke must satisfy 0 <= min < max <= column height")
        lo, hi = self.psi_limits_deg
        if not 0 < lo < hi < 90:
            raise ValueError("EclipseGeometry.psi_limits_deg must satisfy 0 < lo < hi < 90")

    def platform_joints_mm(self) -> NDArray[np.float64]:
        """Spherical-joint positions in the platform frame, one row per chain (3 x 3)."""
        a = np.radians(np.asarray(self.home_angles_deg, dtype=float))
        r = self.platform_radius_mm
        return np.stack([r * np.cos(a), r * np.sin(a), np.zeros(3)], axis=1)

    def counts_per_unit(self) -> NDArray[np.float64]:
        """Encoder counts per joint unit for M1..M8: per rad (M1-M3, M7-M8), per mm (M4-M6).

        Each joint's motor has 8192 counts/rev; the transmission sets the joint travel per rev.
        """
        guide = ENCODER_COUNTS_PER_REV * self.guide_radius_mm / self.guide_travel_mm_per_rev
        screw = ENCODER_COUNTS_PER_REV / self.screw_lead_mm
        rev = ENCODER_COUNTS_PER_REV * self.revolute_ratio / (2.0 * math.pi)
        return np.array([guide] * 3 + [screw] * 3 + [rev] * 2)

    def motor_rad_per_unit(self) -> NDArray[np.float64]:
        """Motor-shaft radians per joint unit for M1..M8 (to convert joint loads to N*m)."""
        return self.counts_per_unit() * (2.0 * math.pi / ENCODER_COUNTS_PER_REV)


@dataclass(frozen=True)
class Pose:
    """Spindle-nose pose in the machine frame.

    The orientation is ``R = Ry(tilt) @ Rx(side) @ Rz(spin)``: ``tilt`` about the machine ``y``
    axis takes the spindle from vertical (0) to horizontal (90, pointing to ``-x``, the paper's
    Fig. 4b); keeping the tilt outermost leaves both postures free of the Euler-angle singularity
    (which sits at ``side = +-90``).

    Parameters
    ----------
    x_mm, y_mm, z_mm
        Spindle-nose position.
    tilt_deg
        Tilt of the spindle axis about the machine ``y`` axis.
    side_deg
        Sideways tilt about the (tilted) ``x`` axis.
    spin_deg
        Rotation of the platform about its own spindle axis.
    """

    x_mm: float
    y_mm: float
    z_mm: float
    tilt_deg: float = 0.0
    side_deg: float = 0.0
    spin_deg: float = 0.0

    def as_array(self) -> NDArray[np.float64]:
        """``[x, y, z, tilt, side, spin]`` with lengths in mm and angles in radians."""
        return np.array(
            [
                self.x_mm,
                self.y_mm,
                self.z_mm,
                math.radians(self.tilt_deg),
                math.radians(self.side_deg),
                math.radians(self.spin_deg),
            ]
        )

    @classmethod
    def from_array(cls, values: NDArray[np.float64]) -> Pose:
        """Inverse of :meth:`as_array`."""
        v = [float(x) for x in values]
        return cls(v[0], v[1], v[2], math.degrees(v[3]), math.degrees(v[4]), math.degrees(v[5]))

    def describe(self) -> str:
        """Short text naming the pose, for error messages."""
        return (
            f"pose (x={self.x_mm:g}, y={self.y_mm:g}, z={self.z_mm:g} mm, "
            f"tilt={self.tilt_deg:g}, side={self.side_deg:g}, spin={self.spin_deg:g} deg)"
        )


def rotation_matrix(
    tilt: NDArray[np.float64], side: NDArray[np.float64], spin: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``Ry(tilt) @ Rx(side) @ Rz(spin)`` for arrays of angles in radians, shape ``(..., 3, 3)``."""
    cb, sb = np.cos(tilt), np.sin(tilt)
    ca, sa = np.cos(side), np.sin(side)
    cc, sc = np.cos(spin), np.sin(spin)
    # Rx(a) Rz(c) = [[cc, -sc, 0], [ca sc, ca cc, -sa], [sa sc, sa cc, ca]], then Ry(b) in front.
    m = np.empty((*np.shape(tilt), 3, 3))
    r0 = (cc, -sc, np.zeros_like(cc))
    r1 = (ca * sc, ca * cc, -sa)
    r2 = (sa * sc, sa * cc, ca)
    for j in range(3):
        m[..., 0, j] = cb * r0[j] + sb * r2[j]
        m[..., 1, j] = r1[j]
        m[..., 2, j] = -sb * r0[j] + cb * r2[j]
    return m


def rotation_angles(m: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Angles ``(tilt, side, spin)`` in radians of rotation matrices ``(..., 3, 3)``.

    Inverse of :func:`rotation_matrix` for ``|side| < 90`` degrees: the middle row of
    ``Ry Rx Rz`` does not depend on the tilt, and the third column is ``Ry(tilt) (0, -sa, ca)``.
    """
    side = np.arcsin(np.clip(-m[..., 1, 2], -1.0, 1.0))
    spin = np.arctan2(m[..., 1, 0], m[..., 1, 1])
    tilt = np.arctan2(m[..., 0, 2], m[..., 2, 2])
    return tilt, side, spin
