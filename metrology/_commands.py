"""Commanded trajectories against measured poses: clock alignment and pose errors."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class AlignmentWarning(UserWarning):
    """A clock offset was estimated from the data (it also absorbs real dynamic lag)."""


@dataclass(frozen=True, eq=False)
class ErrorSeries:
    """Pose error ``measured - commanded`` per measured frame.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (F,)
        Measurement times in seconds (measurement clock).
    commanded : numpy.ndarray, shape (F, 6)
        Commanded poses interpolated at ``time_s + offset_s`` (NaN outside the span).
    measured : numpy.ndarray, shape (F, 6)
        Measured poses (mm, deg).
    error : numpy.ndarray, shape (F, 6)
        ``measured - commanded`` per DOF (angles as plain differences, deg).
    valid : numpy.ndarray, shape (F,), bool
        Inside the commanded span and a valid measured pose.
    alignment : str
        ``"shared-clock"``, ``"xcorr"`` or ``"offset"``.
    offset_s : float
        Commanded-clock time minus measurement-clock time for the same instant.
    frame : numpy.ndarray, shape (F,), int64, or None
        Measured frame numbers, when known.
    notes : list of str
        Warnings raised while aligning (for instance the xcorr caveat).
    """

    time_s: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    error: np.ndarray
    valid: np.ndarray
    alignment: str = "shared-clock"
    offset_s: float = 0.0
    frame: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "time_s", np.asarray(self.time_s, dtype=float).reshape(-1))
        n = self.time_s.shape[0]
        for name in ("commanded", "measured", "error"):
            set_(self, name, np.asarray(getattr(self, name), dtype=float).reshape(n, 6))
        set_(self, "valid", np.asarray(self.valid, dtype=bool).reshape(n))
        if self.frame is not None:
            set_(self, "frame", np.asarray(self.frame, dtype=np.int64).reshape(n))

    def __len__(self) -> int:
        return int(self.time_s.shape[0])
