"""Qualisys Track Manager (QTM) TSV exports: ``qualisys-tsv`` (3D markers), ``qualisys-6d-tsv`` (bodies).

Layout, as every QTM version writes it: tab-separated ``KEY<TAB>value...`` header
lines (``FILE_VERSION`` first in QTM 2023 and later, then ``NO_OF_FRAMES``,
``NO_OF_CAMERAS``, ``NO_OF_MARKERS`` or ``NO_OF_BODIES``, ``FREQUENCY``,
``TIME_STAMP``, ``DATA_INCLUDED``, ``EVENT`` ..., ``MARKER_NAMES`` or
``BODY_NAMES``), then optionally a column header (``Frame<TAB>Time<TAB><name> X
...``), then one row per frame. Any line may end with a tab and with CRLF. QTM
numbers frames from 1 (stored here as ``frame - 1``); a missing marker is empty
cells or an exact ``0 0 0`` triple. Coordinates are in mm.

The 6D export holds, per body, ``<body> X``, ``Y``, ``Z``, ``Roll``, ``Pitch``,
``Yaw``, ``Residual`` and ``Rot[0]`` .. ``Rot[8]``. ``Rot`` is the body-to-global
rotation matrix written column by column (``Rot[0..2]`` is its first column);
roll, pitch, yaw are QTM's standard Euler angles (``R = Rx(roll) Ry(pitch)
Rz(yaw)``, rotations about the body's own axes), which a QTM project may redefine:
the matrix is used when present.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .._exceptions import IngestError
from .._instrument_poses import InstrumentPoses
from ._sniff import file_encoding, is_number, length_unit_factor, read_head
from ._table import TYPE_NOT_STATED, TargetTable
from ._text import check_last_line, read_block
from ._truncation import check_declared_frames, truncation_warning
from ._validate import build_table_from_dense, missing_points
from ._writers import uniform_rate_hz, write_text_atomic

QUALISYS_KEYS = ("FILE_VERSION", "NO_OF_FRAMES", "NO_OF_CAMERAS", "NO_OF_MARKERS", "NO_OF_BODIES",
                 "FREQUENCY", "NO_OF_ANALOG", "ANALOG_FREQUENCY", "DESCRIPTION", "TIME_STAMP",
                 "DATA_INCLUDED", "MARKER_NAMES", "BODY_NAMES", "TRAJECTORY_TYPES", "EVENT", "NO_OF_EVENTS")
#: column labels of one body in a 6D export, after the body name prefix
BODY_LABELS = ("X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual", *(f"Rot[{i}]" for i in range(9)))


@dataclass
class QtmHeader:
    """What the key lines and the column header of a QTM TSV say.

    Attributes
    ----------
    keys : dict of str to (int, list of str)
        Key -> (1-based line, values without trailing empties).
    events : list of dict
        ``EVENT`` lines: name, frame, time_s.
    columns : list of str or None
        The column header (trailing empty fields removed), None when absent.
    header_line : int or None
        1-based line of the column header.
    data_start : int
        Lines before the first data row.
    first_row : list of str
        Fields of the first data row (as written).
    """

    keys: dict[str, tuple[int, list[str]]] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)
    columns: list[str] | None = None
    header_line: int | None = None
    data_start: int = 0
    first_row: list[str] = field(default_factory=list)

    def line(self, key: str) -> int:
        return self.keys[key][0]

    def values(self, key: str) -> list[str]:
        return self.keys[key][1] if key in self.keys else []


def _strip_trailing(fields: list[str]) -> list[str]:
    while fields and not fields[-1].strip():
        fields = fields[:-1]
    return fields


def read_qtm_header(path: Path) -> QtmHeader:
    """Parse the key lines and column header of a QTM TSV export.

    Parameters
    ----------
    path : Path

    Returns
    -------
    QtmHeader
    """
    head = read_head(path)
    out = QtmHeader()
    data_start = None
    for index, line in enumerate(head.lines):
        fields = line.rstrip("\r\n").split("\t")
        first = fields[0].strip()
        if not first:
            continue
        if first.upper() in QUALISYS_KEYS or (first.isupper() and first.replace("_", "").isalnum()
                                               and not is_number(first)):
            values = [f.strip() for f in _strip_trailing(fields[1:])]
            if first.upper() == "EVENT":
                event = {"name": values[0] if values else ""}
                if len(values) > 1 and is_number(values[1]):
                    event["frame"] = int(float(values[1])) - 1
                if len(values) > 2 and is_number(values[2]):
                    event["time_s"] = float(values[2])
                out.events.append(event)
            else:
                out.keys[first.upper()] = (index + 1, values)
            continue
        if first.lower() == "frame":
            out.columns = [f.strip() for f in _strip_trailing(fields)]
            out.header_line = index + 1
            data_start = index + 1
        else:
            data_start = index
        break
    if data_start is None or data_start >= len(head.lines) or not head.lines[data_start].strip():
        raise IngestError(f"{path}: header ends without data rows")
    out.data_start = data_start
    out.first_row = head.lines[data_start].rstrip("\r\n").split("\t")
    return out


def _read_rows(path: Path, header: QtmHeader, n_columns: int, what: str,
               text_columns: tuple[int, ...] = ()) -> tuple[np.ndarray, pd.DataFrame | None]:
    """Return the numeric block (F, n_columns) and the text columns; a trailing tab on every row is allowed.

    Text columns (QTM's Type columns) are NaN in the numeric block and come back as a
    frame of ``str`` (NaN where empty), None without text columns.
    """
    encoding = file_encoding(path)
    n_first = len(header.first_row)
    trailing_tab = n_first == n_columns + 1 and not header.first_row[-1].strip()
    n_read = n_columns + 1 if trailing_tab else n_columns
    if n_first > n_read or (n_first > n_columns and not trailing_tab):
        raise IngestError(f"{path}: line {header.data_start + 1}: {len(_strip_trailing(header.first_row))} "
                          f"field(s) but {what} {n_columns}; a column the header does not name would be lost")
    check_last_line(path, "\t", n_columns, encoding, what="row")
    block = read_block(path, skiprows=header.data_start, sep="\t", n_columns=n_read, encoding=encoding,
                       text_columns=text_columns)
    texts = None
    if text_columns:
        texts = block[list(text_columns)]
        block = block.drop(columns=list(text_columns))
        values = np.full((len(block), n_read), np.nan)
        values[:, block.columns.to_numpy()] = block.to_numpy(dtype=float)  # -> (F, n_read)
    else:
        values = block.to_numpy(dtype=float)  # -> (F, n_read)
    if trailing_tab:
        extra = np.isfinite(values[:, n_columns])
        if extra.any():
            row = int(np.flatnonzero(extra)[0])
            raise IngestError(f"{path}: line {header.data_start + 1 + row}: {n_columns + 1} field(s) but "
                              f"{what} {n_columns}; a column the header does not name would be lost")
        values = values[:, :n_columns]
    return values, texts


def _check_frames(path: Path, header: QtmHeader, n_frames: int, accept_truncated: bool) -> dict | None:
    """Apply the truncation policy to ``NO_OF_FRAMES``; return the record of an accepted cut file."""
    if n_frames == 0:
        raise IngestError(f"{path}: no data rows")
    declared = _optional_int(header, "NO_OF_FRAMES", path)
    where = f"line {header.line('NO_OF_FRAMES')}: " if declared is not None else ""
    return check_declared_frames(path, "NO_OF_FRAMES", declared, n_frames, accept_truncated=accept_truncated,
                                 where=where)


def _frame_time(path: Path, header: QtmHeader, values: np.ndarray, has_frame: bool,
                rate: float) -> tuple[np.ndarray, np.ndarray]:
    if not has_frame:
        frame = np.arange(values.shape[0], dtype=np.int64)
        return frame, frame / rate
    frame = values[:, 0]
    if not np.isfinite(frame).all():
        raise IngestError(f"{path}: line "
                          f"{header.data_start + 1 + int(np.flatnonzero(~np.isfinite(frame))[0])}, "
                          "column 1: empty Frame cell")
    return frame.astype(np.int64) - 1, values[:, 1]


def _metadata(header: QtmHeader) -> dict:
    meta: dict = {"instrument": "Qualisys QTM"}
    for key, name in (("FILE_VERSION", "file_version"), ("NO_OF_CAMERAS", "cameras"),
                      ("DESCRIPTION", "description"), ("DATA_INCLUDED", "data_included")):
        if header.values(key):
            meta[name] = header.values(key)[0]
    if header.values("TIME_STAMP"):
        meta["time_stamp"] = header.values("TIME_STAMP")[0]
    if header.events:
        meta["events"] = header.events
    return meta


def _declared_names(header, path: Path, key: str, noun: str, kind: str,
                    other: tuple[str, str, str]) -> tuple[list[str], int, float]:
    """Return the ``<key>_NAMES`` of a QTM header (checked against its count), their line and the rate (Hz).

    ``key`` is ``MARKER`` (3D export) or ``BODY`` (6D export); ``other`` names the other
    export (key, kind, format) for the hint when the file is that one instead.
    """
    names_key, count_key = f"{key}_NAMES", f"NO_OF_{'BODIES' if key == 'BODY' else key + 'S'}"
    if names_key not in header.keys:
        other_key, other_kind, other_format = other
        extra = (f" (a {other_kind} export: read it with format {other_format})"
                 if f"{other_key}_NAMES" in header.keys else "")
        raise IngestError(f"{path}: no {names_key} line in the header; "
                          f"not a Qualisys {kind} TSV export{extra}")
    names_line = header.line(names_key)
    names = [n for n in header.values(names_key) if n]
    rate = _positive_number(header, "FREQUENCY", path)
    n_declared = _optional_int(header, count_key, path)
    if n_declared is not None and n_declared != len(names):
        raise IngestError(f"{path}: line {header.line(count_key)}: {count_key} is {n_declared} but "
                          f"{names_key} (line {names_line}) lists {len(names)}")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise IngestError(f"{path}: line {names_line}: {names_key}: duplicate {noun} name(s) "
                          f"{', '.join(duplicates)}")
    return names, names_line, rate


def read_qualisys_tsv(path: str | os.PathLike[str], *, units: str | None = None,
                      layout_groups: dict[str, list[str]] | None = None,
                      accept_truncated: bool = False) -> TargetTable:
    """Read a QTM 3D TSV export.

    Beside each marker's ``X Y Z`` columns the column header may hold a ``<name> Type``
    column (QTM's "Include type information": measured, gap-filled, virtual or edited
    per frame) and a ``<name> Residual`` column, for any mix of markers; the types become
    the table's ``sample_type`` column (:data:`SAMPLE_TYPES`), the residuals are checked
    as numbers and not kept.

    Parameters
    ----------
    path : path-like
    units : str or None
        Unit of the coordinates (QTM writes mm; default mm).
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.
    accept_truncated : bool
        Read a file with fewer rows than ``NO_OF_FRAMES`` (with a warning and a
        ``metadata["truncated"]`` record) instead of refusing it.

    Returns
    -------
    TargetTable
        ``metadata`` holds the file version, camera count, time stamp and events.
    """
    path = Path(path)
    header = read_qtm_header(path)
    names, names_line, rate = _declared_names(header, path, "MARKER", "marker", "3D",
                                              other=("BODY", "6D", "qualisys-6d-tsv"))
    columns = _marker_columns(header, names, path)
    if header.columns is not None:
        n_columns = len(header.columns)
        what = f"the column header (line {header.header_line}) names"
    else:
        n_columns = 3 * len(names)
        what = f"MARKER_NAMES (line {names_line}) lists {len(names)} marker(s), 3 coordinates each:"
    typed = {m: c for m, c in enumerate(columns.types) if c >= 0}
    values, texts = _read_rows(path, header, n_columns, what, tuple(typed.values()))
    n_frames = values.shape[0]
    truncated = _check_frames(path, header, n_frames, accept_truncated)
    frame, time_s = _frame_time(path, header, values, columns.has_frame, rate)
    xyz = values[:, columns.xyz].reshape(n_frames, len(names), 3)  # -> (F, n, 3)
    factor = length_unit_factor(units, "units=") if units else 1.0
    xyz = xyz * factor
    visible = ~missing_points(xyz, names, path, header.data_start + 1) & ~(xyz == 0.0).all(axis=2)
    sample_type = None
    if typed:
        sample_type = np.full((n_frames, len(names)), TYPE_NOT_STATED, dtype=np.uint8)  # -> (F, n)
        for m, column in typed.items():
            sample_type[:, m] = _sample_types(texts[column], visible[:, m], path, header, names[m],
                                              column)
    unit_note = f"unit {units} from units=" if units else "QTM exports mm"
    data_start = header.data_start

    def locate(frame_pos: int, target_pos: int, key: str) -> str:
        return f"line {data_start + 1 + frame_pos}, marker {names[target_pos]!r} {key.upper()}"

    warnings = [truncation_warning(truncated)] if truncated else []
    table = build_table_from_dense(frame, time_s, names, xyz, visible, path=path, format="qualisys-tsv",
                                   locate=locate, unit_note=unit_note, layout_groups=layout_groups,
                                   warnings=warnings, sample_type=sample_type)
    meta = _metadata(header)
    if truncated:
        meta["truncated"] = [truncated]
    return replace(table, metadata=meta)


#: QTM's trajectory types (QTM manual, "Data in Trajectory info windows") -> sample-type code;
#: the Twin-file variants ("Measured Secondary", older "Measured slave") are the same kinds
_QTM_TYPES = {"measured": 0, "gap-filled": 1, "gap filled": 1, "gapfilled": 1, "virtual": 2, "edited": 3}


def _sample_types(cells: pd.Series, visible: np.ndarray, path: Path, header: QtmHeader, name: str,
                  column: int) -> np.ndarray:
    """Sample-type codes (F,) of one marker's Type column; an unknown type is an error naming its line."""
    text = cells.fillna("").astype(str).str.strip().str.lower()
    text = text.str.replace(r"\s+(secondary|slave)$", "", regex=True)
    codes = text.map(_QTM_TYPES)
    unknown = codes.isna().to_numpy() & (text != "").to_numpy()
    if unknown.any():
        row = int(np.flatnonzero(unknown)[0])
        raise IngestError(f"{path}: line {header.data_start + 1 + row}, column {column + 1} "
                          f"({name!r} Type): {cells.iloc[row]!r} is not a QTM trajectory type (Measured, "
                          "Gap-filled, Virtual, Edited)")
    out = codes.fillna(TYPE_NOT_STATED).to_numpy(dtype=np.uint8)
    return np.where(visible, out, TYPE_NOT_STATED)


@dataclass(frozen=True)
class _MarkerColumns:
    """Where each marker's columns are: ``xyz`` (3 n,) positions, ``types`` (n,) Type column or -1."""

    xyz: np.ndarray
    types: list[int]
    has_frame: bool


def _marker_columns(header: QtmHeader, names: list[str], path: Path) -> _MarkerColumns:
    """Column positions of (marker, axis) in MARKER_NAMES order, the Type columns, whether Frame/Time lead.

    A marker's ``<name> Type`` and ``<name> Residual`` columns may appear or not, for any
    marker; any other column is an error.
    """
    columns = header.columns
    if columns is None:
        return _MarkerColumns(np.arange(3 * len(names)), [-1] * len(names), False)
    line = header.header_line
    has_time = len(columns) > 1 and columns[1].strip().lower() == "time"
    if not has_time:
        raise IngestError(f"{path}: line {line}: expected 'Frame<TAB>Time' to start the column header")
    lookup = {_column_key(name): i for i, name in enumerate(columns)}
    positions, types, extras = [], [], []
    for name in names:
        for axis in "XYZ":
            key = _column_key(f"{name} {axis}")
            if key not in lookup:
                raise IngestError(f"{path}: line {line}: column '{name} {axis}' missing from the header")
            positions.append(lookup[key])
        types.append(lookup.get(_column_key(f"{name} Type"), -1))
        extras.append(lookup.get(_column_key(f"{name} Residual"), -1))
    used = set(positions) | {c for c in types + extras if c >= 0}
    unused = sorted(set(range(2, len(columns))) - used)
    if unused:
        in_header = {c[:-2] for c in columns[2:] if c[-2:] in (" X", " Y", " Z")}
        unknown = sorted(in_header - set(names))
        detail = (f"the column header holds {len(in_header)} marker(s) but MARKER_NAMES (line "
                  f"{header.line('MARKER_NAMES')}) lists {len(names)}; not in MARKER_NAMES: "
                  f"{', '.join(repr(u) for u in unknown)}") if unknown else (
            f"column(s) {', '.join(repr(columns[i]) for i in unused[:5])} are not the coordinates, Type or "
            "Residual of a listed marker")
        raise IngestError(f"{path}: line {line}, column {unused[0] + 1}: {detail}")
    return _MarkerColumns(np.asarray(positions), types, True)


def _column_key(label: str) -> str:
    """Return a column label without case and runs of spaces (name ``'B1 '``: ``'B1  X'`` is ``b1 x``)."""
    return " ".join(label.split()).lower()


def _positive_number(header: QtmHeader, key: str, path: Path) -> float:
    try:
        value = float(header.values(key)[0])
    except (IndexError, ValueError):
        raise IngestError(f"{path}: {key} missing or not a number") from None
    if not np.isfinite(value) or value <= 0:
        raise IngestError(f"{path}: line {header.line(key)}: {key} is {value}; expected a positive rate in "
                          "Hz")
    return value


def _optional_int(header: QtmHeader, key: str, path: Path) -> int | None:
    if key not in header.keys:
        return None
    try:
        return int(header.values(key)[0])
    except (IndexError, ValueError):
        raise IngestError(f"{path}: line {header.line(key)}: {key} is {header.values(key)[:1]}; expected an "
                          "integer") from None


# ---------------------------------------------------------------------------------------------- 6D


def read_qualisys_6d_tsv(path: str | os.PathLike[str], *, units: str | None = None,
                         accept_truncated: bool = False) -> dict[str, InstrumentPoses]:
    """Read a QTM 6D TSV export (rigid bodies) as instrument poses.

    Parameters
    ----------
    path : path-like
    units : str or None
        Length unit of the positions (QTM writes mm; default mm).
    accept_truncated : bool
        Read a file with fewer rows than ``NO_OF_FRAMES`` (with a warning and a
        ``metadata["truncated"]`` record) instead of refusing it.

    Returns
    -------
    dict of str to InstrumentPoses
        One entry per body of ``BODY_NAMES``, in file order: ``body2QTM-global`` poses,
        NaN where the body is not tracked; ``quality["residual_mm"]`` is QTM's residual.
        QTM gives no pose uncertainty (``sigma`` is None).
    """
    path = Path(path)
    header = read_qtm_header(path)
    names, names_line, rate = _declared_names(header, path, "BODY", "body", "6D",
                                              other=("MARKER", "3D", "qualisys-tsv"))
    groups, has_frame, n_columns = _body_columns(header, names, path)
    what = (f"the column header (line {header.header_line}) names" if header.columns is not None else
            f"BODY_NAMES (line {names_line}) with {len(names)} bod(y/ies) needs")
    values, _ = _read_rows(path, header, n_columns, what)
    n_frames = values.shape[0]
    truncated = _check_frames(path, header, n_frames, accept_truncated)
    frame, time_s = _frame_time(path, header, values, has_frame, rate)
    factor = length_unit_factor(units, "units=") if units else 1.0
    meta = _metadata(header)
    if truncated:
        meta["truncated"] = [truncated]
    bodies: dict[str, InstrumentPoses] = {}
    for name in names:
        cols = groups[name]
        position = values[:, [cols["X"], cols["Y"], cols["Z"]]] * factor  # -> (F, 3)
        residual = values[:, cols["Residual"]] if "Residual" in cols else np.full(n_frames, np.nan)
        warnings: list[str] = []
        has_matrix = all(f"Rot[{i}]" in cols for i in range(9))
        has_rpy = all(k in cols for k in ("Roll", "Pitch", "Yaw"))
        if not has_matrix and not has_rpy:
            raise IngestError(f"{path}: line {header.header_line}: body {name!r} has neither Roll/Pitch/Yaw "
                              "nor Rot[0]..Rot[8] columns")
        if truncated:
            warnings.append(truncation_warning(truncated))
        rpy = values[:, [cols["Roll"], cols["Pitch"], cols["Yaw"]]] if has_rpy else None
        if has_matrix:
            rot = values[:, [cols[f"Rot[{i}]"] for i in range(9)]].reshape(n_frames, 3, 3).transpose(0, 2, 1)
            untracked = (~np.isfinite(rot.reshape(n_frames, 9)).all(axis=1) | (rot == 0).all(axis=(1, 2))
                         | ~np.isfinite(position).all(axis=1))
            rot = np.where(untracked[:, None, None], np.nan, rot)
            pos = np.where(untracked[:, None], np.nan, position)
            poses = InstrumentPoses.from_matrices(name, frame, time_s, pos, rot)
            convention = "rotation matrix Rot[0..8], column by column"
            if rpy is not None:
                warnings += _check_rpy(path, name, poses, rpy, header.data_start)
        else:
            untracked = ~np.isfinite(rpy).all(axis=1) | ~np.isfinite(position).all(axis=1) | (
                (position == 0).all(axis=1) & (rpy == 0).all(axis=1))
            pos = np.where(untracked[:, None], np.nan, position)
            angles = np.where(untracked[:, None], np.nan, rpy)
            poses = InstrumentPoses.from_euler(name, frame, time_s, pos, angles, sequence="XYZ")
            convention = "roll, pitch, yaw read as QTM's standard R = Rx(roll) Ry(pitch) Rz(yaw)"
            warnings.append(f"{path}: body {name!r}: no rotation matrix in the export; roll/pitch/yaw read "
                            "as QTM's standard definition (a project with custom Euler angles exports other "
                            "angles)")
        residual = np.where(untracked | (residual < 0), np.nan, residual)
        n_untracked = int(untracked.sum())
        if n_untracked:
            warnings.append(f"{path}: body {name!r} not tracked in {n_untracked} of {n_frames} frame(s)")
        bodies[name] = replace(
            poses, source=[str(path)], format="qualisys-6d-tsv", instrument_frame="QTM global",
            uncertainty_note="QTM 6D exports give no pose uncertainty; the residual (mm) is kept as quality",
            quality={"residual_mm": residual}, warnings=warnings,
            metadata={**meta, "rotation": convention, "length_unit": units or "mm"})
    return bodies


def _check_rpy(path: Path, name: str, poses: InstrumentPoses, rpy: np.ndarray, data_start: int) -> list[str]:
    """Warn when the exported angles are not QTM's standard ones for the matrix (custom Euler setup)."""
    from scipy.spatial.transform import Rotation

    ok = poses.tracked & np.isfinite(rpy).all(axis=1)
    if not ok.any():
        return []
    expected = Rotation.from_euler("XYZ", rpy[ok], degrees=True).as_matrix()
    deviation = np.abs(expected - poses.matrices()[ok, :3, :3]).max(axis=(1, 2))
    if float(deviation.max()) > 1e-3:
        row = int(np.flatnonzero(ok)[int(np.argmax(deviation))])
        return [f"{path}: line {data_start + 1 + row}: body {name!r}: Roll/Pitch/Yaw disagree with the "
                "rotation matrix under QTM's standard definition (custom Euler angles?); the matrix is used"]
    return []


def _body_columns(header: QtmHeader, names: list[str], path: Path
                  ) -> tuple[dict[str, dict[str, int]], bool, int]:
    """Per body: label -> column; whether Frame/Time lead; the number of columns."""
    columns = header.columns
    if columns is None:
        n_fields = len(_strip_trailing(header.first_row))
        for per_body, labels in ((16, BODY_LABELS), (7, BODY_LABELS[:7])):
            for lead in (2, 0):
                if n_fields == lead + per_body * len(names):
                    groups = {name: {lab: lead + b * per_body + k for k, lab in enumerate(labels)}
                              for b, name in enumerate(names)}
                    return groups, lead == 2, n_fields
        raise IngestError(f"{path}: line {header.data_start + 1}: {n_fields} field(s) do not fit "
                          f"{len(names)} bod(y/ies) of 16 or 7 columns; export with the column header")
    line = header.header_line
    if len(columns) < 2 or columns[1].strip().lower() != "time":
        raise IngestError(f"{path}: line {line}: expected 'Frame<TAB>Time' to start the column header")
    groups: dict[str, dict[str, int]] = {}
    current: str | None = None
    pending = list(names)
    for position in range(2, len(columns)):
        text = columns[position]
        label = text
        starts = [n for n in pending if text == f"{n} X"]
        if starts:
            current = starts[0]
            pending.remove(current)
            groups[current] = {}
            label = "X"
        elif current is not None and text.startswith(f"{current} "):
            label = text[len(current) + 1:]
        if current is None or label not in BODY_LABELS:
            raise IngestError(f"{path}: line {line}, column {position + 1}: {text!r} is not a column of a "
                              f"body of BODY_NAMES (line {header.line('BODY_NAMES')})")
        if label in groups[current]:
            raise IngestError(f"{path}: line {line}, column {position + 1}: {text!r} repeats a column of "
                              f"body {current!r}")
        groups[current][label] = position
    if pending:
        raise IngestError(f"{path}: line {line}: no columns for bod(y/ies) "
                          f"{', '.join(repr(p) for p in pending)} "
                          f"of BODY_NAMES (line {header.line('BODY_NAMES')})")
    for name, cols in groups.items():
        lacking = [lab for lab in ("X", "Y", "Z") if lab not in cols]
        if lacking:
            raise IngestError(f"{path}: line {line}: body {name!r} lacks column(s) {', '.join(lacking)}")
    return groups, True, len(columns)


# ---------------------------------------------------------------------------------------------- writers


def write_qualisys_tsv(table: TargetTable, path: str | os.PathLike[str], ids: list[str] | None = None,
                       missing: str = "zeros", digits: int = 10) -> Path:
    """Write a table as a QTM 3D TSV export, atomically (as QTM 2023 writes it: ``FILE_VERSION`` first).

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
        "FILE_VERSION\t2.0.0", f"NO_OF_FRAMES\t{len(frame)}", "NO_OF_CAMERAS\t8",
        f"NO_OF_MARKERS\t{len(ids)}",
        f"FREQUENCY\t{rate:.10g}", "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0", "DESCRIPTION\t--",
        "TIME_STAMP\t2026-01-01, 00:00:00.000\t0.000", "DATA_INCLUDED\t3D",
        "MARKER_NAMES\t" + "\t".join(ids), "TRAJECTORY_TYPES\t" + "\t".join(["Measured"] * len(ids)),
        "\t".join(["Frame", "Time", *(f"{name} {axis}" for name in ids for axis in "XYZ")]) + "\t",
    ]
    flat = xyz.reshape(len(frame), 3 * len(ids))  # -> (F, 3 n)
    if missing == "zeros":
        flat = np.where(np.isnan(flat), 0.0, flat)
    body = pd.DataFrame(flat)
    body.insert(0, "time", time_s)
    body.insert(0, "frame", frame + 1)
    return write_text_atomic(path, lines, body, delimiter="\t", digits=digits)


def write_qualisys_6d_tsv(bodies: list[InstrumentPoses], path: str | os.PathLike[str],
                          digits: int = 6) -> Path:
    """Write body poses as a QTM 6D TSV export, atomically.

    Every body carries ``X Y Z Roll Pitch Yaw Residual Rot[0]..Rot[8]`` (QTM's
    standard angles, the matrix column by column); untracked frames are NaN, as QTM
    writes them. All bodies must share frames and times.

    Parameters
    ----------
    bodies : list of InstrumentPoses
    path : path-like
    digits : int

    Returns
    -------
    Path
    """
    from scipy.spatial.transform import Rotation

    if not bodies:
        raise IngestError("write_qualisys_6d_tsv: no body to write")
    first = bodies[0]
    for body in bodies[1:]:
        if not np.array_equal(body.frame, first.frame):
            raise IngestError(f"write_qualisys_6d_tsv: body {body.body!r} has other frames than "
                              f"{first.body!r}")
    rate = uniform_rate_hz(first.time_s, "write_qualisys_6d_tsv")
    names = [b.body for b in bodies]
    lines = [
        "FILE_VERSION\t2.0.0", f"NO_OF_FRAMES\t{len(first)}", "NO_OF_CAMERAS\t8",
        f"NO_OF_BODIES\t{len(bodies)}",
        f"FREQUENCY\t{rate:.10g}", "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0", "DESCRIPTION\t--",
        "TIME_STAMP\t2026-01-01, 00:00:00.000\t0.000", "DATA_INCLUDED\t6D", "BODY_NAMES\t" + "\t".join(names),
        "\t".join(["Frame", "Time", *(f"{lab if k else n + ' X'}" for n in names
                                      for k, lab in enumerate(BODY_LABELS))]) + "\t",
    ]
    columns: dict[str, np.ndarray] = {"frame": first.frame + 1, "time": first.time_s}
    for b, body in enumerate(bodies):
        matrices = body.matrices()[:, :3, :3]  # -> (F, 3, 3)
        rpy = np.full((len(body), 3), np.nan)
        tracked = body.tracked
        if tracked.any():
            rpy[tracked] = Rotation.from_matrix(matrices[tracked]).as_euler("XYZ", degrees=True)
        residual = body.quality.get("residual_mm", np.where(tracked, 0.0, np.nan))
        block = np.column_stack([body.poses[:, :3], rpy, residual,
                                 matrices.transpose(0, 2, 1).reshape(len(body), 9)])  # -> (F, 16)
        for k in range(16):
            columns[f"{b}_{k}"] = block[:, k]
    return write_text_atomic(path, lines, pd.DataFrame(columns), delimiter="\t", digits=digits, na_rep="NaN")
