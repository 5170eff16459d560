"""Readers and writers of photogrammetry target exports, and the canonical target table.

Entry points: :func:`read_targets` (any format, auto-detected), :func:`detect_format`,
one ``read_*`` / ``write_*`` pair per format, :func:`assign_target_ids` for uncoded
targets and :func:`write_simulated_run` for simulator output. Layouts and detection
rules: docs/formats.md.
"""

from ._c3d import read_c3d, write_c3d
from ._detect import FORMATS, POSE_FORMATS, TARGET_FORMATS, detect_format, read_instrument_poses, read_targets
from ._epochs import read_points_per_epoch, write_points_per_epoch
from ._optitrack import read_optitrack_csv, read_optitrack_poses, write_optitrack_csv
from ._points import read_points, write_points_csv
from ._qualisys import read_qualisys_6d_tsv, read_qualisys_tsv, write_qualisys_6d_tsv, write_qualisys_tsv
from ._simfiles import (
    ALL_FORMATS,
    BASE_BODY,
    EXPORT_NAMES,
    PLATFORM_BODY,
    bodies_from_simulation,
    table_from_simulation,
    write_simulated_run,
)
from ._source import opened as open_export
from ._table import SAMPLE_TYPES, TARGET_COLUMNS, TargetArrays, TargetTable
from ._tracker import read_tracker_commands, read_tracker_csv, read_tracker_poses, write_tracker_csv
from ._trc import read_trc, write_trc
from ._uncoded import assign_target_ids
from ._vicon import read_vicon_csv, write_vicon_csv

__all__ = [
    "ALL_FORMATS",
    "BASE_BODY",
    "EXPORT_NAMES",
    "FORMATS",
    "PLATFORM_BODY",
    "POSE_FORMATS",
    "TARGET_FORMATS",
    "SAMPLE_TYPES",
    "TARGET_COLUMNS",
    "TargetArrays",
    "TargetTable",
    "assign_target_ids",
    "bodies_from_simulation",
    "detect_format",
    "open_export",
    "read_c3d",
    "read_instrument_poses",
    "read_optitrack_csv",
    "read_optitrack_poses",
    "read_points",
    "read_points_per_epoch",
    "read_qualisys_6d_tsv",
    "read_qualisys_tsv",
    "read_targets",
    "read_tracker_commands",
    "read_tracker_csv",
    "read_tracker_poses",
    "read_trc",
    "read_vicon_csv",
    "table_from_simulation",
    "write_c3d",
    "write_optitrack_csv",
    "write_points_csv",
    "write_points_per_epoch",
    "write_qualisys_6d_tsv",
    "write_qualisys_tsv",
    "write_tracker_csv",
    "write_trc",
    "write_simulated_run",
    "write_vicon_csv",
]
