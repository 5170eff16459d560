"""Vectorised validation shared by every reader: one place decides what is fatal and what is a warning.

Fatal (an :class:`~metrology.IngestError` naming file, line or frame, and column):
non-finite coordinates or times, coordinates implausible for the declared unit,
negative or absurd sigmas, duplicate target IDs in one frame, times that are not
strictly increasing with the frame number or differ within one frame.

Warnings (recorded in :attr:`TargetTable.warnings`, frames kept): targets missing
in some frames, frames with fewer than 3 targets of a layout group.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._exceptions import IngestError
from ._sniff import MAX_ID_CHARS
from ._table import TargetTable, _regular_layout, frame_runs, index_key, interleave

#: |coordinate| above this (in mm) is not a photogrammetric measurement in a lab (100 m)
MAX_ABS_COORDINATE_MM = 1e5
#: all targets within a box this small (in mm) means the unit is wrong (metres read as mm)
MIN_SPAN_MM = 1.0
#: a sigma above this (in mm) is not an uncertainty of a target coordinate
MAX_SIGMA_MM = 100.0

#: locate(row, column_key) -> "line 12, column 'X [mm]'" (or "frame 3, point 'B1'" for binary formats)
Locator = Callable[[int, str], str]


def build_table(
    frame: np.ndarray,
    time_s: np.ndarray,
    target_id: pd.Series | np.ndarray | Sequence[str],
    xyz_mm: np.ndarray | Sequence[np.ndarray],
    sigma_mm: np.ndarray | Sequence[np.ndarray] | None,
    *,
    path: Path | str,
    source: Sequence[str | Path],
    format: str,
    locate: Locator,
    unit_note: str,
    warnings: Sequence[str] = (),
    layout_groups: dict[str, list[str]] | None = None,
    sample_type: np.ndarray | None = None,
) -> TargetTable:
    """Validate long-form target rows and assemble a :class:`TargetTable`.

    Parameters
    ----------
    frame : numpy.ndarray, shape (n,), int64
        Frame number of each row, in file order.
    time_s : numpy.ndarray, shape (n,)
        Time of each row in seconds.
    target_id : array_like of str, shape (n,)
        A categorical Series is accepted too (its codes are reused; the table's
        column is ``str`` either way).
    xyz_mm : numpy.ndarray, shape (n, 3), or three arrays of shape (n,)
        Coordinates already converted to mm.
    sigma_mm : numpy.ndarray, shape (n, 3), or three arrays (n,), or None
        Standard uncertainties in mm (NaN allowed: not exported).
    path : Path or str
        File named in messages.
    source : sequence of path
        Stored on the table.
    format : str
        Reader name.
    locate : callable
        ``locate(row, key)`` describes where row ``row`` (file order) and column
        ``key`` (``frame``, ``time``, ``id``, ``x``, ``y``, ``z``, ``sx`` ...) are.
    unit_note : str
        How the length unit was decided (for magnitude messages), e.g. ``"unit mm from the header"``.
    warnings : sequence of str
        Warnings gathered by the reader.
    layout_groups : dict or None
        Group name -> target IDs (``{"base": [...], "platform": [...]}``) for the
        "fewer than 3 targets of a group" warning.
    sample_type : numpy.ndarray of uint8, shape (n,), or None
        Per-row sample type (:data:`SAMPLE_TYPES`) where the export states it; stored as
        the table's ``sample_type`` column.

    Returns
    -------
    TargetTable
    """
    frame = np.asarray(frame, dtype=np.int64)
    time_s = np.asarray(time_s, dtype=float)
    n_rows = frame.shape[0]
    if n_rows == 0:
        raise IngestError(f"{path}: no target rows")
    ids = target_id if isinstance(target_id, pd.Series) else pd.Series(np.asarray(target_id, dtype=object),
                                                                         dtype="str")
    ids = ids.reset_index(drop=True)
    # coordinates and sigmas live interleaved in (rows, 3) buffers, the table's columns are views:
    # the campaign store then takes the buffers as they are (no copies)
    xyz_rows = interleave(_columns(xyz_mm, n_rows))
    sigma_rows = interleave(_columns(sigma_mm, n_rows)) if sigma_mm is not None else None
    if isinstance(ids.dtype, pd.CategoricalDtype):
        id_codes, id_uniques = first_appearance_codes(ids.array)
    else:
        id_codes, id_uniques = pd.factorize(ids, use_na_sentinel=True)
    id_codes, id_uniques, ids = clean_target_ids(id_codes, id_uniques, ids, locate, path)
    _check_ids(id_codes, id_uniques, locate, path)
    if isinstance(ids.dtype, pd.CategoricalDtype):
        ids = ids.astype("str")
    _check_values(time_s, xyz_rows, sigma_rows, locate, path, unit_note)

    regular = _regular_rows(frame, time_s, id_codes, len(id_uniques))
    unsorted = regular is None and bool(np.any(frame[1:] < frame[:-1]))
    order = np.argsort(frame, kind="stable") if unsorted else None
    if order is not None:
        frame, time_s, id_codes = frame[order], time_s[order], id_codes[order]
        ids = ids.take(order).reset_index(drop=True)
        xyz_rows = xyz_rows[order]
        sigma_rows = None if sigma_rows is None else sigma_rows[order]
        sample_type = None if sample_type is None else sample_type[order]
    if regular is not None:  # sorted, no duplicates, one time per frame, increasing: nothing to report
        frames, first_row, frame_index = regular
    else:
        original_row = np.arange(n_rows) if order is None else order
        frames, first_row, frame_index = frame_runs(frame)
        _check_duplicates(frame_index, id_codes, len(id_uniques), original_row, locate, path, frames,
                          id_uniques)
        _check_time(time_s, frames, first_row, frame_index, original_row, locate, path)

    if sigma_rows is None:
        sigma_rows = np.full((n_rows, 3), np.nan)
    if time_s.base is not None:
        time_s = time_s.copy()  # not a view that keeps the parser's whole float block alive
    data = pd.DataFrame({
        "frame": frame, "time_s": time_s, "target_id": ids,
        "x_mm": xyz_rows[:, 0], "y_mm": xyz_rows[:, 1], "z_mm": xyz_rows[:, 2],
        "sigma_x_mm": sigma_rows[:, 0], "sigma_y_mm": sigma_rows[:, 1], "sigma_z_mm": sigma_rows[:, 2],
    }, copy=False)
    if sample_type is not None:
        data["sample_type"] = np.asarray(sample_type, dtype=np.uint8)
    id_names = [str(u) for u in id_uniques]
    all_warnings = list(warnings)
    all_warnings += missing_target_warnings(frame_index, id_codes, id_names, len(frames), path)
    if layout_groups:
        all_warnings += group_warnings(frame_index, id_codes, id_names, frames, layout_groups, path)
    return TargetTable(data=data, source=[str(s) for s in source], format=format, warnings=all_warnings,
                       _index=(index_key(data), id_codes, id_uniques, frame_index, frames, first_row))


def _regular_rows(frame: np.ndarray, time_s: np.ndarray, codes: np.ndarray, n_ids: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:func:`frame_runs` of a table whose rows are whole frames of every target in one order.

    The usual export: F blocks of ``n_ids`` rows, each block one frame with one time,
    frames and times strictly increasing, every block listing all targets in the order
    of the first. Then the rows are sorted, no ID repeats in a frame and the times are
    consistent and increasing, so the general checks would pass; a few comparisons of
    the reshaped columns establish it. Returns None for any other table (the general
    checks then run and name what is wrong).
    """
    n_rows = frame.shape[0]
    if n_ids == 0 or n_rows % n_ids or n_rows == 0:
        return None
    n_frames = n_rows // n_ids
    first_row = np.arange(0, n_rows, n_ids)
    frames, times = frame[first_row], time_s[first_row]
    if n_frames > 1 and (np.any(frames[1:] <= frames[:-1]) or not np.all(times[1:] > times[:-1])):
        return None
    if _regular_layout(codes, n_frames, n_ids) is None:  # every block: all n_ids targets, one order
        return None
    blocks = (n_frames, n_ids)
    for column, head in ((frame, frames), (time_s, times)):  # one frame number and one time per block
        if not np.array_equal(column.reshape(blocks), np.broadcast_to(head[:, None], blocks)):
            return None
    return frames, first_row, np.repeat(np.arange(n_frames), n_ids)


