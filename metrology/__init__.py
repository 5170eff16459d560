"""Photogrammetry ingest, circle fits, frames, pose series with uncertainty, campaign HDF5."""

from ._errors import CampaignError, GeometryError, IngestError, MetrologyError
from ._io import *  # noqa: F403 - the I/O subpackage defines its public names in __all__
from ._io import __all__ as _io_all

__all__ = [
    "CampaignError",
    "GeometryError",
    "IngestError",
    "MetrologyError",
    *_io_all,
]
