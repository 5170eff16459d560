"""Readers and writers of photogrammetry target exports, and the canonical target table."""

from ._points import read_points, write_points_csv
from ._table import TARGET_COLUMNS, TargetArrays, TargetTable

__all__ = [
    "TARGET_COLUMNS",
    "TargetArrays",
    "TargetTable",
    "read_points",
    "write_points_csv",
]
