"""Domain errors of the metrology package.

Every error derives from :class:`core.MetroError`, so the CLI shows it as a
one-line ``Error: ...``; messages name the file, line, column or field at fault.
"""

from __future__ import annotations

from metro.core import MetroError


class MetrologyError(MetroError):
    """Base class of every error raised by :mod:`metrology`."""


class IngestError(MetrologyError):
    """A measurement export cannot be read: malformed, truncated, inconsistent or implausible."""


class GeometryError(MetrologyError):
    """A geometric construction is degenerate (too few points, collinear points, ...)."""


class CampaignError(MetrologyError):
    """A campaign HDF5 file is missing, malformed, of an unknown schema, or lacks a run."""


class TruncatedFileError(IngestError):
    """An export holds fewer frames than its header declares (a cut file), and was not read.

    Attributes
    ----------
    path : str
    field : str
        The header field that declares the length (``NO_OF_FRAMES``, ``NumFrames`` ...).
    declared, found : int
        Frames the header declares and frames the file holds.
    reason : str
        The message without the hint on how to accept the file (a caller adds its own).
    """

    def __init__(self, message: str, *, path: str, field: str, declared: int, found: int,
                 reason: str = "") -> None:
        super().__init__(message)
        self.path, self.field, self.declared, self.found = path, field, declared, found
        self.reason = reason or message
