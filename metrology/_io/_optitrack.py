"""The ``optitrack-csv`` format: an OptiTrack Motive CSV export (format versions 1.1 to 1.24).

Layout::

    Format Version,1.21,Take Name,...,Capture Frame Rate,120.000000,Export Frame Rate,120.000000,
        ...,Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global
    (blank line)
    ,,Rigid Body,Rigid Body,...,Rigid Body Marker,...,Marker,...     <- Type (first cell "Type" when newer)
    ,,Rigid Body 1,...,Rigid Body 1_1,...,Unlabeled:108,...          <- Name
    ,,"CF5107FC...",...                                              <- ID
    ,,Rotation,Rotation,Rotation,Rotation,Position,...,Error Per Marker,...  <- quantity
    Frame,Time,X,Y,Z,W,X,Y,Z,,X,Y,Z,,...                             <- axis ("Time (Seconds)" when newer)
    0,0.000000,0.000035,...

``Marker`` and ``Rigid Body Marker`` (the solved, expected marker positions) columns
become targets named as the Name row writes them; ``Rigid Body`` and ``Bone``
columns are bodies, read as instrument poses (:func:`read_optitrack_poses`).
Empty cells are missing. Lengths are in ``Length Units``; rotations are unit
quaternions ``X, Y, Z, W`` or, for an Euler ``Rotation Type`` such as ``XYZ``,
angles in degrees about the body's own axes applied in that order.
"""

from __future__ import annotations

import csv
import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._exceptions import IngestError
from .._instrument_poses import InstrumentPoses
from ._sniff import file_encoding, length_unit_factor, read_head
from ._table import TargetTable
from ._text import check_last_line, read_block, wide_selection
from ._truncation import check_declared_frames, truncation_warning
from ._validate import build_table_from_dense, missing_points
from ._writers import uniform_rate_hz, write_text_atomic

#: Motive's Length Units -> unit symbol
MOTIVE_UNITS = {"meters": "m", "meter": "m", "millimeters": "mm", "millimeter": "mm", "centimeters": "cm",
                "centimeter": "cm"}
TARGET_TYPES = ("Marker", "Rigid Body Marker", "Bone Marker")
BODY_TYPES = ("Rigid Body", "Bone")
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
ERROR_CATEGORIES = ("mean marker error", "error per marker")


@dataclass
class MotiveHeader:
    """The settings and the five header rows of a Motive CSV export.

    Attributes
    ----------
    settings : dict of str to str
        First-row key/value pairs (``Format Version`` -> ``1.21`` ...).
    types, names, ids, categories, axes : list of str
        The Type, Name, ID, category (Position/Rotation/...) and axis rows, one entry per column.
    axis_line : int
        1-based line of the ``Frame,Time,...`` row.
    data_start : int
        Lines before the first data row.
    """

    settings: dict[str, str] = field(default_factory=dict)
    types: list[str] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    ids: list[str] = field(default_factory=list)
    categories: list[str] = field(default_factory=list)
    axes: list[str] = field(default_factory=list)
    axis_line: int = 0
    data_start: int = 0


def read_motive_header(path: Path) -> MotiveHeader:
    """Parse the settings row and the column header rows of a Motive CSV export.

    Parameters
    ----------
    path : Path

    Returns
    -------
    MotiveHeader
    """
    head = read_head(path)
    rows = list(csv.reader(head.lines))
    if not rows or not rows[0] or rows[0][0].strip() != "Format Version":
        raise IngestError(f"{path}: line 1: expected the Motive settings row starting with 'Format Version'")
    settings = {rows[0][i].strip(): rows[0][i + 1].strip() for i in range(0, len(rows[0]) - 1, 2)
                if rows[0][i].strip()}
    axis_index = next((i for i, row in enumerate(rows) if row and row[0].strip() == "Frame"), None)
    if axis_index is None:
        raise IngestError(f"{path}: no 'Frame,Time,...' header row in the first {len(rows)} lines")
    if axis_index + 1 >= len(rows):
        raise IngestError(f"{path}: line {axis_index + 1}: header found but no data rows follow")
    header_rows = [row for row in rows[1:axis_index] if any(c.strip() for c in row)]
    labelled = {row[0].strip(): row for row in header_rows if row[0].strip()}
    if {"Type", "Name"} <= set(labelled):
        types, names = labelled["Type"], labelled["Name"]
        ids = labelled.get("ID", [])
    elif len(header_rows) >= 3:
        types, names, ids = header_rows[0], header_rows[1], header_rows[2]
    else:
        raise IngestError(f"{path}: line {axis_index + 1}: expected the Type, Name and ID rows above it, "
                          f"found {len(header_rows)} row(s)")
    categories = rows[axis_index - 1]
    axes = [a.strip() for a in rows[axis_index]]
    n = len(axes)
    for what, row in (("Type", types), ("Name", names), ("category", categories)):
        if len(row) != n:
            raise IngestError(f"{path}: the {what} row has {len(row)} field(s) but the 'Frame,Time' row "
                              f"(line {axis_index + 1}) has {n}")
    time_name = axes[1].lower() if n > 1 else ""
    if not time_name.startswith("time"):
        raise IngestError(f"{path}: line {axis_index + 1}, column 2: expected 'Time', found "
                          f"{axes[1] if n > 1 else 'nothing'!r}")
    return MotiveHeader(settings=settings, types=[t.strip() for t in types], names=[m.strip() for m in names],
                        ids=[i.strip() for i in ids] + [""] * (n - len(ids)),
                        categories=[c.strip() for c in categories], axes=axes, axis_line=axis_index + 1,
                        data_start=axis_index + 1)


