"""Photogrammetry readers and writers, circle fits, frames, pose series with uncertainty, campaign HDF5.

No workflow lives here: reading files into a campaign run is :mod:`workflows`.

The readers and writers (``metrology._io``: :class:`TargetTable`, ``read_*``, ``write_*``,
:data:`FORMATS` ...) need pandas; they are loaded on first use (``core.lazy_exports``),
so reading a campaign (``metro info``, reports) does not import pandas.
"""

from typing import TYPE_CHECKING

from metro.core import lazy_exports

from ._campaign import (
    COVARIANCE_UNIT,
    POSE_UNIT,
    RUN_PARTS,
    SCHEMA,
    SCHEMA_VERSION,
    Campaign,
    GroupData,
    RunData,
    RunWrite,
    walk_campaign,
)
from ._campaign_tools import CheckResult, UpgradeResult, check_campaign, pack_campaign, upgrade_campaign
from ._circle import Circle3D, CircleFits, circle_sensitivity, fit_circles, residual_gate
from ._commands import (
    AlignmentWarning,
    PoseErrorSeries,
    commanded_at,
    compute_pose_errors,
    estimate_clock_offset,
    parse_alignment,
)
from ._exceptions import CampaignError, GeometryError, IngestError, MetrologyError, TruncatedFileError
from ._frames import poses_from_targets
from ._instrument_poses import INSTRUMENT_FLAG_REASONS, InstrumentPoses, pose_series_from_bodies, select_body
from ._lock import QUIET_WAIT_S, CampaignBusyError, CampaignBusyWarning, campaign_write_lock, set_wait_policy
from ._pose import (
    FLAG_BASE_DEGENERATE,
    FLAG_BASE_GATE,
    FLAG_BASE_NO_X_TARGET,
    FLAG_BASE_NOT_CONVERGED,
    FLAG_BASE_TOO_FEW,
    FLAG_BASE_UNCHECKED,
    FLAG_PLATFORM_DEGENERATE,
    FLAG_PLATFORM_GATE,
    FLAG_PLATFORM_NO_X_TARGET,
    FLAG_PLATFORM_NOT_CONVERGED,
    FLAG_PLATFORM_TOO_FEW,
    FLAG_PLATFORM_UNCHECKED,
    FLAG_REASONS,
    INVALID_FLAGS,
    SUSPECT_FLAGS,
    PoseOptions,
    PoseSeries,
    derive_poses,
)
from ._refinement import REFINEMENT_GROUP, RefinementStep, refinement_history
from ._registration import MIN_REGISTRATION_FRAMES, Registration, register_to_robot
from ._uncertainty import COVERAGE_FACTOR, InstrumentModel, expanded_uncertainty, instrument_from_assumption

#: the public names of ``metrology._io`` (readers and writers; loaded with pandas on first use)
_IO_NAMES: tuple[str, ...] = (
    "ALL_FORMATS", "BASE_BODY", "EXPORT_NAMES", "FORMATS", "PLATFORM_BODY", "POSE_FORMATS",
    "TARGET_FORMATS", "TARGET_COLUMNS", "TargetArrays", "TargetTable", "assign_target_ids",
    "bodies_from_simulation", "detect_format", "open_export", "read_c3d", "read_instrument_poses",
    "read_optitrack_csv",
    "read_optitrack_poses", "read_points", "read_points_per_epoch", "read_qualisys_6d_tsv",
    "read_qualisys_tsv", "read_targets", "read_tracker_commands", "read_tracker_csv", "read_tracker_poses",
    "read_vicon_csv", "table_from_simulation", "write_c3d", "write_optitrack_csv", "write_points_csv",
    "write_points_per_epoch", "write_qualisys_6d_tsv", "write_qualisys_tsv", "write_tracker_csv",
    "write_simulated_run", "write_vicon_csv", "SAMPLE_TYPES", "read_trc", "write_trc",
)

# any name not defined above comes from the readers/writers (tests/test_cold_start.py checks
# that _IO_NAMES lists all of metrology._io.__all__)
__getattr__, __dir__ = lazy_exports(__name__, {}, fallback="._io", listed=_IO_NAMES)

