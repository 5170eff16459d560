"""The canonical target table every reader produces and every later step consumes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .._errors import IngestError

TARGET_COLUMNS: tuple[str, ...] = (
    "frame", "time_s", "target_id", "x_mm", "y_mm", "z_mm", "sigma_x_mm", "sigma_y_mm", "sigma_z_mm",
)
XYZ_COLUMNS: tuple[str, ...] = ("x_mm", "y_mm", "z_mm")
SIGMA_COLUMNS: tuple[str, ...] = ("sigma_x_mm", "sigma_y_mm", "sigma_z_mm")


@dataclass(frozen=True)
class TargetArrays:
    """Dense per-frame arrays of a :class:`TargetTable` for a chosen list of target IDs.

    Attributes
    ----------
    frame : numpy.ndarray, shape (F,), int64
        Frame numbers, increasing.
    time_s : numpy.ndarray, shape (F,)
        Frame times in seconds.
    xyz_mm : numpy.ndarray, shape (F, n, 3)
        Coordinates of the ``n`` requested targets; NaN where a target is missing.
    sigma_mm : numpy.ndarray, shape (F, n, 3)
        Per-coordinate standard uncertainties; NaN where missing or not exported.
    """

    frame: np.ndarray
    time_s: np.ndarray
    xyz_mm: np.ndarray
    sigma_mm: np.ndarray

    def __iter__(self):
        """Unpack as ``frame, time_s, xyz_mm, sigma_mm``."""
        return iter((self.frame, self.time_s, self.xyz_mm, self.sigma_mm))


@dataclass(frozen=True, eq=False)
class TargetTable:
    """Target coordinates in long form: one row per target per frame.

    Attributes
    ----------
    data : pandas.DataFrame
        Columns ``frame`` (int64), ``time_s`` (float64), ``target_id`` (str),
        ``x_mm, y_mm, z_mm`` (float64) and ``sigma_x_mm, sigma_y_mm, sigma_z_mm``
        (float64, NaN when the export has none), sorted by frame. Missing or
        occluded targets are absent rows, never zeros or NaN coordinates.
    source : list of str
        The files the table was read from.
    format : str
        The reader that produced it (``points``, ``c3d``, ...).
    warnings : list of str
        Per-frame problems found while reading, with counts.
    """

    data: pd.DataFrame
    source: list[str] = field(default_factory=list)
    format: str = ""
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        missing = [c for c in TARGET_COLUMNS if c not in self.data.columns]
        if missing:
            raise IngestError(f"target table: missing column(s) {', '.join(missing)}")

    def __len__(self) -> int:
        return len(self.data)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_arrays(
        cls,
        frame: ArrayLike,
        time_s: ArrayLike,
        target_ids: Sequence[str],
        xyz_mm: ArrayLike,
        sigma_mm: ArrayLike | None = None,
        visible: ArrayLike | None = None,
        *,
        source: Sequence[str | Path] = (),
        format: str = "arrays",
        warnings: Sequence[str] = (),
    ) -> TargetTable:
        """Build a table from dense per-frame arrays.

        Parameters
        ----------
        frame : array_like, shape (F,)
            Frame numbers.
        time_s : array_like, shape (F,)
            Frame times in seconds.
        target_ids : sequence of str, length n
            Target IDs, one per column of ``xyz_mm``.
        xyz_mm : array_like, shape (F, n, 3)
            Coordinates in mm; non-finite entries are treated as missing.
        sigma_mm : array_like, shape (F, n, 3) or (F, n) or None
            Per-coordinate standard uncertainties (a (F, n) array applies to all
            three axes); None gives NaN sigmas.
        visible : array_like of bool, shape (F, n) or None
            False drops the target in that frame; None keeps every finite entry.
        source, format, warnings
            Stored on the table.

        Returns
        -------
        TargetTable
        """
        frame = np.asarray(frame, dtype=np.int64).reshape(-1)
        time_s = np.asarray(time_s, dtype=float).reshape(-1)
        ids = [str(t) for t in target_ids]
        xyz_mm = np.asarray(xyz_mm, dtype=float)
        n_frames, n_ids = frame.shape[0], len(ids)
        if time_s.shape != frame.shape or xyz_mm.shape != (n_frames, n_ids, 3):
            raise IngestError(
                f"target arrays: expected frame (F,), time_s (F,), xyz_mm (F, {n_ids}, 3); got "
                f"{frame.shape}, {time_s.shape}, {xyz_mm.shape}")
        if sigma_mm is None:
            sigma = np.full_like(xyz_mm, np.nan)
        else:
            sigma = np.asarray(sigma_mm, dtype=float)
            if sigma.shape == (n_frames, n_ids):
                sigma = np.repeat(sigma[:, :, None], 3, axis=2)
            if sigma.shape != xyz_mm.shape:
                raise IngestError(f"target arrays: sigma_mm shape {sigma.shape} does not match "
                                  f"xyz_mm {xyz_mm.shape}")
        keep = np.isfinite(xyz_mm).all(axis=2)  # -> (F, n)
        if visible is not None:
            visible = np.asarray(visible, dtype=bool)
            if visible.shape != (n_frames, n_ids):
                raise IngestError(f"target arrays: visible shape {visible.shape} != {(n_frames, n_ids)}")
            keep &= visible
        frame_index, id_index = np.nonzero(keep)  # row-major: sorted by frame, then layout order
        points = xyz_mm[frame_index, id_index]  # -> (rows, 3)
        sigmas = sigma[frame_index, id_index]  # -> (rows, 3)
        id_values = np.asarray(ids, dtype=object)[id_index]
        data = pd.DataFrame({
            "frame": frame[frame_index],
            "time_s": time_s[frame_index],
            "target_id": pd.array(id_values, dtype="str") if len(id_values) else pd.array([], dtype="str"),
            "x_mm": points[:, 0], "y_mm": points[:, 1], "z_mm": points[:, 2],
            "sigma_x_mm": sigmas[:, 0], "sigma_y_mm": sigmas[:, 1], "sigma_z_mm": sigmas[:, 2],
        })
        return cls(data=data, source=[str(s) for s in source], format=format, warnings=list(warnings))

    # ------------------------------------------------------------------ views
    @property
    def target_ids(self) -> list[str]:
        """Distinct target IDs in order of first appearance."""
        return [str(t) for t in pd.unique(self.data["target_id"])]

    @property
    def frames(self) -> np.ndarray:
        """Distinct frame numbers, shape (F,), increasing."""
        return np.unique(self.data["frame"].to_numpy(dtype=np.int64))

    @property
    def has_sigma(self) -> bool:
        """True when at least one row carries an exported sigma."""
        return bool(np.isfinite(self.data[list(SIGMA_COLUMNS)].to_numpy(dtype=float)).any())

    def as_arrays(self, ids: Sequence[str] | None = None) -> TargetArrays:
        """Dense per-frame arrays for the given target IDs.

        Vectorised (one ``searchsorted`` per key, one scatter): no per-frame loop.

        Parameters
        ----------
        ids : sequence of str or None
            Target IDs in the wanted order; None uses :attr:`target_ids`. IDs absent
            from the table give all-NaN columns.

        Returns
        -------
        TargetArrays
            ``frame (F,)``, ``time_s (F,)``, ``xyz_mm (F, n, 3)`` with NaN where
            missing, ``sigma_mm (F, n, 3)``; unpacks as a 4-tuple.
        """
        ids = self.target_ids if ids is None else [str(t) for t in ids]
        data = self.data
        frame_col = data["frame"].to_numpy(dtype=np.int64)
        frames, first_row, frame_index = np.unique(frame_col, return_index=True, return_inverse=True)
        time_s = data["time_s"].to_numpy(dtype=float)[first_row]
        codes = _id_codes(data["target_id"], ids)  # -> (rows,), -1 for IDs not requested
        keep = codes >= 0
        xyz = np.full((frames.shape[0], len(ids), 3), np.nan)
        sigma = np.full_like(xyz, np.nan)
        rows_f, rows_t = frame_index[keep], codes[keep]
        xyz[rows_f, rows_t] = data[list(XYZ_COLUMNS)].to_numpy(dtype=float)[keep]
        sigma[rows_f, rows_t] = data[list(SIGMA_COLUMNS)].to_numpy(dtype=float)[keep]
        return TargetArrays(frame=frames, time_s=time_s, xyz_mm=xyz, sigma_mm=sigma)

    def select(self, ids: Sequence[str]) -> TargetTable:
        """Restrict the table to the given target IDs (same source, format, warnings)."""
        mask = self.data["target_id"].isin([str(t) for t in ids]).to_numpy()
        return TargetTable(self.data.loc[mask].reset_index(drop=True), list(self.source), self.format,
                           list(self.warnings))


def _id_codes(target_id: pd.Series, ids: Sequence[str]) -> np.ndarray:
    """Index of each row's ID in ``ids`` (-1 when not listed), shape (rows,), vectorised."""
    row_codes, uniques = pd.factorize(target_id, use_na_sentinel=True)
    lookup = np.append(pd.Index(list(ids), dtype=object).get_indexer(np.asarray(uniques, dtype=object)), -1)
    return lookup[row_codes].astype(np.int64)  # sentinel -1 indexes the appended -1


def empty_frame() -> pd.DataFrame:
    """Return an empty frame with the canonical columns and dtypes."""
    return pd.DataFrame({
        "frame": np.empty(0, np.int64), "time_s": np.empty(0), "target_id": pd.array([], dtype="str"),
        **{c: np.empty(0) for c in (*XYZ_COLUMNS, *SIGMA_COLUMNS)},
    })
