"""Exception hierarchy shared by every metro package.

The CLI turns any :class:`MetroError` into a one-line ``Error: ...`` message, so
messages must name the file, line, field or parameter at fault.
"""

from __future__ import annotations


class MetroError(Exception):
    """Base class of every domain error raised by metro."""


class KinematicsError(MetroError):
    """A robot description, error set, trajectory or kinematic query is invalid."""


class RobotDescriptionError(KinematicsError):
    """A robot description (TOML) is missing a field or holds invalid values."""


class TrajectoryError(KinematicsError):
    """A trajectory file or array is malformed or leaves the workspace."""


class SingularityWarning(UserWarning):
    """Poses close to a singular configuration (ill-conditioned Jacobian)."""