def first_appearance_codes(values: pd.Categorical) -> tuple[np.ndarray, pd.Index]:
    """Return what ``pandas.factorize`` gives for a categorical, computed from its codes.

    Parameters
    ----------
    values : pandas.Categorical, length n

    Returns
    -------
    codes : numpy.ndarray of intp, shape (n,)
        Index of each value in ``uniques``, -1 for NA.
    uniques : pandas.Index
        The distinct values in order of first appearance.

    Examples
    --------
    >>> codes, uniques = first_appearance_codes(pd.Categorical(["b", "a", None, "b"]))
    >>> codes.tolist(), uniques.tolist()
    ([0, 1, -1, 0], ['b', 'a'])
    """
    category_codes = np.asarray(values.codes)
    seen = pd.unique(category_codes)  # -> category codes in order of first appearance (-1: NA)
    seen = seen[seen >= 0]
    rank = np.full(len(values.categories) + 1, -1, dtype=np.intp)  # the last entry maps NA (-1) to -1
    rank[seen] = np.arange(seen.shape[0])
    return rank[category_codes], values.categories[seen]


def clean_target_ids(codes: np.ndarray, uniques, ids: pd.Series, locate: Locator, path: Path | str
                     ) -> tuple[np.ndarray, Any, pd.Series]:
    """Apply the one rule for the target IDs of every reader: strip both ends, at most MAX_ID_CHARS.

    Works on the distinct IDs only (``uniques``), never per row: IDs that differ only
    in leading or trailing spaces become one ID (its codes merged, first appearance
    kept).

    Parameters
    ----------
    codes : numpy.ndarray of intp, shape (n,)
        Index of each row's ID in ``uniques`` (-1: NA).
    uniques : array_like of str
        Distinct IDs in order of first appearance.
    ids : pandas.Series, length n
        The ID column (returned as it is when no ID changes).
    locate : callable
        As in :func:`build_table`.
    path : Path or str

    Returns
    -------
    codes : numpy.ndarray, shape (n,)
    uniques : array_like of str
        The distinct IDs after stripping (the given ``uniques`` when none changed).
    ids : pandas.Series
        Categorical when any ID was stripped.

    Raises
    ------
    IngestError
        For an ID longer than :data:`MAX_ID_CHARS` characters, naming the line (or
        frame) of its first row and its length.
    """
    names = [str(u) for u in uniques]
    stripped = [name.strip() for name in names]
    too_long = next((k for k, name in enumerate(stripped) if len(name) > MAX_ID_CHARS), None)
    if too_long is not None:
        name = stripped[too_long]
        row = int(np.flatnonzero(codes == too_long)[0])
        short = repr(name[:24] + "...")
        where = locate(row, "id").replace(repr(names[too_long]), short).replace(repr(name), short)
        raise IngestError(f"{path}: {where}: target ID {short} has {len(name)} characters; at most "
                          f"{MAX_ID_CHARS} are accepted (a runaway field or a missing delimiter?)")
    if stripped == names:
        return codes, uniques, ids
    merged, kept = pd.factorize(pd.Index(stripped, dtype=object))  # -> per unique: its stripped ID's code
    lookup = np.append(merged, -1)  # NA (-1) stays NA
    codes = lookup[codes]
    kept = pd.Index(kept, dtype="str")
    return codes, kept, pd.Series(pd.Categorical.from_codes(codes, categories=kept))


