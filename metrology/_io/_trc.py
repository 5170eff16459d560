"""The ``trc`` format: the Track Row Column marker file (Motion Analysis Cortex, OpenSim, Motive exports).

Layout (tab-separated)::

    PathFileType  4  (X/Y/Z)  walk.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    60.00     60.00       151        41          mm     60.00         1                   151
    Frame#  Time  R.ASIS  <tab><tab>  L.ASIS ...     <- each name followed by two empty cells
            X1    Y1  Z1  X2  Y2  Z2 ...
    (blank line, optional)
    1  0.000000  617.24762  1055.27502  170.78198 ...

The key line names the values of the line below it, in any order. ``Units`` (mm, m,
cm) is honoured; the frame numbers and times are kept as written. A missing marker
is empty cells (a row may end with a tab). ``NumFrames`` follows the one
truncation policy (:mod:`._truncation`); ``NumMarkers`` must match the names.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .._exceptions import IngestError
from ._sniff import file_encoding, is_number, length_unit_factor, read_head
from ._table import TargetTable
from ._text import check_last_line, read_block
from ._truncation import check_declared_frames, truncation_warning
from ._validate import build_table_from_dense, missing_points
from ._writers import uniform_rate_hz, write_text_atomic

#: header keys of the second line (OpenSim, Cortex, Motive), as written
TRC_KEYS = ("DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
            "OrigDataStartFrame", "OrigNumFrames")


@dataclass(frozen=True)
class TrcHeader:
    """The five header lines of a TRC file.

    Attributes
    ----------
    settings : dict of str to str
        Key line -> value line (``DataRate`` -> ``60.00`` ...).
    names : list of str
        Marker names in column order.
    names_line : int
        1-based line of the ``Frame#`` line.
    data_start : int
        Lines before the first data row (blank lines after the header included).
    first_row : list of str
        Fields of the first data row.
    """

    settings: dict[str, str]
    names: list[str]
    names_line: int
    data_start: int
    first_row: list[str]


def read_trc_header(path: Path) -> TrcHeader:
    """Parse the header lines of a TRC file (refusing one that is not laid out as TRC).

    Parameters
    ----------
    path : Path

    Returns
    -------
    TrcHeader
    """
    lines = [line.rstrip("\r\n") for line in read_head(path).lines]
    if not lines or lines[0].split("\t")[0].strip() != "PathFileType":
        raise IngestError(f"{path}: line 1: expected 'PathFileType' (a TRC file)")
    if len(lines) < 5:
        raise IngestError(f"{path}: the TRC header needs 5 lines, the file has {len(lines)}")
    keys = [k.strip() for k in lines[1].split("\t")]
    values = [v.strip() for v in lines[2].split("\t")]
    settings = {k: (values[i] if i < len(values) else "") for i, k in enumerate(keys) if k}
    fields = lines[3].split("\t")
    if fields[0].strip().lower() not in ("frame#", "frame") or len(fields) < 2 or \
            fields[1].strip().lower() != "time":
        raise IngestError(f"{path}: line 4: expected 'Frame#<TAB>Time<TAB><marker> ...'")
    names = []
    for position in range(2, len(fields)):
        name = fields[position].strip()
        if not name:
            continue
        if (position - 2) % 3:
            raise IngestError(f"{path}: line 4, column {position + 1}: marker name {name!r} is not at a "
                              "multiple of 3 columns after Time (each name is followed by two empty cells)")
        names.append(name)
    axes = [a.strip() for a in lines[4].split("\t")]
    for m, name in enumerate(names):
        for k, axis in enumerate("XYZ"):
            position = 2 + 3 * m + k
            found = axes[position] if position < len(axes) else ""
            if found.upper() != f"{axis}{m + 1}":
                raise IngestError(f"{path}: line 5, column {position + 1}: expected '{axis}{m + 1}' under "
                                  f"marker {name!r}, found {found!r}")
    data_start = 5
    while data_start < len(lines) and not lines[data_start].strip():
        data_start += 1
    if data_start >= len(lines):
        raise IngestError(f"{path}: header ends without data rows")
    return TrcHeader(settings, names, 4, data_start, lines[data_start].split("\t"))


def _setting(header: TrcHeader, key: str, path: Path, kind: type) -> float | int | None:
    text = header.settings.get(key, "")
    if not text:
        return None
    if not is_number(text) or (kind is int and not text.lstrip("+-").isdigit()):
        kind_text = "an integer" if kind is int else "a number"
        raise IngestError(f"{path}: line 3, {key}: {text!r} is not {kind_text}")
    return kind(text)


def read_trc(path: str | os.PathLike[str], *, units: str | None = None,
             layout_groups: dict[str, list[str]] | None = None, accept_truncated: bool = False
             ) -> TargetTable:
    """Read the markers of a TRC file as targets.

    Parameters
    ----------
    path : path-like
    units : str or None
        Must agree with ``Units`` when given; used when the file has none.
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.
    accept_truncated : bool
        Read a file with fewer rows than ``NumFrames`` (with a warning and a
        ``metadata["truncated"]`` record) instead of refusing it.

    Returns
    -------
    TargetTable
        Frame numbers and times as written; ``metadata`` holds the header settings.
    """
    path = Path(path)
    header = read_trc_header(path)
    names = header.names
    if not names:
        raise IngestError(f"{path}: line 4: no marker names")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise IngestError(f"{path}: line 4: duplicate marker name(s) {', '.join(duplicates)}")
    n_markers = _setting(header, "NumMarkers", path, int)
    if n_markers is not None and n_markers != len(names):
        raise IngestError(f"{path}: line 3: NumMarkers is {n_markers} but line 4 names {len(names)} "
                          "marker(s)")
    file_unit = header.settings.get("Units") or None
    if file_unit and units and length_unit_factor(file_unit, f"{path}: line 3, Units") != length_unit_factor(
            units, "units="):
        raise IngestError(f"{path}: line 3: Units is {file_unit!r} but units={units!r} was given")
    unit = file_unit or units
    factor = length_unit_factor(unit, f"{path}: line 3, Units") if unit else 1.0
    unit_note = f"unit {unit} from {'Units' if file_unit else 'units='}" if unit else "no Units, mm assumed"
    warnings = [] if unit else [f"{path}: {unit_note}"]
    n_columns = 2 + 3 * len(names)
    n_read = max(n_columns, len(header.first_row))
    encoding = file_encoding(path)
    check_last_line(path, "\t", n_columns, encoding, what="row")
    values = read_block(path, skiprows=header.data_start, sep="\t", n_columns=n_read,
                        encoding=encoding).to_numpy(dtype=float)  # -> (F, n_read)
    surplus = np.isfinite(values[:, n_columns:]).any(axis=1)
    if surplus.any():
        row = int(np.flatnonzero(surplus)[0])
        raise IngestError(f"{path}: line {header.data_start + 1 + row}: a value beyond the {len(names)} "
                          f"marker(s) of line 4 would be lost")
    n_frames = values.shape[0]
    if n_frames == 0:
        raise IngestError(f"{path}: no data rows")
    truncated = check_declared_frames(path, "NumFrames", _setting(header, "NumFrames", path, int), n_frames,
                                      accept_truncated=accept_truncated, where="line 3: ")
    if truncated:
        warnings.append(truncation_warning(truncated))
    for column, what in ((0, "Frame#"), (1, "Time")):
        bad = ~np.isfinite(values[:, column])
        if bad.any():
            raise IngestError(f"{path}: line {header.data_start + 1 + int(np.flatnonzero(bad)[0])}, column "
                              f"{column + 1}: empty {what} cell")
    frame_values = values[:, 0]
    if np.any(frame_values != np.rint(frame_values)):
        row = int(np.flatnonzero(frame_values != np.rint(frame_values))[0])
        raise IngestError(f"{path}: line {header.data_start + 1 + row}, column 1: Frame# "
                          f"{frame_values[row]!r} is not an integer")
    frame = frame_values.astype(np.int64)
    time_s = values[:, 1].copy()
    xyz = values[:, 2:n_columns].reshape(n_frames, len(names), 3) * factor  # -> (F, n, 3)
    missing = missing_points(xyz, names, path, header.data_start + 1)
    data_start = header.data_start

    def locate(frame_pos: int, target_pos: int, key: str) -> str:
        column = 3 + 3 * target_pos + ("xyz".index(key) if key in ("x", "y", "z") else 0)
        return f"line {data_start + 1 + frame_pos}, column {column}, marker {names[target_pos]!r}"

    table = build_table_from_dense(frame, time_s, names, xyz, ~missing, path=path, format="trc",
                                   locate=locate, unit_note=unit_note, warnings=warnings,
                                   layout_groups=layout_groups)
    meta: dict = {"settings": dict(header.settings)}
    if truncated:
        meta["truncated"] = [truncated]
    return replace(table, metadata=meta)


def write_trc(table: TargetTable, path: str | os.PathLike[str], ids: list[str] | None = None,
              digits: int = 6) -> Path:
    """Write a table as a TRC file in mm (as OpenSim writes it), atomically.

    Frame numbers and times are written as the table holds them; absent targets are
    empty cells.

    Parameters
    ----------
    table : TargetTable
    path : path-like
    ids : list of str or None
        Marker order; default: the table's IDs in order of appearance.
    digits : int
        Decimals of the coordinates and times.

    Returns
    -------
    Path
    """
    ids = table.target_ids if ids is None else list(ids)
    bad = [i for i in ids if "\t" in i or not i.strip()]
    if bad:
        raise IngestError(f"write_trc: marker names empty or with a tab: {bad[:4]}")
    frame, time_s, xyz, _ = table.as_arrays(ids)
    rate = uniform_rate_hz(time_s, "write_trc")
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
        "\t".join(TRC_KEYS),
        "\t".join([f"{rate:.10g}", f"{rate:.10g}", str(len(frame)), str(len(ids)), "mm", f"{rate:.10g}",
                   str(int(frame[0]) if len(frame) else 1), str(len(frame))]),
        "\t".join(["Frame#", "Time", *(cell for name in ids for cell in (name, "", ""))]),
        "\t".join(["", "", *(f"{axis}{m + 1}" for m in range(len(ids)) for axis in "XYZ")]),
        "",
    ]
    body = pd.DataFrame(xyz.reshape(len(frame), 3 * len(ids)))  # -> (F, 3 n)
    body.insert(0, "time", time_s)
    body.insert(0, "frame", frame)
    return write_text_atomic(path, lines, body, delimiter="\t", digits=digits)