def _unit(path: Path, header: MotiveHeader, units: str | None, warnings: list[str]) -> tuple[float, str]:
    declared = header.settings.get("Length Units")
    if declared:
        symbol = MOTIVE_UNITS.get(declared.lower())
        if symbol is None:
            raise IngestError(f"{path}: line 1: Length Units {declared!r} is not Meters, Centimeters or "
                              "Millimeters")
        if units and length_unit_factor(units, "units=") != length_unit_factor(symbol, "Length Units"):
            raise IngestError(f"{path}: line 1: Length Units is {declared} but units={units!r} was given")
        return length_unit_factor(symbol, "Length Units"), f"unit {symbol} from Length Units"
    if units:
        return length_unit_factor(units, "units="), f"unit {units} from units="
    warnings.append(f"{path}: no Length Units in the settings row; metres assumed (Motive's default)")
    return 1000.0, "no Length Units, m assumed"


def _version_warnings(path: Path, header: MotiveHeader) -> list[str]:
    version = header.settings.get("Format Version", "")
    try:
        major, minor = (int(p) for p in version.split(".")[:2])
    except ValueError:
        return [f"{path}: line 1: Format Version {version!r} not understood; read as 1.2x"]
    if (major, minor) > (1, 24) or major != 1:
        return [f"{path}: line 1: Format Version {version} is newer than 1.24; read as 1.24"]
    return []


def _read_values(path: Path, header: MotiveHeader, columns: list[int], accept_truncated: bool
                 ) -> tuple[np.ndarray, dict[int, int], dict | None]:
    """Parse only the given columns (plus Frame and Time) of the data block.

    The other columns are skipped by the tokenizer and never converted or stored, so a
    take with thousands of unlabelled-marker columns costs the time and memory of the
    columns kept.

    Returns
    -------
    tuple
        The values (F, k), file column -> position in them, and the truncation record of
        an accepted cut file (else None).
    """
    encoding = file_encoding(path)
    n = len(header.axes)
    kept = sorted({0, 1, *columns})
    if not wide_selection(kept, n, ","):  # (a wide selection checks the field count of every row)
        check_last_line(path, ",", n, encoding, what="row")
    block = read_block(path, skiprows=header.data_start, sep=",", n_columns=n, encoding=encoding,
                       usecols=kept)
    values = block[kept].to_numpy(dtype=float)  # -> (F, k)
    del block
    if values.shape[0] == 0:
        raise IngestError(f"{path}: no data rows")
    declared = header.settings.get("Total Exported Frames", "")
    truncated = check_declared_frames(path, "Total Exported Frames",
                                      int(declared) if declared.isdigit() else None, values.shape[0],
                                      accept_truncated=accept_truncated, where="line 1: ")
    bad = ~np.isfinite(values[:, 0])
    if bad.any():
        raise IngestError(f"{path}: line {header.data_start + 1 + int(np.flatnonzero(bad)[0])}, column 1: "
                          "empty Frame cell")
    return values, {c: i for i, c in enumerate(kept)}, truncated


def is_unlabeled(name: str) -> bool:
    """Whether a Motive marker name is an unlabelled marker (``Unlabeled:108``, ``Unlabeled 2003``)."""
    return name.lower().startswith("unlabeled")


def _groups(header: MotiveHeader, types: tuple[str, ...]) -> dict[tuple[str, str], dict[str, int]]:
    """(type, name) -> 'category axis' (lower case) -> column, for the columns of the given types."""
    out: dict[tuple[str, str], dict[str, int]] = {}
    for column in range(2, len(header.axes)):
        kind = header.types[column]
        if kind not in types:
            continue
        key = (kind, header.names[column])
        label = f"{header.categories[column]} {header.axes[column]}".strip().lower()
        out.setdefault(key, {})[label] = column
    return out