def _columns(values, n_rows: int) -> list[np.ndarray]:
    """Three float64 columns from an (n, 3) array or a sequence of three (n,) arrays.

    A C-ordered float64 (n, 3) array gives views of its columns, which :func:`interleave`
    then takes back as the table's (rows, 3) buffer without a copy.
    """
    if isinstance(values, np.ndarray) and values.ndim == 2:
        if values.dtype == np.float64 and values.flags.c_contiguous and values.shape[1] == 3:
            return [values[:, axis] for axis in range(3)]
        return [np.ascontiguousarray(values[:, axis], dtype=float) for axis in range(3)]
    columns = [np.asarray(c, dtype=float) for c in values]
    if len(columns) != 3 or any(c.shape != (n_rows,) for c in columns):
        raise IngestError(f"target rows: expected three coordinate columns of length {n_rows}")
    return columns


def _check_ids(codes: np.ndarray, uniques, locate: Locator, path: Path | str) -> None:
    empty = [i for i, u in enumerate(uniques) if not str(u).strip()]
    bad = (codes < 0) | np.isin(codes, empty) if empty else codes < 0
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise IngestError(f"{path}: {locate(row, 'id')}: empty or NA target ID ({int(bad.sum())} row(s); "
                          "truncated line?)")


def _check_values(time_s: np.ndarray, xyz_rows: np.ndarray, sigma_rows: np.ndarray | None,
                  locate: Locator, path: Path | str, unit_note: str) -> None:
    """Finite times and coordinates, plausible magnitudes and sigmas; reductions first, search on failure.

    ``xyz_rows`` and ``sigma_rows`` are (rows, 3): a min and a max pass over each axis
    find NaN, inf and its range (per-column passes over the strided views are about 4x
    faster than ``min(axis=0)`` over the buffer).
    """
    _check_finite(time_s, "time", locate, path)
    xyz_range = _axis_ranges(xyz_rows)
    sigma_range = None if sigma_rows is None else _axis_ranges(sigma_rows)
    lows, highs = [], []
    for axis, key in enumerate("xyz"):
        column = xyz_rows[:, axis]
        low, high = xyz_range[0, axis], xyz_range[1, axis]  # NaN propagates: finds NaN, inf and range
        lows.append(low)
        highs.append(high)
        if not (np.isfinite(low) and np.isfinite(high)):
            _check_finite(column, key, locate, path)
        if max(-low, high) > MAX_ABS_COORDINATE_MM:
            row = int(np.flatnonzero(np.abs(column) > MAX_ABS_COORDINATE_MM)[0])
            raise IngestError(
                f"{path}: {locate(row, key)}: coordinate {column[row]:.6g} mm is implausible "
                f"(beyond {MAX_ABS_COORDINATE_MM:.0f} mm; {unit_note}); check the unit")
    span = max(h - lo for h, lo in zip(highs, lows, strict=True))
    if xyz_rows.shape[0] >= 3 and span < MIN_SPAN_MM:
        raise IngestError(f"{path}: all targets lie within {span:.3g} mm of each other: implausible "
                          f"({unit_note}); are the coordinates in metres? declare the unit")
    if sigma_rows is None:
        return
    for axis, key in enumerate(("sx", "sy", "sz")):
        column = sigma_rows[:, axis]
        if sigma_range[0, axis] >= 0 and sigma_range[1, axis] <= MAX_SIGMA_MM:
            continue  # finite and in range (a NaN fails both comparisons and is searched for below)
        bad = np.isinf(column) | (column < 0) | (column > MAX_SIGMA_MM)  # NaN (not exported) passes
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise IngestError(f"{path}: {locate(row, key)}: sigma {column[row]:.6g} mm is not a plausible "
                              f"standard uncertainty (expected 0 to {MAX_SIGMA_MM:g} mm; {unit_note})")


