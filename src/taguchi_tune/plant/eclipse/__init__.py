"""The Eclipse: an over-actuated parallel-mechanism machine tool of eight coupled servo axes.

The paper's section 3 (Figs. 3-4) and Design of Experiment II (section 5, Fig. 11): three
PRS-type chains on a fixed circular guide, M1-M3 columns, M4-M6 carriages, M7-M8 revolute
joints (chain 3's is passive), a spindle platform on spherical joints with a 90-degree tilt.
The assumed geometry and the coupling model are documented in ``docs/eclipse-model.md``.
"""

from taguchi_tune.plant.eclipse._coupling import (
    CouplingModel,
    gravity_torques,
    internal_stiffness,
    joint_scale_mm,
    motor_jacobian,
    platform_inertia,
    reflected_inertia,
)
from taguchi_tune.plant.eclipse._geometry import ACTUATED_AXES, AXIS_GROUPS, EclipseGeometry, Pose
from taguchi_tune.plant.eclipse._kinematics import (
    JointVector,
    forward_kinematics,
    forward_kinematics_array,
    inverse_kinematics,
    inverse_kinematics_array,
    jacobian_array,
)
from taguchi_tune.plant.eclipse._machine import (
    MachineRequest,
    MachineResult,
    simulate_machine,
    table1_gains,
)
from taguchi_tune.plant.eclipse._model import MachineLoads, MachineModel, path_loads
from taguchi_tune.plant.eclipse._path import JointPath, PathLimits, machining_path, path_from_poses
from taguchi_tune.plant.eclipse._pathfile import path_from_csv, read_pose_csv

__all__ = [
    "ACTUATED_AXES",
    "AXIS_GROUPS",
    "CouplingModel",
    "EclipseGeometry",
    "JointPath",
    "JointVector",
    "MachineLoads",
    "MachineModel",
    "MachineRequest",
    "MachineResult",
    "PathLimits",
    "Pose",
    "forward_kinematics",
    "forward_kinematics_array",
    "gravity_torques",
    "internal_stiffness",
    "inverse_kinematics",
    "inverse_kinematics_array",
    "jacobian_array",
    "joint_scale_mm",
    "machining_path",
    "motor_jacobian",
    "path_from_csv",
    "path_from_poses",
    "path_loads",
    "platform_inertia",
    "read_pose_csv",
    "reflected_inertia",
    "simulate_machine",
    "table1_gains",
]