def _unique_names(path: Path, names: list[str], what: str) -> tuple[list[str], list[str]]:
    seen: dict[str, int] = {}
    out = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
    repeated = sorted(n for n, c in seen.items() if c > 1)
    warnings = [f"{path}: {what} name(s) {', '.join(repr(r) for r in repeated)} repeat; later ones read as "
                "NAME#2, NAME#3 ..."] if repeated else []
    return out, warnings


def read_optitrack_csv(path: str | os.PathLike[str], *, units: str | None = None,
                       layout_groups: dict[str, list[str]] | None = None,
                       targets: Sequence[str] | None = None, include_unlabeled: bool = False,
                       accept_truncated: bool = False) -> TargetTable:
    """Read the labelled markers and rigid-body markers of a Motive CSV export as targets.

    Only the columns of the markers read are parsed (column selection before parsing).
    Unlabelled markers (``Unlabeled:108`` ...: every short-lived marker of a take gets
    its own columns) are no targets: they are left out, with a warning saying how many,
    unless ``include_unlabeled``.

    Parameters
    ----------
    path : path-like
    units : str or None
        Must agree with ``Length Units`` when given; used when the export has none.
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.
    targets : sequence of str or None
        Read only these markers (by Name-row name); None: every labelled marker.
    include_unlabeled : bool
        Read the unlabelled markers too (uncoded targets whose IDs are assigned later).
    accept_truncated : bool
        Read a file with fewer rows than ``Total Exported Frames`` (with a warning and a
        ``metadata["truncated"]`` record) instead of refusing it.

    Returns
    -------
    TargetTable
        IDs as the Name row writes them (``Rigid Body 1_1``, ``Rigid Body 1:Marker1`` ...);
        ``metadata`` holds the settings row and the column type of each ID.
    """
    path = Path(path)
    header = read_motive_header(path)
    warnings = _version_warnings(path, header)
    factor, unit_note = _unit(path, header, units, warnings)
    groups = _groups(header, TARGET_TYPES)
    if not groups:
        raise IngestError(f"{path}: no Marker or Rigid Body Marker columns (export markers, or read the "
                          "rigid bodies as instrument poses with format optitrack-csv poses)")
    keys = list(groups)
    unlabeled = [name for _, name in keys if is_unlabeled(name)]
    if unlabeled and not include_unlabeled and targets is None:
        keys = [key for key in keys if not is_unlabeled(key[1])]
        warnings.append(f"{path}: {len(unlabeled)} unlabelled marker(s) ({unlabeled[0]} ...) not read: an "
                        "unlabelled marker is no target (label it in Motive, or give a layout to assign IDs)")
    if targets is not None:
        wanted = {str(t) for t in targets}
        keys = [key for key in keys if key[1] in wanted]
    if not keys:
        raise IngestError(f"{path}: no labelled Marker or Rigid Body Marker columns"
                          + (" among the selected targets" if targets is not None else
                             f" ({len(unlabeled)} unlabelled marker(s) only: give a layout to assign their "
                                "IDs)"))
    positions = []
    for kind, name in keys:
        cols = groups[(kind, name)]
        lacking = [a for a in "XYZ" if f"position {a.lower()}" not in cols]
        if lacking:
            raise IngestError(f"{path}: line {header.axis_line}: {kind} {name!r} lacks Position "
                              f"{', '.join(lacking)}")
        positions += [cols[f"position {a}"] for a in "xyz"]
    ids, dup_warnings = _unique_names(path, [name for _, name in keys], "marker")
    warnings += dup_warnings
    values, index_of, truncated = _read_values(path, header, positions, accept_truncated)
    if truncated:
        warnings.append(truncation_warning(truncated))
    n_frames = values.shape[0]
    frame = values[:, index_of[0]].astype(np.int64)
    time_s = values[:, index_of[1]]
    xyz = values[:, [index_of[c] for c in positions]].reshape(n_frames, len(ids), 3) * factor  # -> (F, n, 3)
    del values
    visible = ~missing_points(xyz, ids, path, header.data_start + 1)
    data_start = header.data_start

    def locate(frame_pos: int, target_pos: int, key: str) -> str:
        column = positions[3 * target_pos + ("xyz".index(key) if key in ("x", "y", "z") else 0)] + 1
        return f"line {data_start + 1 + frame_pos}, column {column}, marker {ids[target_pos]!r}"

    table = build_table_from_dense(frame, time_s, ids, xyz, visible, path=path, format="optitrack-csv",
                                   locate=locate, unit_note=unit_note, warnings=warnings,
                                   layout_groups=layout_groups)
    meta: dict[str, Any] = {"instrument": "OptiTrack Motive", "settings": dict(header.settings),
                            "target_types": {i: kind for i, (kind, _) in zip(ids, keys, strict=True)}}
    if truncated:
        meta["truncated"] = [truncated]
    return replace(table, metadata=meta)


