"""Kinematic model of 6-UPS parallel robots: description, IK/FK, errors, simulation.

Poses everywhere public are (N, 6) arrays ``x, y, z`` in mm and ``alpha, beta,
gamma`` in degrees with ``R = Rz(gamma) Ry(beta) Rx(alpha)``.
"""

from ._atomic import atomic_path
from ._errors import (
    KinematicsError,
    MetroError,
    RobotDescriptionError,
    SingularityWarning,
    TrajectoryError,
)
from ._fk import ForwardResult
from ._poses import (
    POSE_COLUMNS,
    POSE_UNIT_ATTR,
    POSE_UNITS,
    check_poses,
    euler_deg_from_matrices,
    euler_rate_matrices,
    matrices_from_poses,
    poses_from_matrices,
    rotation_matrices,
)
from ._robot import StewartPlatform, WorkspaceCheck
from ._trajectory import TRAJECTORY_COLUMNS, Trajectory
from ._version import software_version

__all__ = [
    "POSE_COLUMNS",
    "POSE_UNITS",
    "POSE_UNIT_ATTR",
    "TRAJECTORY_COLUMNS",
    "ForwardResult",
    "KinematicsError",
    "MetroError",
    "RobotDescriptionError",
    "SingularityWarning",
    "StewartPlatform",
    "Trajectory",
    "TrajectoryError",
    "WorkspaceCheck",
    "atomic_path",
    "check_poses",
    "euler_deg_from_matrices",
    "euler_rate_matrices",
    "matrices_from_poses",
    "poses_from_matrices",
    "rotation_matrices",
    "software_version",
]