if TYPE_CHECKING:  # the readers and writers, as type checkers see them
    from ._io import ALL_FORMATS as ALL_FORMATS  # explicit re-exports (PEP 484), the names _IO_NAMES lists
    from ._io import BASE_BODY as BASE_BODY
    from ._io import EXPORT_NAMES as EXPORT_NAMES
    from ._io import FORMATS as FORMATS
    from ._io import PLATFORM_BODY as PLATFORM_BODY
    from ._io import POSE_FORMATS as POSE_FORMATS
    from ._io import SAMPLE_TYPES as SAMPLE_TYPES
    from ._io import TARGET_COLUMNS as TARGET_COLUMNS
    from ._io import TARGET_FORMATS as TARGET_FORMATS
    from ._io import TargetArrays as TargetArrays
    from ._io import TargetTable as TargetTable
    from ._io import assign_target_ids as assign_target_ids
    from ._io import bodies_from_simulation as bodies_from_simulation
    from ._io import detect_format as detect_format
    from ._io import open_export as open_export
    from ._io import read_c3d as read_c3d
    from ._io import read_instrument_poses as read_instrument_poses
    from ._io import read_optitrack_csv as read_optitrack_csv
    from ._io import read_optitrack_poses as read_optitrack_poses
    from ._io import read_points as read_points
    from ._io import read_points_per_epoch as read_points_per_epoch
    from ._io import read_qualisys_6d_tsv as read_qualisys_6d_tsv
    from ._io import read_qualisys_tsv as read_qualisys_tsv
    from ._io import read_targets as read_targets
    from ._io import read_tracker_commands as read_tracker_commands
    from ._io import read_tracker_csv as read_tracker_csv
    from ._io import read_tracker_poses as read_tracker_poses
    from ._io import read_trc as read_trc
    from ._io import read_vicon_csv as read_vicon_csv
    from ._io import table_from_simulation as table_from_simulation
    from ._io import write_c3d as write_c3d
    from ._io import write_optitrack_csv as write_optitrack_csv
    from ._io import write_points_csv as write_points_csv
    from ._io import write_points_per_epoch as write_points_per_epoch
    from ._io import write_qualisys_6d_tsv as write_qualisys_6d_tsv
    from ._io import write_qualisys_tsv as write_qualisys_tsv
    from ._io import write_simulated_run as write_simulated_run
    from ._io import write_tracker_csv as write_tracker_csv
    from ._io import write_trc as write_trc
    from ._io import write_vicon_csv as write_vicon_csv

__all__ = [
    *_IO_NAMES,
    "COVARIANCE_UNIT",
    "COVERAGE_FACTOR",
    "FLAG_BASE_DEGENERATE",
    "FLAG_BASE_GATE",
    "FLAG_BASE_NOT_CONVERGED",
    "FLAG_BASE_NO_X_TARGET",
    "FLAG_BASE_TOO_FEW",
    "FLAG_BASE_UNCHECKED",
    "FLAG_PLATFORM_DEGENERATE",
    "FLAG_PLATFORM_GATE",
    "FLAG_PLATFORM_NOT_CONVERGED",
    "FLAG_PLATFORM_NO_X_TARGET",
    "FLAG_PLATFORM_TOO_FEW",
    "FLAG_PLATFORM_UNCHECKED",
    "FLAG_REASONS",
    "INSTRUMENT_FLAG_REASONS",
    "INVALID_FLAGS",
    "POSE_UNIT",
    "REFINEMENT_GROUP",
    "RUN_PARTS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "SUSPECT_FLAGS",
    "AlignmentWarning",
    "Campaign",
    "CampaignBusyError",
    "CampaignBusyWarning",
    "CampaignError",
    "Circle3D",
    "CircleFits",
    "PoseErrorSeries",
    "GeometryError",
    "GroupData",
    "IngestError",
    "TruncatedFileError",
    "InstrumentModel",
    "InstrumentPoses",
    "MetrologyError",
    "PoseOptions",
    "PoseSeries",
    "RefinementStep",
    "RunData",
    "RunWrite",
    "QUIET_WAIT_S",
    "CheckResult",
    "UpgradeResult",
    "check_campaign",
    "pack_campaign",
    "upgrade_campaign",
    "walk_campaign",
    "campaign_write_lock",
    "circle_sensitivity",
    "commanded_at",
    "compute_pose_errors",
    "derive_poses",
    "estimate_clock_offset",
    "expanded_uncertainty",
    "fit_circles",
    "instrument_from_assumption",
    "MIN_REGISTRATION_FRAMES",
    "Registration",
    "register_to_robot",
    "parse_alignment",
    "pose_series_from_bodies",
    "poses_from_targets",
    "refinement_history",
    "residual_gate",
    "select_body",
    "set_wait_policy",
]