def motive_marker_names(path: str | os.PathLike[str]) -> list[str]:
    """Names of the Marker and Rigid Body Marker columns of a Motive CSV export (header rows only)."""
    header = read_motive_header(Path(path))
    return [name for _, name in _groups(header, TARGET_TYPES)]


def read_optitrack_poses(path: str | os.PathLike[str], *, units: str | None = None,
                         accept_truncated: bool = False) -> dict[str, InstrumentPoses]:
    """Read the rigid bodies (and skeleton bones) of a Motive CSV export as instrument poses.

    Parameters
    ----------
    path : path-like
    units : str or None
        Must agree with ``Length Units`` when given.
    accept_truncated : bool
        Read a file with fewer rows than ``Total Exported Frames`` (with a warning and a
        ``metadata["truncated"]`` record) instead of refusing it.

    Returns
    -------
    dict of str to InstrumentPoses
        ``body2Motive-global`` poses in the project convention, NaN where not tracked;
        ``quality["mean_marker_error_mm"]`` where exported. Motive gives no pose
        uncertainty (``sigma`` is None).
    """
    path = Path(path)
    header = read_motive_header(path)
    warnings = _version_warnings(path, header)
    factor, unit_note = _unit(path, header, units, warnings)
    rotation_type = header.settings.get("Rotation Type", "Quaternion")
    if rotation_type != "Quaternion" and rotation_type.upper() not in EULER_ORDERS:
        raise IngestError(f"{path}: line 1: Rotation Type {rotation_type!r} is not Quaternion or one of "
                   f"{', '.join(EULER_ORDERS)}")
    groups = _groups(header, BODY_TYPES)
    if not groups:
        raise IngestError(f"{path}: no Rigid Body columns (export rigid bodies to read instrument poses)")
    names, dup_warnings = _unique_names(path, [name for _, name in groups], "rigid body")
    values, index_of, truncated = _read_values(path, header, [c for cols in groups.values()
                                                              for c in cols.values()], accept_truncated)
    if truncated:
        warnings.append(truncation_warning(truncated))
    frame = values[:, index_of[0]].astype(np.int64)
    time_s = values[:, index_of[1]]
    bodies: dict[str, InstrumentPoses] = {}
    meta: dict[str, Any] = {"instrument": "OptiTrack Motive", "settings": dict(header.settings),
                            "length_unit": unit_note, "rotation_type": rotation_type}
    if truncated:
        meta["truncated"] = [truncated]
    for name, ((kind, _), cols) in zip(names, groups.items(), strict=True):
        body_warnings = list(warnings) + dup_warnings
        rotation_axes = "xyzw" if rotation_type == "Quaternion" else "xyz"
        need = [f"position {a}" for a in "xyz"] + [f"rotation {a}" for a in rotation_axes]
        lacking = [k for k in need if k not in cols]
        if lacking:
            raise IngestError(f"{path}: line {header.axis_line}: {kind} {name!r} lacks column(s) "
                              f"{', '.join(k.title() for k in lacking)} (Rotation Type {rotation_type})")
        position = values[:, [index_of[cols[f"position {a}"]] for a in "xyz"]] * factor
        if rotation_type == "Quaternion":
            quat = values[:, [index_of[cols[f"rotation {a}"]] for a in "xyzw"]]
            poses = InstrumentPoses.from_quaternions(name, frame, time_s, position, quat, scalar_first=False)
            convention = "unit quaternion X, Y, Z, W (scalar last)"
        else:
            order = rotation_type.upper()
            angles = values[:, [index_of[cols[f"rotation {a.lower()}"]] for a in order]]
            poses = InstrumentPoses.from_euler(name, frame, time_s, position, angles, sequence=order)
            convention = f"Euler {order} in deg, about the body's own axes in that order"
            body_warnings.append(f"{path}: rigid body {name!r}: Euler angles ({order}) read as rotations "
                                 "about the body's own axes in that order; export quaternions to avoid the "
                                 "ambiguity")
        quality = {}
        error_col = next((c for label, c in cols.items() if label.startswith(ERROR_CATEGORIES)), None)
        if error_col is not None:
            quality["mean_marker_error_mm"] = np.where(poses.tracked, values[:, index_of[error_col]] * factor,
                                                       np.nan)
        n_untracked = int((~poses.tracked).sum())
        if n_untracked:
            body_warnings.append(f"{path}: rigid body {name!r} not tracked in {n_untracked} of {len(frame)} "
                                 "frame(s)")
        bodies[name] = replace(poses, source=[str(path)], format="optitrack-csv",
                               instrument_frame=f"Motive {header.settings.get('Coordinate Space', 'Global')}",
                               uncertainty_note="Motive exports give no pose uncertainty; the mean marker "
                                                "error (mm) is kept as quality",
                               quality=quality, warnings=body_warnings,
                               metadata={**meta, "rotation": convention, "type": kind})
    return bodies


