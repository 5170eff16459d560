"""Kinematic model of 6-UPS parallel robots: description, IK/FK, errors, simulation.

Poses everywhere public are (N, 6) arrays ``x, y, z`` in mm and ``alpha, beta,
gamma`` in degrees with ``R = Rz(gamma) Ry(beta) Rx(alpha)``; the convention and its
conversions live in :mod:`core`.
"""

from ._design import PoseSuggestion, sample_reachable_poses, suggest_poses
from ._effects import NonGeometricEffects, first_order_lag, gravity_leg_forces, play_operator
from ._exceptions import (
    KinematicsError,
    RobotDescriptionError,
    SingularityWarning,
    TrajectoryError,
)
from ._fk import ForwardResult
from ._geometric_errors import N_GEOMETRIC_PARAMETERS, GeometricErrors
from ._identification import (
    PARAMETER_NAMES,
    CalibrationConfig,
    CalibrationError,
    CalibrationResult,
    CalibrationValidation,
    Identifiability,
    PoseErrorStats,
    calibrate,
    command_lengths,
    predict_reached_poses,
    solve_forward,
    validate_calibration,
    with_parameters,
)
from ._layout import TargetLayout
from ._poses import check_poses
from ._position_calibration import (
    MIN_POSITION_POSES,
    POSITION_PARAMETER_NAMES,
    SMR_NAMES,
    PointErrorStats,
    calibrate_positions,
    position_model,
    validate_positions,
)
from ._robot import StewartPlatform, WorkspaceCheck
from ._simulate import (
    CameraSetup,
    SimulationResult,
    load_trajectory,
    sample_data_dir,
    simulate,
    trajectory_from_spec,
    write_ground_truth,
)
from ._trajectories import AXES, PLANES, circle_trajectory, figure_eight_trajectory, sine_trajectory
from ._trajectory import TRAJECTORY_COLUMNS, Trajectory

__all__ = [
    "AXES",
    "MIN_POSITION_POSES",
    "POSITION_PARAMETER_NAMES",
    "SMR_NAMES",
    "N_GEOMETRIC_PARAMETERS",
    "PARAMETER_NAMES",
    "PLANES",
    "TRAJECTORY_COLUMNS",
    "CalibrationConfig",
    "CalibrationError",
    "CalibrationResult",
    "CalibrationValidation",
    "CameraSetup",
    "ForwardResult",
    "GeometricErrors",
    "Identifiability",
    "KinematicsError",
    "NonGeometricEffects",
    "PoseErrorStats",
    "PointErrorStats",
    "PoseSuggestion",
    "RobotDescriptionError",
    "SimulationResult",
    "SingularityWarning",
    "StewartPlatform",
    "TargetLayout",
    "Trajectory",
    "TrajectoryError",
    "WorkspaceCheck",
    "calibrate",
    "calibrate_positions",
    "check_poses",
    "circle_trajectory",
    "figure_eight_trajectory",
    "command_lengths",
    "first_order_lag",
    "gravity_leg_forces",
    "load_trajectory",
    "play_operator",
    "position_model",
    "predict_reached_poses",
    "sample_reachable_poses",
    "sample_data_dir",
    "simulate",
    "sine_trajectory",
    "solve_forward",
    "suggest_poses",
    "trajectory_from_spec",
    "validate_calibration",
    "validate_positions",
    "with_parameters",
    "write_ground_truth",
]
