"""The ``qualisys-tsv`` format: a Qualisys Track Manager (QTM) 3D TSV export.

Layout: tab-separated ``KEY<TAB>value`` header lines (``NO_OF_FRAMES``,
``NO_OF_MARKERS``, ``FREQUENCY``, ``MARKER_NAMES`` ...), then optionally a column
header ``Frame Time <name> X <name> Y <name> Z ...``, then one row per frame. QTM
numbers frames from 1 (stored here as ``frame - 1``); missing markers are empty
cells or exact zeros. Coordinates are in mm.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from .._errors import IngestError
from ._sniff import file_encoding, is_number, length_unit_factor, read_head
from ._table import TargetTable
from ._text import check_last_line, read_block
from ._validate import build_table_from_dense
from ._writers import uniform_rate_hz, write_text_atomic

QUALISYS_KEYS = ("NO_OF_FRAMES", "NO_OF_CAMERAS", "NO_OF_MARKERS", "FREQUENCY", "NO_OF_ANALOG",
                 "ANALOG_FREQUENCY", "DESCRIPTION", "TIME_STAMP", "DATA_INCLUDED", "MARKER_NAMES",
                 "TRAJECTORY_TYPES", "EVENT")


def read_qualisys_tsv(path: str | os.PathLike[str], *, units: str | None = None,
                      layout_groups: dict[str, list[str]] | None = None) -> TargetTable:
    """Read a QTM 3D TSV export.

    Parameters
    ----------
    path : path-like
    units : str or None
        Unit of the coordinates (QTM writes mm; default mm).
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.

    Returns
    -------
    TargetTable
    """
    path = Path(path)
    head = read_head(path)
    keys: dict[str, list[str]] = {}
    data_start = None
    column_header: list[str] | None = None
    for index, line in enumerate(head.lines):
        fields = line.rstrip("\r\n").split("\t")
        first = fields[0].strip()
        if not first:
            continue
        if first.upper() in QUALISYS_KEYS or (first.isupper() and first.replace("_", "").isalnum()
                                               and not is_number(first)):
            keys[first.upper()] = [f.strip() for f in fields[1:]]
            continue
        if first.lower() == "frame":
            column_header = [f.strip() for f in fields]
            data_start = index + 1
        else:
            data_start = index
        break
    if "MARKER_NAMES" not in keys:
        raise IngestError(f"{path}: no MARKER_NAMES line in the header; not a Qualisys 3D TSV export")
    if data_start is None:
        raise IngestError(f"{path}: header ends without data rows")
    names = [n for n in keys["MARKER_NAMES"] if n]
    rate = _positive_number(keys, "FREQUENCY", path)
    n_declared = _optional_int(keys, "NO_OF_MARKERS", path)
    if n_declared is not None and n_declared != len(names):
        raise IngestError(f"{path}: NO_OF_MARKERS is {n_declared} but MARKER_NAMES lists {len(names)}")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise IngestError(f"{path}: MARKER_NAMES: duplicate marker name(s) {', '.join(duplicates)}")
    positions, has_frame = _marker_columns(column_header, names, path, data_start)
    n_columns = len(column_header) if column_header else 3 * len(names) + (2 if has_frame else 0)
    encoding = file_encoding(path)
    check_last_line(path, "\t", n_columns, encoding, what="row")
    block = read_block(path, skiprows=data_start, sep="\t", n_columns=n_columns, encoding=encoding)
    n_frames = len(block)
    declared_frames = _optional_int(keys, "NO_OF_FRAMES", path)
    if declared_frames is not None and declared_frames != n_frames:
        raise IngestError(f"{path}: NO_OF_FRAMES is {declared_frames} but the file has {n_frames} data row(s)"
                          f"{' (truncated?)' if n_frames < declared_frames else ''}")
    if n_frames == 0:
        raise IngestError(f"{path}: no data rows")
    values = block.to_numpy(dtype=float)  # -> (F, columns)
    if has_frame:
        frame = values[:, 0]
        if not np.isfinite(frame).all():
            raise IngestError(f"{path}: line {data_start + 1 + int(np.flatnonzero(~np.isfinite(frame))[0])}: "
                              "empty Frame cell")
        frame = frame.astype(np.int64) - 1
        time_s = values[:, 1]
    else:
        frame = np.arange(n_frames, dtype=np.int64)
        time_s = frame / rate
    xyz = values[:, positions].reshape(n_frames, len(names), 3)  # -> (F, n, 3)
    factor = length_unit_factor(units, "units=") if units else 1.0
    xyz = xyz * factor
    empty = np.isnan(xyz)
    partial = empty.any(axis=2) & ~empty.all(axis=2)
    if partial.any():
        f, m = (int(v) for v in np.argwhere(partial)[0])
        raise IngestError(f"{path}: line {data_start + 1 + f}: marker {names[m]!r} has "
                          f"{int(3 - empty[f, m].sum())} of 3 coordinates (truncated or misaligned row)")
    visible = ~empty.all(axis=2) & ~(xyz == 0.0).all(axis=2)
    unit_note = f"unit {units} from units=" if units else "QTM exports mm"

    def locate(frame_pos: int, target_pos: int, key: str) -> str:
        return f"line {data_start + 1 + frame_pos}, marker {names[target_pos]!r} {key.upper()}"

    return build_table_from_dense(frame, time_s, names, xyz, visible, path=path, format="qualisys-tsv",
                                  locate=locate, unit_note=unit_note, layout_groups=layout_groups)


def _marker_columns(column_header: list[str] | None, names: list[str], path: Path,
                    data_start: int) -> tuple[np.ndarray, bool]:
    """Column positions of (marker, axis) in MARKER_NAMES order, shape (3 n,), and whether Frame/Time lead."""
    if column_header is None:
        return np.arange(3 * len(names)), False
    lookup = {name.strip().lower(): i for i, name in enumerate(column_header)}
    positions = []
    for name in names:
        for axis in "XYZ":
            key = f"{name} {axis}".lower()
            if key not in lookup:
                raise IngestError(f"{path}: line {data_start}: column '{name} {axis}' missing from the "
                                  "header")
            positions.append(lookup[key])
    has_time = len(column_header) > 1 and column_header[1].strip().lower() == "time"
    if not has_time:
        raise IngestError(f"{path}: line {data_start}: expected 'Frame<TAB>Time' to start the column header")
    return np.asarray(positions), True


def _positive_number(keys: dict[str, list[str]], key: str, path: Path) -> float:
    try:
        value = float(keys[key][0])
    except (KeyError, IndexError, ValueError):
        raise IngestError(f"{path}: {key} missing or not a number") from None
    if not np.isfinite(value) or value <= 0:
        raise IngestError(f"{path}: {key} is {value}; expected a positive rate in Hz")
    return value


def _optional_int(keys: dict[str, list[str]], key: str, path: Path) -> int | None:
    if key not in keys:
        return None
    try:
        return int(keys[key][0])
    except (IndexError, ValueError):
        raise IngestError(f"{path}: {key} is {keys[key][:1]}; expected an integer") from None


def write_qualisys_tsv(table: TargetTable, path: str | os.PathLike[str], ids: list[str] | None = None,
                       missing: str = "zeros", digits: int = 10) -> Path:
    """Write a table as a QTM 3D TSV export, atomically.

    Parameters
    ----------
    table : TargetTable
    path : path-like
    ids : list of str or None
        Marker order; default: the table's IDs in order of appearance.
    missing : str
        ``"zeros"`` (QTM's default for gaps) or ``"empty"`` cells for absent markers.
    digits : int
        Decimals of the coordinates.

    Returns
    -------
    Path
    """
    if missing not in ("zeros", "empty"):
        raise IngestError(f"write_qualisys_tsv: missing={missing!r}; expected 'zeros' or 'empty'")
    ids = table.target_ids if ids is None else list(ids)
    frame, time_s, xyz, _ = table.as_arrays(ids)
    rate = uniform_rate_hz(time_s, "write_qualisys_tsv")
    lines = [
        f"NO_OF_FRAMES\t{len(frame)}", "NO_OF_CAMERAS\t8", f"NO_OF_MARKERS\t{len(ids)}",
        f"FREQUENCY\t{rate:.10g}", "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0", "DESCRIPTION\t--",
        "TIME_STAMP\t2026-01-01, 00:00:00.000\t0.000", "DATA_INCLUDED\t3D",
        "MARKER_NAMES\t" + "\t".join(ids), "TRAJECTORY_TYPES\t" + "\t".join(["Measured"] * len(ids)),
        "\t".join(["Frame", "Time", *(f"{name} {axis}" for name in ids for axis in "XYZ")]),
    ]
    flat = xyz.reshape(len(frame), 3 * len(ids))  # -> (F, 3 n)
    if missing == "zeros":
        flat = np.where(np.isnan(flat), 0.0, flat)
    body = pd.DataFrame(flat)
    body.insert(0, "time", time_s)
    body.insert(0, "frame", frame + 1)
    return write_text_atomic(path, lines, body, delimiter="\t", digits=digits)
