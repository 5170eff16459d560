"""Photogrammetry readers and writers, circle fits, frames, pose series with uncertainty, campaign HDF5.

No workflow lives here: reading files into a campaign run is :mod:`workflows`.
"""

from ._campaign import (
    COVARIANCE_UNIT,
    POSE_UNIT,
    RUN_PARTS,
    SCHEMA,
    SCHEMA_VERSION,
    Campaign,
    GroupData,
    RunData,
)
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
from ._io import *  # noqa: F403 - the readers/writers API is owned by metrology/_io
from ._io import __all__ as _io_all
from ._lock import CampaignBusyError, CampaignBusyWarning, campaign_write_lock, set_wait_policy
from ._pose import FLAG_REASONS, INVALID_FLAGS, SUSPECT_FLAGS, PoseOptions, PoseSeries, derive_poses
from ._refinement import REFINEMENT_GROUP, RefinementStep, refinement_history
from ._registration import MIN_REGISTRATION_FRAMES, Registration, register_to_robot
from ._uncertainty import COVERAGE_FACTOR, InstrumentModel, expanded_uncertainty, instrument_from_assumption

__all__ = [
    *_io_all,
    "COVARIANCE_UNIT",
    "COVERAGE_FACTOR",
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
