"""Kinematic model of 6-UPS parallel robots: description, IK/FK, errors, simulation.

Poses everywhere public are (N, 6) arrays ``x, y, z`` in mm and ``alpha, beta,
gamma`` in degrees with ``R = Rz(gamma) Ry(beta) Rx(alpha)``; the convention and its
conversions live in :mod:`core`.
"""

from typing import TYPE_CHECKING

from metro.core import lazy_exports

from ._effects import NonGeometricEffects, first_order_lag, gravity_leg_forces, play_operator
from ._exceptions import (
    CalibrationError,
    KinematicsError,
    RobotDescriptionError,
    SingularityWarning,
    TrajectoryError,
)
from ._fk import ForwardResult
from ._geometric_errors import N_GEOMETRIC_PARAMETERS, GeometricErrors
from ._layout import TargetLayout
from ._parametrised import command_lengths, predict_reached_poses, solve_forward, with_parameters
from ._poses import check_poses
from ._robot import StewartPlatform, WorkspaceCheck
from ._simulate import (
    CameraSetup,
    SimulationResult,
    TrajectorySpec,
    load_trajectory,
    sample_data_dir,
    simulate,
    trajectory_from_spec,
    write_ground_truth,
)
from ._toml import parse_toml
from ._trajectories import AXES, PLANES, circle_trajectory, figure_eight_trajectory, sine_trajectory
from ._trajectory import TRAJECTORY_COLUMNS, Trajectory

#: name -> module of the calibration names (identification, identifiability, pose design)
_NEEDS_SCIPY: dict[str, str] = {
    "PoseSuggestion": "._design",
    "sample_reachable_poses": "._design",
    "suggest_poses": "._design",
    "PARAMETER_NAMES": "._identification",
    "CalibrationConfig": "._identification",
    "CalibrationResult": "._identification",
    "CalibrationValidation": "._identification",
    "Identifiability": "._identification",
    "PoseErrorStats": "._identification",
    "calibrate": "._identification",
    "validate_calibration": "._identification",
    "MIN_POSITION_POSES": "._position_calibration",
    "POSITION_PARAMETER_NAMES": "._position_calibration",
    "SMR_NAMES": "._position_calibration",
    "PointErrorStats": "._position_calibration",
    "calibrate_positions": "._position_calibration",
    "position_model": "._position_calibration",
    "validate_positions": "._position_calibration",
}

__getattr__, __dir__ = lazy_exports(__name__, _NEEDS_SCIPY)

if TYPE_CHECKING:  # the names loaded on first use, as type checkers see them
    from ._design import PoseSuggestion as PoseSuggestion
    from ._design import sample_reachable_poses as sample_reachable_poses
    from ._design import suggest_poses as suggest_poses
    from ._identification import PARAMETER_NAMES as PARAMETER_NAMES
    from ._identification import CalibrationConfig as CalibrationConfig
    from ._identification import CalibrationResult as CalibrationResult
    from ._identification import CalibrationValidation as CalibrationValidation
    from ._identification import Identifiability as Identifiability
    from ._identification import PoseErrorStats as PoseErrorStats
    from ._identification import calibrate as calibrate
    from ._identification import validate_calibration as validate_calibration
    from ._position_calibration import MIN_POSITION_POSES as MIN_POSITION_POSES
    from ._position_calibration import POSITION_PARAMETER_NAMES as POSITION_PARAMETER_NAMES
    from ._position_calibration import SMR_NAMES as SMR_NAMES
    from ._position_calibration import PointErrorStats as PointErrorStats
    from ._position_calibration import calibrate_positions as calibrate_positions
    from ._position_calibration import position_model as position_model
    from ._position_calibration import validate_positions as validate_positions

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
    "parse_toml",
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
    "TrajectorySpec",
    "trajectory_from_spec",
    "validate_calibration",
    "validate_positions",
    "with_parameters",
    "write_ground_truth",
]
