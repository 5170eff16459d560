"""The canonical target table every reader produces and every later step consumes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .._exceptions import IngestError

TARGET_COLUMNS: tuple[str, ...] = (
    "frame", "time_s", "target_id", "x_mm", "y_mm", "z_mm", "sigma_x_mm", "sigma_y_mm", "sigma_z_mm",
)
XYZ_COLUMNS: tuple[str, ...] = ("x_mm", "y_mm", "z_mm")
SIGMA_COLUMNS: tuple[str, ...] = ("sigma_x_mm", "sigma_y_mm", "sigma_z_mm")
#: codes of the optional per-row ``sample_type`` column (exports that state how each sample was
#: obtained, e.g. QTM's Type columns); 255: the export states no type for that sample
SAMPLE_TYPES: dict[int, str] = {0: "measured", 1: "gap-filled", 2: "virtual", 3: "edited", 255: "not stated"}
MEASURED, TYPE_NOT_STATED = 0, 255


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
    metadata : dict
        JSON-serialisable facts of the export a workflow may store with the run:
        ambient ``conditions`` (temperature, pressure, humidity), instrument ``events``,
        capture ``time_stamp``, the reflector, the uncertainty assumption ...
    """

    data: pd.DataFrame
    source: list[str] = field(default_factory=list)
    format: str = ""
    warnings: list[str] = field(default_factory=list)
    # (columns key, id codes (rows,), id uniques, frame index (rows,), frames (F,), first row (F,))
    # computed by the readers' validation and reused by as_arrays; ignored once the target_id or
    # frame column was replaced (see index_key).
    _index: tuple | None = field(default=None, repr=False, compare=False)
    metadata: dict = field(default_factory=dict, compare=False)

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
        if len(set(ids)) != len(ids):
            raise IngestError(f"target arrays: duplicate target IDs in {ids}")
        xyz_mm = np.asarray(xyz_mm, dtype=float)
        n_frames, n_ids = frame.shape[0], len(ids)
        if time_s.shape != frame.shape or xyz_mm.shape != (n_frames, n_ids, 3):
            raise IngestError(
                f"target arrays: expected frame (F,), time_s (F,), xyz_mm (F, {n_ids}, 3); got "
                f"{frame.shape}, {time_s.shape}, {xyz_mm.shape}")
        sigma = None
        if sigma_mm is not None:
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
        flat_xyz = xyz_mm.reshape(-1, 3)  # -> (F n, 3), row-major: by frame, then in ids order
        flat_sigma = None if sigma is None else sigma.reshape(-1, 3)
        if keep.all():
            flat_index = None
            frame_index = np.repeat(np.arange(n_frames), n_ids)
            id_index = np.tile(np.arange(n_ids), n_frames)
            points, sigmas = flat_xyz, flat_sigma
        else:
            flat_index = np.flatnonzero(keep.ravel())
            frame_index, id_index = np.divmod(flat_index, n_ids)
            points = flat_xyz[flat_index]  # -> (rows, 3)
            sigmas = None if flat_sigma is None else flat_sigma[flat_index]
        # (rows, 3) buffers with the columns as views, as the readers' tables (build_table):
        # copied once where they would still be views of the caller's arrays
        xyz_rows = points.copy() if flat_index is None else points
        if sigmas is None:
            sigma_rows = np.full((points.shape[0], 3), np.nan)
        else:
            sigma_rows = sigmas.copy() if flat_index is None else sigmas
        # Categorical -> str is far cheaper than building one Python string per row.
        id_column = pd.Series(pd.Categorical.from_codes(id_index, categories=ids)).astype("str")
        data = pd.DataFrame({
            "frame": frame[frame_index],
            "time_s": time_s[frame_index],
            "target_id": id_column,
            "x_mm": xyz_rows[:, 0], "y_mm": xyz_rows[:, 1], "z_mm": xyz_rows[:, 2],
            "sigma_x_mm": sigma_rows[:, 0], "sigma_y_mm": sigma_rows[:, 1], "sigma_z_mm": sigma_rows[:, 2],
        }, copy=False)
        index = None
        if frame_index.shape[0] and np.all(frame[1:] > frame[:-1]):
            frames, first_row, row_frame = frame_runs(data["frame"].to_numpy())
            index = (index_key(data), id_index, np.asarray(ids, dtype=object), row_frame, frames, first_row)
        return cls(data=data, source=[str(s) for s in source], format=format, warnings=list(warnings),
                   _index=index)

    # ------------------------------------------------------------------ views
    @property
    def target_ids(self) -> list[str]:
        """Distinct target IDs in order of first appearance."""
        if self._index_valid():  # the cached per-row codes: distinct integers, not strings
            codes, uniques = self._index[1], self._index[2]
            return [str(uniques[c]) for c in pd.unique(codes) if c >= 0]
        return [str(t) for t in pd.unique(self.data["target_id"])]

    @property
    def frames(self) -> np.ndarray:
        """Distinct frame numbers, shape (F,), increasing."""
        if self._index_valid():
            return self._index[4].copy()
        return np.unique(self.data["frame"].to_numpy(dtype=np.int64))

    def _index_valid(self) -> bool:
        """Whether the cached row index still describes ``data`` (same column buffers)."""
        return self._index is not None and _same_key(self._index[0], index_key(self.data))

    @property
    def has_sigma(self) -> bool:
        """True when at least one row carries an exported sigma."""
        return bool(np.isfinite(self.data[list(SIGMA_COLUMNS)].to_numpy(dtype=float)).any())

    def as_arrays(self, ids: Sequence[str] | None = None) -> TargetArrays:
        """Dense per-frame arrays for the given target IDs.

        Vectorised: a reshape when every frame lists the IDs in one order (the
        usual export), one scatter otherwise; no per-frame loop.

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
        frame, time_s, xyz, sigma = self._dense(ids, components_first=False)
        return TargetArrays(frame=frame, time_s=time_s, xyz_mm=xyz, sigma_mm=sigma)

    def _dense(self, ids: Sequence[str] | None, components_first: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``frame, time_s, xyz, sigma``; xyz/sigma (F, n, 3), or (3, n, F) when ``components_first``.

        The component layout is the one the pose code computes in (frame axis last);
        building it directly saves a transposing pass over the dense arrays.
        """
        frames, time_s, codes, frame_index, xyz_columns, sigma_columns, n_ids = self._requested_rows(ids)
        n_frames = frames.shape[0]
        shape = (3, n_ids, n_frames) if components_first else (n_frames, n_ids, 3)
        layout = _regular_layout(codes, n_frames, n_ids)
        if layout is not None:
            # Every frame lists the requested targets in one fixed order: a reshape, no scatter.
            slot = slice(None) if np.array_equal(layout, np.arange(n_ids)) else layout
            xyz = np.empty(shape)
            sigma = np.empty(shape)
            for axis in range(3):
                if components_first:
                    xyz[axis, slot] = xyz_columns[axis].reshape(n_frames, n_ids).T
                    sigma[axis, slot] = sigma_columns[axis].reshape(n_frames, n_ids).T
                else:
                    xyz[:, slot, axis] = xyz_columns[axis].reshape(n_frames, n_ids)
                    sigma[:, slot, axis] = sigma_columns[axis].reshape(n_frames, n_ids)
            return frames, time_s, xyz, sigma
        xyz = np.full(shape, np.nan)
        sigma = np.full(shape, np.nan)
        for axis in range(3):
            if components_first:
                xyz[axis, codes, frame_index] = xyz_columns[axis]
                sigma[axis, codes, frame_index] = sigma_columns[axis]
            else:
                xyz[frame_index, codes, axis] = xyz_columns[axis]
                sigma[frame_index, codes, axis] = sigma_columns[axis]
        return frames, time_s, xyz, sigma

    def _frame_columns(self, ids: Sequence[str]) -> tuple[np.ndarray, np.ndarray, list, list]:
        """``frame, time_s, xyz, sigma``; xyz/sigma: three (F, n) arrays each, one per coordinate.

        Views of the table's own columns when every frame lists ``ids`` in their order (the
        usual export: no dense copy of the run; the pose code gathers its blocks from
        them), else the columns of :meth:`_dense`'s arrays.
        """
        frames, time_s, codes, _, xyz_columns, sigma_columns, n_ids = self._requested_rows(ids)
        n_frames = frames.shape[0]
        layout = _regular_layout(codes, n_frames, n_ids)
        if layout is not None and np.array_equal(layout, np.arange(n_ids)):
            return (frames, time_s, [column.reshape(n_frames, n_ids) for column in xyz_columns],
                    [column.reshape(n_frames, n_ids) for column in sigma_columns])
        frames, time_s, xyz, sigma = self._dense(ids, components_first=True)
        return frames, time_s, [xyz[axis].T for axis in range(3)], [sigma[axis].T for axis in range(3)]

    def _requested_rows(self, ids: Sequence[str] | None) -> tuple:
        """Frames, their times, and the rows of ``ids``: codes, frame index, xyz and sigma columns, n."""
        ids = self.target_ids if ids is None else [str(t) for t in ids]
        data = self.data
        row_codes, uniques, frame_index, frames, first_row = self._row_index()
        time_s = data["time_s"].to_numpy(dtype=float)[first_row]
        wanted = pd.Index(list(ids), dtype=object)
        lookup = np.append(wanted.get_indexer(np.asarray(uniques, dtype=object)), -1)
        codes = lookup[row_codes]  # -> (rows,), -1 for IDs not requested (sentinel -1 -> appended -1)
        keep = codes >= 0
        xyz_columns = [data[name].to_numpy(dtype=float) for name in XYZ_COLUMNS]
        sigma_columns = [data[name].to_numpy(dtype=float) for name in SIGMA_COLUMNS]
        if not keep.all():
            codes, frame_index = codes[keep], frame_index[keep]
            xyz_columns = [column[keep] for column in xyz_columns]
            sigma_columns = [column[keep] for column in sigma_columns]
        return frames, time_s, codes, frame_index, xyz_columns, sigma_columns, len(ids)

    def _row_index(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-row ID codes, ID uniques, per-row frame index, frames, first row of each frame."""
        column = self.data["target_id"]
        if self._index_valid():
            return self._index[1:]
        row_codes, uniques = pd.factorize(column, use_na_sentinel=True)
        frames, first_row, frame_index = frame_runs(self.data["frame"].to_numpy(dtype=np.int64))
        return row_codes, uniques, frame_index, frames, first_row

    @property
    def has_sample_type(self) -> bool:
        """Whether the export stated how each sample was obtained (the ``sample_type`` column)."""
        return "sample_type" in self.data.columns

    def measured_only(self) -> tuple[TargetTable, dict[str, int]]:
        """Keep only the samples the export states as measured (not gap-filled, virtual, edited).

        Returns
        -------
        tuple of (TargetTable, dict of str to int)
            The table of measured samples and the number of samples left out per type
            (:data:`SAMPLE_TYPES` names; samples without a stated type are left out too).

        Raises
        ------
        IngestError
            The table has no ``sample_type`` column (the export states no sample type).
        """
        if not self.has_sample_type:
            where = ", ".join(self.source[:2]) or "the targets"
            raise IngestError(f"{where}: the export states no sample type (no Type columns): measured "
                              "samples cannot be told from gap-filled or virtual ones")
        codes = self.data["sample_type"].to_numpy()
        keep = codes == MEASURED
        counts = np.bincount(codes[~keep], minlength=256)
        excluded = {SAMPLE_TYPES.get(int(c), f"type {int(c)}"): int(counts[c])
                    for c in np.flatnonzero(counts)}
        if keep.all():
            return self, excluded
        return (TargetTable(self.data.loc[keep].reset_index(drop=True), list(self.source), self.format,
                            list(self.warnings), metadata=dict(self.metadata)), excluded)

    def select(self, ids: Sequence[str]) -> TargetTable:
        """Restrict the table to the given target IDs (same source, format, warnings)."""
        mask = self.data["target_id"].isin([str(t) for t in ids]).to_numpy()
        return TargetTable(self.data.loc[mask].reset_index(drop=True), list(self.source), self.format,
                           list(self.warnings), metadata=dict(self.metadata))


def index_key(data: pd.DataFrame) -> tuple:
    """Identity of the ``target_id`` and ``frame`` columns (array objects / buffers) and the row count."""
    frame = data["frame"].to_numpy()
    return data["target_id"].array, frame.__array_interface__["data"][0], len(data)


def _same_key(stored: tuple, current: tuple) -> bool:
    return stored[0] is current[0] and stored[1:] == current[1:]


def interleave(columns: Sequence[np.ndarray]) -> np.ndarray:
    """Three columns as one C-ordered (rows, 3) float64 buffer (the columns' own when they already are).

    Parameters
    ----------
    columns : sequence of 3 numpy.ndarray, shape (rows,)

    Returns
    -------
    numpy.ndarray, shape (rows, 3)
    """
    rows = _interleaved_rows(columns)
    if rows is not None:
        return rows
    out = np.empty((columns[0].shape[0], 3))
    for axis, column in enumerate(columns):
        out[:, axis] = column
    return out


def _interleaved_rows(columns: Sequence[np.ndarray]) -> np.ndarray | None:
    """Return a read-only (rows, 3) view when three float64 columns interleave in one row-major buffer."""
    first = columns[0]
    if first.ndim != 1 or first.dtype != np.float64 or first.strides != (24,):
        return None
    start = first.__array_interface__["data"][0]
    for offset, column in enumerate(columns):
        if (column.dtype != np.float64 or column.shape != first.shape or column.strides != (24,)
                or column.__array_interface__["data"][0] != start + 8 * offset
                or not np.may_share_memory(first, column)):
            return None
    rows = np.lib.stride_tricks.as_strided(first, shape=(first.shape[0], 3), strides=(24, 8), writeable=False)
    return rows


def _regular_layout(codes: np.ndarray, n_frames: int, n_ids: int) -> np.ndarray | None:
    """Return the per-frame order of the requested IDs when every frame holds exactly them in one order."""
    if n_ids == 0 or codes.shape[0] != n_frames * n_ids:
        return None
    block = codes.reshape(n_frames, n_ids)  # -> (F, n)
    first = block[0]
    if first.min() < 0 or np.unique(first).shape[0] != n_ids or not np.all(block == first):
        return None
    return first


def frame_runs(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct frames (F,), the first row of each (F,) and each row's frame index (rows,).

    O(rows) when the rows are sorted by frame (as every reader returns them), a sort otherwise.
    """
    if frame.shape[0] and np.all(frame[1:] >= frame[:-1]):
        starts = np.flatnonzero(np.r_[True, frame[1:] != frame[:-1]])
        frame_index = np.repeat(np.arange(starts.shape[0]), np.diff(np.r_[starts, frame.shape[0]]))
        return frame[starts], starts, frame_index
    frames, first_row, frame_index = np.unique(frame, return_index=True, return_inverse=True)
    return frames, first_row, frame_index


def empty_frame() -> pd.DataFrame:
    """Return an empty frame with the canonical columns and dtypes."""
    return pd.DataFrame({
        "frame": np.empty(0, np.int64), "time_s": np.empty(0), "target_id": pd.array([], dtype="str"),
        **{c: np.empty(0) for c in (*XYZ_COLUMNS, *SIGMA_COLUMNS)},
    })
