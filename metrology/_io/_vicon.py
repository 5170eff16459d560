"""The ``vicon-csv`` format: a Vicon Nexus / Tracker trajectories CSV export.

Layout of the ``Trajectories`` block (other blocks such as ``Devices`` may come
before or after it, separated by blank lines)::

    Trajectories
    100
    ,,subject:B1,,,subject:B2,,,
    Frame,Sub Frame,X,Y,Z,X,Y,Z
    ,,mm,mm,mm,mm,mm,mm
    1,0,450.0,0.0,0.0,,,
    ...

Marker names (with their subject prefix, kept unless ``strip_prefix``) sit above
the X column of each triple; missing markers are empty cells. Vicon numbers frames
from 1 (stored here as ``frame - 1``); ``time_s = frame / rate``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from .._exceptions import IngestError
from ._sniff import file_encoding, length_unit_factor
from ._source import source
from ._table import TargetTable
from ._text import check_last_line, read_block
from ._validate import build_table_from_dense
from ._writers import uniform_rate_hz, write_text_atomic


def _find_block(path: Path, encoding: str) -> tuple[int, list[str], int | None]:
    """Locate the Trajectories block: (0-based line of its title, its 5 header lines, data rows or None)."""
    title = None
    header: list[str] = []
    n_rows = 0
    with source(path).lines(encoding) as handle:
        for index, text in enumerate(handle):
            text = text.rstrip("\r\n")
            if title is None:
                if text.split(",")[0].strip().lower() == "trajectories":
                    title = index
                    header = [text]
                elif index > 10000:
                    break
                continue
            if len(header) < 5:
                header.append(text)
                continue
            if not text.strip(","):
                return title, header, n_rows
            n_rows += 1
    if title is None:
        raise IngestError(f"{path}: no 'Trajectories' block; not a Vicon trajectories CSV")
    if len(header) < 5:
        raise IngestError(f"{path}: line {title + len(header) + 1}: the Trajectories block ends inside its "
                          "header "
                          "(rate, marker names, axis and unit rows expected)")
    return title, header, None


def read_vicon_csv(path: str | os.PathLike[str], *, units: str | None = None, strip_prefix: bool = False,
                   layout_groups: dict[str, list[str]] | None = None) -> TargetTable:
    """Read the Trajectories block of a Vicon CSV export.

    Parameters
    ----------
    path : path-like
    units : str or None
        Must agree with the unit row when given.
    strip_prefix : bool
        Drop the ``subject:`` prefix of the marker names.
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.

    Returns
    -------
    TargetTable
    """
    path = Path(path)
    if not path.is_file():
        raise IngestError(f"{path}: no such file")
    encoding = file_encoding(path)
    title, header, n_rows = _find_block(path, encoding)
    line = title + 1  # 1-based line of the title
    try:
        rate = float(header[1].split(",")[0])
    except ValueError:
        value = header[1].split(",")[0]
        raise IngestError(f"{path}: line {line + 1}: {value!r} is not a frame rate") from None
    if not np.isfinite(rate) or rate <= 0:
        raise IngestError(f"{path}: line {line + 1}: frame rate {rate} is not positive")
    names_row = [f.strip() for f in header[2].split(",")]
    axes_row = [f.strip() for f in header[3].split(",")]
    units_row = [f.strip() for f in header[4].split(",")]
    if len(axes_row) < 5 or axes_row[0].lower() != "frame":
        raise IngestError(f"{path}: line {line + 3}: expected 'Frame,Sub Frame,X,Y,Z,...', got "
                          f"{header[3][:60]!r}")
    n_columns = len(axes_row)
    while n_columns > 2 and not axes_row[n_columns - 1]:
        n_columns -= 1
    names, positions = [], []
    for column in range(2, n_columns, 3):
        name = names_row[column] if column < len(names_row) else ""
        if not name:
            raise IngestError(f"{path}: line {line + 2}, column {column + 1}: no marker name above the X "
                              "column")
        if [a.upper() for a in axes_row[column:column + 3]] != ["X", "Y", "Z"]:
            raise IngestError(f"{path}: line {line + 3}, column {column + 1}: expected X,Y,Z for marker "
                              f"{name!r}")
        names.append(name.split(":", 1)[1] if strip_prefix and ":" in name else name)
        positions += [column, column + 1, column + 2]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise IngestError(f"{path}: line {line + 2}: duplicate marker name(s) {', '.join(duplicates)}")
    row_units = sorted({u for u in units_row[2:n_columns] if u})
    if len(row_units) > 1:
        raise IngestError(f"{path}: line {line + 4}: mixed units in the unit row ({', '.join(row_units)})")
    file_unit = row_units[0] if row_units else None
    if file_unit and units and length_unit_factor(file_unit, f"{path}: line {line + 4}") != \
            length_unit_factor(units, "units="):
        raise IngestError(f"{path}: line {line + 4}: the unit row says {file_unit!r} but units={units!r} was "
                          "given")
    unit = file_unit or units
    factor = length_unit_factor(unit, f"{path}: line {line + 4}") if unit else 1.0
    unit_note = f"unit {unit} from {'the unit row' if file_unit else 'units='}" if unit else "mm assumed"
    skip = title + 5
    if n_rows is None:  # the block runs to the end of the file: its last row must be complete
        check_last_line(path, ",", len(axes_row), encoding, what="row")
        block = read_block(path, skiprows=skip, sep=",", n_columns=max(n_columns, len(axes_row)),
                           encoding=encoding)
    else:
        block = read_block(path, skiprows=skip, sep=",", n_columns=max(n_columns, len(axes_row)),
                           encoding=encoding, nrows=n_rows)
    if len(block) == 0:
        raise IngestError(f"{path}: line {skip}: the Trajectories block has no data rows")
    values = block.to_numpy(dtype=float)
    if not np.isfinite(values[:, 0]).all():
        bad = int(np.flatnonzero(~np.isfinite(values[:, 0]))[0])
        raise IngestError(f"{path}: line {skip + 1 + bad}: empty or invalid Frame cell")
    frame = values[:, 0].astype(np.int64) - 1
    time_s = frame / rate
    xyz = values[:, positions].reshape(len(block), len(names), 3) * factor  # -> (F, n, 3)
    empty = np.isnan(xyz)
    partial = empty.any(axis=2) & ~empty.all(axis=2)
    if partial.any():
        f, m = (int(v) for v in np.argwhere(partial)[0])
        n_present = int(3 - empty[f, m].sum())
        raise IngestError(f"{path}: line {skip + 1 + f}: marker {names[m]!r} has {n_present} of 3 "
                          "coordinates (truncated or misaligned row)")
    visible = ~empty.all(axis=2)
    warnings = [] if unit else [f"{path}: no unit row, mm assumed"]

    def locate(frame_pos: int, target_pos: int, key: str) -> str:
        return f"line {skip + 1 + frame_pos}, marker {names[target_pos]!r} {key.upper()}"

    return build_table_from_dense(frame, time_s, names, xyz, visible, path=path, format="vicon-csv",
                                  locate=locate, unit_note=unit_note, warnings=warnings,
                                  layout_groups=layout_groups)


def write_vicon_csv(table: TargetTable, path: str | os.PathLike[str], ids: list[str] | None = None,
                    subject: str | None = None, digits: int = 10) -> Path:
    """Write a table as a Vicon trajectories CSV, atomically.

    Parameters
    ----------
    table : TargetTable
    path : path-like
    ids : list of str or None
        Marker order; default: the table's IDs in order of appearance.
    subject : str or None
        Prefix ``subject:`` written before each marker name (as Nexus does).
    digits : int
        Decimals of the coordinates.

    Returns
    -------
    Path
    """
    ids = table.target_ids if ids is None else list(ids)
    if any("," in i for i in ids):
        raise IngestError("write_vicon_csv: marker names must not contain commas")
    frame, time_s, xyz, _ = table.as_arrays(ids)
    rate = uniform_rate_hz(time_s, "write_vicon_csv")
    grid = np.rint(time_s * rate).astype(np.int64)
    prefix = f"{subject}:" if subject else ""
    names_row = ",," + ",".join(f"{prefix}{name},," for name in ids)
    lines = ["Trajectories", f"{rate:.10g}", names_row.rstrip(","),
             "Frame,Sub Frame," + ",".join(["X,Y,Z"] * len(ids)), ",," + ",".join(["mm,mm,mm"] * len(ids))]
    body = pd.DataFrame(xyz.reshape(len(frame), 3 * len(ids)))  # -> (F, 3 n), NaN written as empty
    body.insert(0, "sub", 0)
    body.insert(0, "frame", grid + 1)
    return write_text_atomic(path, lines, body, delimiter=",", digits=digits)