def _axis_ranges(rows: np.ndarray) -> np.ndarray:
    """Per-axis minima and maxima of a (rows, 3) buffer, (2, 3); NaN propagates."""
    return np.array([[rows[:, a].min() for a in range(3)], [rows[:, a].max() for a in range(3)]])


def _check_finite(values: np.ndarray, key: str, locate: Locator, path: Path | str) -> None:
    finite = np.isfinite(values)
    if finite.all():
        return
    bad = np.flatnonzero(~finite)
    row = int(bad[0])
    value = values[row]
    what = "empty or NaN" if np.isnan(value) else f"infinite ({value})"
    raise IngestError(f"{path}: {locate(row, key)}: value is {what} ({bad.shape[0]} non-finite value(s) "
                      "in this column)")


def _check_duplicates(frame_index: np.ndarray, codes: np.ndarray, n_ids: int, original_row: np.ndarray,
                      locate: Locator, path: Path | str, frames: np.ndarray, id_uniques) -> None:
    key = frame_index.astype(np.int64) * n_ids + codes  # -> (rows,), unique per (frame, id)
    counts = np.bincount(key, minlength=frames.shape[0] * n_ids)
    if counts.max(initial=0) <= 1:
        return
    duplicated = counts[key] > 1
    rows = np.flatnonzero(duplicated)
    second = rows[1] if rows.shape[0] > 1 else rows[0]
    frame_number = int(frames[frame_index[second]])
    target = str(id_uniques[codes[second]])
    n_frames = int(np.unique(frame_index[rows]).shape[0])
    raise IngestError(f"{path}: {locate(int(original_row[second]), 'id')}: duplicate target ID {target!r} in "
                      f"frame {frame_number} ({n_frames} frame(s) with duplicates)")


