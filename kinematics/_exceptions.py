"""Exceptions and warnings of the kinematics package (all derive from :class:`core.MetroError`)."""

from __future__ import annotations

from metro.core import MetroError


class KinematicsError(MetroError):
    """A robot description, error set, trajectory or kinematic query is invalid."""


class RobotDescriptionError(KinematicsError):
    """A robot description (TOML) is missing a field or holds invalid values."""


class TrajectoryError(KinematicsError):
    """A trajectory file or array is malformed or leaves the workspace."""


class CalibrationError(KinematicsError):
    """Calibration input is inconsistent or the identification failed."""


class SingularityWarning(UserWarning):
    """Poses close to a singular configuration (ill-conditioned Jacobian)."""
