"""The base layer every metro package builds on (stdlib, numpy and scipy only).

Errors (:class:`MetroError`), atomic outputs, the installed version, the one pose
convention (``x, y, z`` mm, ``alpha, beta, gamma`` deg, ``R = Rz(gamma) Ry(beta)
Rx(alpha)``), file SHA-256, rigid fits and UTC timestamps: one implementation each.

>>> import numpy as np
>>> from metro.core import matrices_from_poses, poses_from_matrices
>>> p = np.array([[1.0, 2.0, 3.0, 4.0, -5.0, 6.0]])
>>> bool(np.allclose(poses_from_matrices(matrices_from_poses(p)), p))
True
"""

from ._atomic import (
    OutputError,
    atomic_directory,
    atomic_path,
    committed_outputs,
    interrupt_noted,
    interrupts_deferred,
    is_disk_full,
    note_interrupt,
    output_path,
    refuse_output_onto_input,
    remove_stale_temporaries,
)
from ._exceptions import MetroError
from ._hashing import file_sha256
from ._inputs import InputFile, open_input, read_input
from ._kinds import KINDS_BY_SUFFIX, check_output, file_kind
from ._lazy import lazy_exports
from ._poses import (
    POSE_COLUMNS,
    POSE_UNIT_ATTR,
    POSE_UNITS,
    euler_deg_from_matrices,
    euler_rate_matrices,
    matrices_from_poses,
    poses_from_matrices,
    rotation_matrices,
)
from ._rigid import RigidFit, kabsch
from ._time import UTC_FORMAT, utc_timestamp
from ._version import software_version

__all__ = [
    "OutputError",
    "committed_outputs",
    "interrupt_noted",
    "interrupts_deferred",
    "note_interrupt",
    "output_path",
    "refuse_output_onto_input",
    "remove_stale_temporaries",
    "POSE_COLUMNS",
    "POSE_UNITS",
    "POSE_UNIT_ATTR",
    "UTC_FORMAT",
    "MetroError",
    "RigidFit",
    "atomic_directory",
    "atomic_path",
    "is_disk_full",
    "euler_deg_from_matrices",
    "euler_rate_matrices",
    "file_sha256",
    "InputFile",
    "open_input",
    "read_input",
    "kabsch",
    "KINDS_BY_SUFFIX",
    "check_output",
    "file_kind",
    "lazy_exports",
    "matrices_from_poses",
    "poses_from_matrices",
    "rotation_matrices",
    "software_version",
    "utc_timestamp",
]