def _check_time(time_sorted: np.ndarray, frames: np.ndarray, first_row: np.ndarray, frame_index: np.ndarray,
                original_row: np.ndarray, locate: Locator, path: Path | str) -> None:
    frame_time = time_sorted[first_row]
    inconsistent = time_sorted != frame_time[frame_index]
    if inconsistent.any():
        row = int(np.flatnonzero(inconsistent)[0])
        raise IngestError(
            f"{path}: {locate(int(original_row[row]), 'time')}: time {time_sorted[row]:.9g} s differs from "
            f"{frame_time[frame_index[row]]:.9g} s of the other rows of frame "
            f"{int(frames[frame_index[row]])}")
    if frames.shape[0] > 1:
        step = np.diff(frame_time)
        if np.any(step <= 0):
            k = int(np.flatnonzero(step <= 0)[0]) + 1
            raise IngestError(
                f"{path}: {locate(int(original_row[first_row[k]]), 'time')}: time is not increasing: frame "
                f"{int(frames[k])} at {frame_time[k]:.9g} s follows frame {int(frames[k - 1])} at "
                f"{frame_time[k - 1]:.9g} s")


def missing_target_warnings(frame_index: np.ndarray, codes: np.ndarray, ids: Sequence[str], n_frames: int,
                            path: Path | str) -> list[str]:
    """One warning line counting frames where some target is absent, with the worst targets.

    Parameters
    ----------
    frame_index : numpy.ndarray, shape (rows,)
        0-based frame index of each row.
    codes : numpy.ndarray, shape (rows,)
        Index of each row's target in ``ids``.
    ids : sequence of str
    n_frames : int
    path : Path or str

    Returns
    -------
    list of str
        Empty when every target is present in every frame.
    """
    per_target = np.bincount(codes, minlength=len(ids))  # -> (n_ids,) frames seen
    absent = n_frames - per_target
    if not absent.any():
        return []
    per_frame = np.bincount(frame_index, minlength=n_frames)
    incomplete = int(np.count_nonzero(per_frame < len(ids)))
    worst = np.argsort(-absent, kind="stable")
    listed = ", ".join(f"{ids[i]} absent in {int(absent[i])}" for i in worst[:6] if absent[i] > 0)
    more = int(np.count_nonzero(absent)) - min(6, int(np.count_nonzero(absent)))
    return [f"{path}: {incomplete} of {n_frames} frame(s) miss at least one target ({listed}"
            f"{f', and {more} more target(s)' if more > 0 else ''})"]


def group_warnings(frame_index: np.ndarray, codes: np.ndarray, ids: Sequence[str], frames: np.ndarray,
                   layout_groups: dict[str, list[str]], path: Path | str) -> list[str]:
    """Warnings for frames with fewer than 3 targets of a layout group (no frame can be built there).

    Parameters
    ----------
    frame_index, codes, ids, path
        As in :func:`missing_target_warnings`.
    frames : numpy.ndarray, shape (F,)
        Frame numbers (for the message).
    layout_groups : dict
        Group name -> target IDs.

    Returns
    -------
    list of str
    """
    messages = []
    n_frames = frames.shape[0]
    for group, members in layout_groups.items():
        member_mask = np.isin(np.asarray(ids, dtype=object), list(members))
        in_group = member_mask[codes]
        counts = np.bincount(frame_index[in_group], minlength=n_frames)
        short = np.flatnonzero(counts < 3)
        if short.shape[0]:
            first = int(short[0])
            messages.append(f"{path}: {short.shape[0]} of {n_frames} frame(s) have fewer than 3 {group} "
                            f"targets (first: frame {int(frames[first])}, {int(counts[first])} target(s)); "
                            "no frame can be fitted there")
    return messages


