"""Photogrammetry ingest, circle fits, frames, pose series with uncertainty, campaign HDF5."""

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
from ._commands import AlignmentWarning, ErrorSeries
from ._errors import CampaignError, GeometryError, IngestError, MetrologyError
from ._io import *  # noqa: F403 - the readers/writers API is owned by metrology/_io
from ._io import __all__ as _io_all
from ._pose import FLAG_REASONS, INVALID_FLAGS, SUSPECT_FLAGS, PoseSeries, derive_poses

__all__ = [
    *_io_all,
    "COVARIANCE_UNIT",
    "FLAG_REASONS",
    "INVALID_FLAGS",
    "POSE_UNIT",
    "RUN_PARTS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "SUSPECT_FLAGS",
    "AlignmentWarning",
    "Campaign",
    "CampaignError",
    "ErrorSeries",
    "GeometryError",
    "GroupData",
    "IngestError",
    "MetrologyError",
    "PoseSeries",
    "RunData",
    "derive_poses",
]
