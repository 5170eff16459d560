"""Trajectory value object and the pose CSV format (``time_s,x_mm,...,gamma_deg``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from metro.core import POSE_COLUMNS, atomic_path, read_input

from ._exceptions import TrajectoryError

TRAJECTORY_COLUMNS: tuple[str, ...] = ("time_s", *POSE_COLUMNS)

_CSV_BLOCK_ROWS = 8192  # rows formatted per call of Trajectory.to_csv (~1 MB of text)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A time series of platform poses.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
        Strictly increasing sample times in seconds.
    poses : numpy.ndarray, shape (N, 6)
        Poses in the project convention (mm, deg).
    """

    time_s: np.ndarray
    poses: np.ndarray

    def __post_init__(self) -> None:
        time_s = np.asarray(self.time_s, dtype=float).reshape(-1)
        poses = np.asarray(self.poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 6 or poses.shape[0] != time_s.shape[0]:
            raise TrajectoryError(
                f"trajectory: expected time_s (N,) and poses (N, 6), got {time_s.shape} "
                f"and {poses.shape}")
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "poses", poses)

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @classmethod
    def from_csv(cls, path: str | Path) -> Trajectory:
        """Read a trajectory CSV with columns ``time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg``.

        Extra columns (leg lengths, for instance) are ignored. Errors name the file,
        the line and the column.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Trajectory
        """
        import pandas as pd  # lazy: pandas costs ~0.7 s of `metro --help`

        path = Path(path)
        try:
            source = read_input(path)  # the one read of the file (its hash comes from these bytes)
            frame = pd.read_csv(source.stream(), comment="#", skipinitialspace=True)
        except FileNotFoundError:
            raise TrajectoryError(f"{path}: no such file") from None
        except IsADirectoryError:
            raise TrajectoryError(f"{path}: is a directory, not a trajectory CSV") from None
        except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            raise TrajectoryError(f"{path}: not a readable CSV ({exc})".splitlines()[0]) from None
        frame.columns = [str(c).strip() for c in frame.columns]
        missing = [c for c in TRAJECTORY_COLUMNS if c not in frame.columns]
        if missing:
            raise TrajectoryError(f"{path}: missing column(s) {', '.join(missing)}; "
                                  f"expected {','.join(TRAJECTORY_COLUMNS)}")
        if frame.empty:
            raise TrajectoryError(f"{path}: no data rows")
        # Header is line 1, so data row k (0-based) is line k + 2 (comments aside).
        values = np.empty((len(frame), len(TRAJECTORY_COLUMNS)))
        for j, col in enumerate(TRAJECTORY_COLUMNS):
            numeric = pd.to_numeric(frame[col], errors="coerce").to_numpy(dtype=float)
            bad = ~np.isfinite(numeric)
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise TrajectoryError(
                    f"{path}: line {row + 2}, column {col}: not a finite number "
                    f"({frame[col].iloc[row]!r})")
            values[:, j] = numeric
        time_s = values[:, 0]
        steps = np.diff(time_s)
        if np.any(steps <= 0):
            row = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise TrajectoryError(f"{path}: line {row + 2}, column time_s: time does not "
                                  f"increase ({time_s[row - 1]} then {time_s[row]})")
        return cls(time_s=time_s, poses=values[:, 1:])

    def to_csv(self, path: str | Path, extra: dict[str, np.ndarray] | None = None) -> None:
        """Write the trajectory CSV atomically.

        Parameters
        ----------
        path : str or Path
        extra : dict of str to numpy.ndarray, optional
            Extra columns appended after the pose columns (for instance leg lengths
            ``l1_mm`` ... ``l6_mm``), each of shape (N,).

        Notes
        -----
        Every value is written ``%.9g``; a non-finite value as ``nan`` / ``inf``.  Blocks
        of rows are formatted by one ``%`` of a repeated row format over the block's
        values as Python floats: the text of ``numpy.savetxt`` (a format call per row,
        1.3x the CPU) and of pandas' ``to_csv`` with that float format (a call per value,
        ~4x).
        """
        columns = [*TRAJECTORY_COLUMNS, *(extra or {})]
        table = np.column_stack([self.time_s, self.poses,
                                 *(np.asarray(c, dtype=float).reshape(-1) for c in (extra or {}).values())])
        row = ",".join(["%.9g"] * len(columns)) + "\n"
        with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as handle:
            handle.write(",".join(columns) + "\n")
            for start in range(0, len(table), _CSV_BLOCK_ROWS):
                block = table[start:start + _CSV_BLOCK_ROWS]
                handle.write((row * len(block)) % tuple(block.ravel().tolist()))