def write_optitrack_csv(path: str | os.PathLike[str], *, bodies: list[InstrumentPoses] = (),
                        table: TargetTable | None = None, ids: list[str] | None = None,
                        length_units: str = "Meters", digits: int = 9) -> Path:
    """Write rigid bodies and markers as a Motive CSV export (format version 1.21 layout), atomically.

    Parameters
    ----------
    path : path-like
    bodies : list of InstrumentPoses
        Rigid bodies (quaternion ``X, Y, Z, W``, position, mean marker error); untracked
        frames are empty cells.
    table : TargetTable or None
        Markers (``Marker`` columns); absent targets are empty cells.
    ids : list of str or None
        Marker order; default the table's IDs.
    length_units : {"Meters", "Centimeters", "Millimeters"}
    digits : int
        Decimals (in ``length_units``).

    Returns
    -------
    Path
    """
    symbol = MOTIVE_UNITS.get(length_units.lower())
    if symbol is None:
        raise IngestError(f"write_optitrack_csv: length_units={length_units!r}; expected Meters, "
                          "Centimeters or Millimeters")
    scale = 1.0 / length_unit_factor(symbol, "length_units")
    bodies = list(bodies)
    if not bodies and table is None:
        raise IngestError("write_optitrack_csv: nothing to write")
    if table is not None:
        ids = table.target_ids if ids is None else list(ids)
        frame, time_s, xyz, _ = table.as_arrays(ids)
    else:
        frame, time_s, xyz = bodies[0].frame, bodies[0].time_s, None
    for body in bodies:
        if not np.array_equal(body.frame, frame):
            raise IngestError(f"write_optitrack_csv: body {body.body!r} has other frames than the markers")
    rate = uniform_rate_hz(time_s, "write_optitrack_csv")
    types, names, cats, axes = ["", ""], ["", ""], ["", ""], ["Frame", "Time (Seconds)"]
    columns: list[np.ndarray] = [frame.astype(float), time_s]
    for body in bodies:
        quat = body.quaternions(scalar_first=False)
        error = body.quality.get("mean_marker_error_mm", np.where(body.tracked, 0.0, np.nan))
        columns += [quat[:, k] for k in range(4)] + [body.poses[:, k] * scale for k in range(3)]
        columns.append(error * scale)
        types += ["Rigid Body"] * 8
        names += [body.body] * 8
        cats += ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]
        axes += ["X", "Y", "Z", "W", "X", "Y", "Z", ""]
    if xyz is not None:
        for m, name in enumerate(ids):
            columns += [xyz[:, m, k] * scale for k in range(3)]
            types += ["Marker"] * 3
            names += [name] * 3
            cats += ["Position"] * 3
            axes += ["X", "Y", "Z"]
    settings = ["Format Version", "1.21", "Take Name", "metro simulation",
                "Capture Frame Rate", f"{rate:.6f}", "Export Frame Rate", f"{rate:.6f}",
                "Capture Start Time", "2026-01-01 00.00.00.000 AM",
                "Total Frames in Take", str(len(frame)), "Total Exported Frames", str(len(frame)),
                "Rotation Type", "Quaternion", "Length Units", length_units, "Coordinate Space", "Global"]

    def row(cells: list[str]) -> str:
        return ",".join(f'"{c}"' if ("," in c or '"' in c) else c for c in cells)

    id_row = ["", ""] + [hashlib.md5(n.encode("utf-8")).hexdigest().upper() for n in names[2:]]
    lines = [row(settings), "", row(types), row(names), row(id_row), row(cats), row(axes)]
    body = pd.DataFrame({i: c for i, c in enumerate(columns)})
    body[0] = frame.astype(np.int64)
    return write_text_atomic(path, lines, body, delimiter=",", digits=digits)