def missing_points(xyz_mm: np.ndarray, names: Sequence[str], path: Path | str, first_line: int) -> np.ndarray:
    """Return where a point has no coordinates (F, n); refuse a point with one or two of its three.

    Parameters
    ----------
    xyz_mm : numpy.ndarray, shape (F, n, 3)
        NaN where a cell was empty.
    names : sequence of str, length n
    path : Path or str
    first_line : int
        1-based line of frame 0 (for the message).

    Returns
    -------
    numpy.ndarray of bool, shape (F, n)
    """
    empty = np.isnan(xyz_mm)
    missing = empty.all(axis=2)
    partial = empty.any(axis=2) & ~missing
    if partial.any():
        f, m = (int(v) for v in np.argwhere(partial)[0])
        raise IngestError(f"{path}: line {first_line + f}: marker {names[m]!r} has "
                          f"{int(3 - empty[f, m].sum())} of 3 coordinates (truncated or misaligned row)")
    return missing


def build_table_from_dense(
    frame: np.ndarray,
    time_s: np.ndarray,
    target_ids: Sequence[str],
    xyz_mm: np.ndarray,
    visible: np.ndarray,
    *,
    path: Path | str,
    format: str,
    locate: Callable[[int, int, str], str],
    unit_note: str,
    warnings: Sequence[str] = (),
    layout_groups: dict[str, list[str]] | None = None,
    sample_type: np.ndarray | None = None,
) -> TargetTable:
    """Validate and assemble a table from per-frame arrays (C3D, Qualisys, Vicon readers).

    Parameters
    ----------
    frame : numpy.ndarray, shape (F,)
    time_s : numpy.ndarray, shape (F,)
    target_ids : sequence of str, length n
    xyz_mm : numpy.ndarray, shape (F, n, 3)
        Coordinates in mm; entries where ``visible`` is False are ignored.
    visible : numpy.ndarray of bool, shape (F, n)
    path, format, unit_note, warnings, layout_groups
        As in :func:`build_table`.
    locate : callable
        ``locate(frame_position, target_position, key)`` -> location text.
    sample_type : numpy.ndarray of uint8, shape (F, n), or None
        Per-sample type where the export states it (:data:`SAMPLE_TYPES`).

    Returns
    -------
    TargetTable
    """
    frame_pos, target_pos = np.nonzero(visible)  # row-major: by frame, then by target
    if frame_pos.shape[0] == 0:
        raise IngestError(f"{path}: no visible target in any frame")
    ids = np.asarray([str(t) for t in target_ids], dtype=object)
    id_column = pd.Series(pd.Categorical.from_codes(target_pos, categories=pd.Index(ids, dtype="str"))) \
        if len(set(ids)) == len(ids) else pd.Series(ids[target_pos], dtype="str")
    points = xyz_mm[frame_pos, target_pos]  # -> (rows, 3)

    def locate_row(row: int, key: str) -> str:
        return locate(int(frame_pos[row]), int(target_pos[row]), key)

    never = [str(t) for t, seen in zip(ids, visible.any(axis=0), strict=True) if not seen]
    if never:
        listed = ", ".join(never[:8]) + (f" and {len(never) - 8} more" if len(never) > 8 else "")
        warnings = [*warnings, f"{path}: {len(never)} declared target(s) never visible in the "
                    f"{visible.shape[0]} frame(s): {listed}"]

    return build_table(np.asarray(frame)[frame_pos], np.asarray(time_s)[frame_pos], id_column, points, None,
                       path=path, source=[path], format=format, locate=locate_row, unit_note=unit_note,
                       warnings=warnings, layout_groups=layout_groups,
                       sample_type=None if sample_type is None else sample_type[frame_pos, target_pos])


def with_group_warnings(table: TargetTable, layout_groups: dict[str, list[str]]) -> TargetTable:
    """Return the table with the "fewer than 3 targets of a group" warnings appended.

    Parameters
    ----------
    table : TargetTable
    layout_groups : dict
        Group name -> IDs.

    Returns
    -------
    TargetTable
    """
    codes, uniques, frame_index, frames, _ = table._row_index()
    path = table.source[0] if len(table.source) == 1 else (
        Path(table.source[0]).parent if table.source else "")
    extra = group_warnings(frame_index, codes, [str(u) for u in uniques], frames, layout_groups, path)
    return TargetTable(table.data, list(table.source), table.format, [*table.warnings, *extra], table._index,
                       metadata=dict(table.metadata))
