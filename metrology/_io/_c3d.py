"""The ``c3d`` format, read and written through ezc3d (the reference C3D implementation).

Point labels are target IDs; ``POINT:UNITS`` (mm, m, ...) and ``POINT:RATE`` are
honoured, and the header's first frame number sets the frame numbers and the time
(``time_s = frame / rate``). A residual of -1 (or NaN coordinates) marks a missing
point: such points become absent rows, never zeros. C3D stores coordinates as
float32, so a written file keeps about 7 significant digits.

A data block shorter than the frame range the file header declares (a cut file:
ezc3d shortens the frame count silently) follows the one truncation policy
(:mod:`._truncation`): refused, or read with a warning under ``accept_truncated``.
Repeated labels (a real lab quirk) are read as ``NAME``, ``NAME#2``, ... with a
warning. Files written on SGI/MIPS machines (big-endian) are refused with a message
saying so (the C3D library does not read them).

OptiTrack Motive writes parameter records whose "offset to the next record" word does
not point at the next record (ezc3d issue 233: "Bad c3d formatting"); the records
themselves follow one another as the standard lays them out (ezc3d 1.7 says "The
format is not standard"). Such a file is read
again with ezc3d's ``ignore_bad_formatting`` (which walks the records one after the
other and skips that check), with a one-line warning naming the first record whose
offset is wrong (:func:`_misplaced_offset`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .._exceptions import IngestError
from ._sniff import length_unit_factor
from ._source import source
from ._table import TargetTable
from ._truncation import check_declared_frames, truncation_warning
from ._validate import build_table_from_dense
from ._writers import uniform_rate_hz


def _labels(parameters: dict) -> list[str]:
    """POINT:LABELS plus the LABELS2, LABELS3 ... continuation parameters (files with > 255 points)."""
    point = parameters["POINT"]
    labels = list(point["LABELS"]["value"]) if "LABELS" in point else []
    extra = 2
    while f"LABELS{extra}" in point:
        labels += list(point[f"LABELS{extra}"]["value"])
        extra += 1
    return [str(label).strip() for label in labels]


def _declared_frames(path: Path) -> tuple[int, int] | None:
    """First and last frame of the 512-byte file header, in the file's byte order; None if unreadable.

    Raises for SGI/MIPS (processor type 86) files, which the C3D library cannot read.
    """
    data = source(path).data
    header = data[:512]
    if len(header) < 12:
        return None
    at = max(0, (header[0] - 1) * 512) + 3
    processor = data[at:at + 1]
    if processor and processor[0] == 86:
        raise IngestError(f"{path}: a C3D file written on an SGI/MIPS machine (big-endian, processor type "
                          "86); "
                          "the C3D library reads only Intel and DEC files: convert it to Intel format first "
                          "(e.g. with the c3d.org tools)")
    first = int.from_bytes(header[6:8], "little")
    last = int.from_bytes(header[8:10], "little")
    if last < first or first == 0:
        return None
    return first, last


def _disambiguate(labels: list[str], path: Path, strip_prefix: bool) -> tuple[list[str], list[str]]:
    """Repeated labels -> ``NAME``, ``NAME#2`` ... and one warning naming them."""
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label}#{seen[label]}")
    repeated = sorted(label for label, count in seen.items() if count > 1)
    if not repeated:
        return out, []
    listed = ", ".join(f"{r!r} x{seen[r]}" for r in repeated[:8]) + (
        f" and {len(repeated) - 8} more" if len(repeated) > 8 else "")
    return out, [f"{path}: POINT:LABELS repeat{' after strip_prefix' if strip_prefix else ''}: {listed}; "
                 "read as NAME, NAME#2, ... in file order"]


@dataclass(frozen=True)
class _C3DPoints:
    """The 3D points of one C3D file, before validation: dense per-frame arrays and what they mean."""

    path: Path
    frame: np.ndarray  # (F,) int64, from the header's first frame
    time_s: np.ndarray  # (F,)
    labels: list[str]  # (n,)
    xyz: np.ndarray  # (F, n, 3) mm
    visible: np.ndarray  # (F, n) bool
    rate_hz: float
    unit_note: str
    warnings: list[str]
    truncated: dict | None = None  # the record of an accepted cut file


def read_c3d(path: str | os.PathLike[str], *, units: str | None = None, strip_prefix: bool = False,
             layout_groups: dict[str, list[str]] | None = None, accept_truncated: bool = False
             ) -> TargetTable:
    """Read the 3D points of a C3D file.

    Parameters
    ----------
    path : path-like
    units : str or None
        Must agree with ``POINT:UNITS`` when given; used when the file has none.
    strip_prefix : bool
        Drop a ``subject:`` prefix from the labels (Vicon), e.g. ``boite:gauche_ext``
        -> ``gauche_ext``. Labels are kept as they are by default.
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.
    accept_truncated : bool
        Read a file whose data block holds fewer frames than its header declares (with a
        warning and a ``metadata["truncated"]`` record) instead of refusing it.

    Returns
    -------
    TargetTable
    """
    points = _read_points(Path(path), units, strip_prefix, accept_truncated)
    frame, labels = points.frame, points.labels

    def locate(frame_pos: int, target_pos: int, key: str) -> str:
        return f"frame {int(frame[frame_pos])}, point {labels[target_pos]!r}, {key}"

    table = build_table_from_dense(frame, points.time_s, labels, points.xyz, points.visible, path=points.path,
                                   format="c3d", locate=locate, unit_note=points.unit_note,
                                   warnings=points.warnings, layout_groups=layout_groups)
    return replace(table, metadata=_c3d_metadata([points]))


def _c3d_metadata(parts: Sequence[_C3DPoints]) -> dict:
    """Table metadata of C3D parts: the truncation records of accepted cut files."""
    truncated = [part.truncated for part in parts if part.truncated]
    return {"truncated": truncated} if truncated else {}


def read_c3d_files(paths: Sequence[str | os.PathLike[str]], *, units: str | None = None,
                   strip_prefix: bool = False, layout_groups: dict[str, list[str]] | None = None,
                   accept_truncated: bool = False) -> TargetTable:
    """Read the parts of one capture, several C3D files, as one table in time order.

    A long capture is often exported in parts whose header frame numbers continue
    (part 2 starts at frame 3001). The parts must have one rate and one set of point
    labels and must not overlap in frames; they are concatenated in frame order
    (whatever order they are given in) and every file is a source of the table.
    Files that overlap (separate takes, each from frame 1) are refused: each is a run.

    Parameters
    ----------
    paths : sequence of path-like
    units, strip_prefix, layout_groups, accept_truncated
        As in :func:`read_c3d`.

    Returns
    -------
    TargetTable
        ``source`` lists the files in frame order.
    """
    paths = [Path(p) for p in paths]
    if len(paths) == 1:
        return read_c3d(paths[0], units=units, strip_prefix=strip_prefix, layout_groups=layout_groups,
                        accept_truncated=accept_truncated)
    parts = sorted((_read_points(p, units, strip_prefix, accept_truncated) for p in paths),
                   key=lambda part: int(part.frame[0]))
    first = parts[0]
    for part in parts[1:]:
        if part.rate_hz != first.rate_hz:
            raise IngestError(f"{part.path}: rate {part.rate_hz:g} Hz, but {first.path.name} has "
                              f"{first.rate_hz:g} Hz: not parts of one capture (ingest each into its own "
                              "run)")
        if set(part.labels) != set(first.labels) or len(part.labels) != len(first.labels):
            extra = sorted(set(part.labels) - set(first.labels))
            lacking = sorted(set(first.labels) - set(part.labels))
            detail = "; ".join(text for text in (f"not in {first.path.name}: {', '.join(extra[:6])}" if extra
                                                 else "", f"missing: {', '.join(lacking[:6])}" if lacking
                                                 else "") if text) or "labels repeat differently"
            raise IngestError(f"{part.path}: other point labels than {first.path.name} ({detail}): not parts "
                              "of one capture (ingest each into its own run)")
    for before, after in zip(parts, parts[1:], strict=False):
        if int(after.frame[0]) <= int(before.frame[-1]):
            raise IngestError(
                f"{after.path}: frames {int(after.frame[0])} to {int(after.frame[-1])} overlap "
                f"{before.path.name}'s frames {int(before.frame[0])} to {int(before.frame[-1])}: separate "
                "takes, not parts of one capture; ingest each into its own run")
    order = [[part.labels.index(label) for label in first.labels] for part in parts]  # -> first's order
    frame = np.concatenate([part.frame for part in parts])
    time_s = np.concatenate([part.time_s for part in parts])
    xyz = np.concatenate([part.xyz[:, cols] for part, cols in zip(parts, order, strict=True)])
    visible = np.concatenate([part.visible[:, cols] for part, cols in zip(parts, order, strict=True)])
    file_of_frame = np.repeat(np.arange(len(parts)), [len(part.frame) for part in parts])
    labels = first.labels
    notes = sorted({part.unit_note for part in parts})
    warnings = [w for part in parts for w in part.warnings]
    gaps = [(b, a) for b, a in zip(parts, parts[1:], strict=False) if int(a.frame[0]) > int(b.frame[-1]) + 1]
    warnings += [f"{a.path}: frames {int(b.frame[-1]) + 1} to {int(a.frame[0]) - 1} are in none of the files "
                 f"(a gap between {b.path.name} and {a.path.name})" for b, a in gaps]

    def locate(frame_pos: int, target_pos: int, key: str) -> str:
        name = parts[int(file_of_frame[frame_pos])].path.name
        return f"{name}: frame {int(frame[frame_pos])}, point {labels[target_pos]!r}, {key}"

    where = first.path.parent if len({p.parent for p in paths}) == 1 else first.path
    table = build_table_from_dense(frame, time_s, labels, xyz, visible, path=where, format="c3d",
                                   locate=locate, unit_note="; ".join(notes), warnings=warnings,
                                   layout_groups=layout_groups)
    return replace(table, source=[str(part.path) for part in parts], metadata=_c3d_metadata(parts))


def _read_points(path: Path, units: str | None, strip_prefix: bool, accept_truncated: bool) -> _C3DPoints:
    """Read the 3D points of one C3D file with their labels, rate, unit and warnings."""
    import ezc3d

    if not path.is_file():
        raise IngestError(f"{path}: no such file")
    magic = source(path).data[:2]  # (ezc3d reads the file itself, in C++: the one read outside Python)
    if len(magic) < 2 or magic[1] != 0x50:
        raise IngestError(f"{path}: not a C3D file (byte 2 is not the C3D key 0x50)")
    declared = _declared_frames(path)
    format_warnings: list[str] = []
    try:
        c3d = ezc3d.c3d(str(path), extract_forceplat_data=False)
    except Exception as exc:  # noqa: BLE001 - ezc3d raises bare RuntimeError/IOError on corrupt files
        said = str(exc).lower()  # ezc3d 1.7: "The format is not standard ..."; older: "Bad c3d formatting"
        bad_layout = "not standard" in said or "bad c3d formatting" in said
        misplaced = _misplaced_offset(path) if bad_layout else None
        if misplaced is None:
            first_line = str(exc).splitlines()[0] if str(exc) else exc
            raise IngestError(f"{path}: unreadable C3D file ({first_line})") from None
        try:
            c3d = ezc3d.c3d(str(path), extract_forceplat_data=False, ignore_bad_formatting=True)
        except Exception as again:  # noqa: BLE001 - as above
            raise IngestError(f"{path}: unreadable C3D file (non-standard parameter section: {misplaced}; "
                              f"{str(again).splitlines()[0] if str(again) else again})") from None
        format_warnings.append(f"{path}: non-standard C3D parameter section ({misplaced}, as OptiTrack "
                               "Motive writes them); read record after record, ignoring the offsets")
    parameters, header = c3d["parameters"], c3d["header"]["points"]
    points = np.asarray(c3d["data"]["points"], dtype=float)  # -> (4, n, F)
    labels = _labels(parameters)
    n_points, n_frames = points.shape[1], points.shape[2]
    if n_points == 0 or n_frames == 0:
        raise IngestError(f"{path}: the C3D file holds no 3D points")
    if len(labels) < n_points:
        labels += [f"point_{i + 1}" for i in range(len(labels), n_points)]
    labels = labels[:n_points]
    if strip_prefix:
        labels = [label.split(":", 1)[1] if ":" in label else label for label in labels]
    labels, duplicate_warnings = _disambiguate(labels, path, strip_prefix)
    file_unit = None
    if "UNITS" in parameters["POINT"] and parameters["POINT"]["UNITS"]["value"]:
        file_unit = str(parameters["POINT"]["UNITS"]["value"][0]).strip() or None
    if file_unit and units and length_unit_factor(file_unit, f"{path}: POINT:UNITS") != length_unit_factor(
            units, "units="):
        raise IngestError(f"{path}: POINT:UNITS is {file_unit!r} but units={units!r} was given")
    unit = file_unit or units
    factor = length_unit_factor(unit, f"{path}: POINT:UNITS") if unit else 1.0
    unit_note = f"unit {unit} from POINT:UNITS" if file_unit else (
        f"unit {unit} from units=" if unit else "no POINT:UNITS, mm assumed")
    rate = float(parameters["POINT"]["RATE"]["value"][0]) if "RATE" in parameters["POINT"] else 0.0
    rate = rate if rate > 0 else float(header["frame_rate"])
    if not np.isfinite(rate) or rate <= 0:
        raise IngestError(f"{path}: POINT:RATE is {rate}; cannot derive time")
    first_frame = int(header["first_frame"])
    frame = first_frame + np.arange(n_frames, dtype=np.int64)
    time_s = frame / rate
    xyz = np.moveaxis(points[:3], 0, -1).transpose(1, 0, 2) * factor  # (3, n, F) -> (F, n, 3)
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)[0].T  # -> (F, n)
    visible = np.isfinite(xyz).all(axis=2) & ~(residuals < 0)
    warnings = format_warnings + ([] if file_unit else [f"{path}: {unit_note}"]) + duplicate_warnings
    truncated = None
    if declared is not None and n_frames < declared[1] - declared[0] + 1:
        truncated = check_declared_frames(
            path, f"the header's frame range {declared[0]} to {declared[1]}", declared[1] - declared[0] + 1,
            n_frames, accept_truncated=accept_truncated)
        warnings.append(truncation_warning(truncated))
    return _C3DPoints(path, frame, time_s, labels, xyz, visible, rate, unit_note, warnings, truncated)


def _misplaced_offset(path: Path) -> str | None:
    """Name the first parameter record whose offset-to-next word does not point at the next record.

    Walks the parameter section as the C3D standard lays it out (c3d.org, "The parameter
    section"): per record the name length (int8, negative when locked), the id (int8,
    negative for a group), the name, the offset to the next record (uint16, counted from
    the offset word), then a group's description or a parameter's type, dimensions,
    data and description. Intel and DEC files store these integers little-endian.

    Returns
    -------
    str or None
        ``"parameter POINT:LABELS: its offset points 6 byte(s) past the next record"``,
        or None when every offset is right (or the section cannot be walked).
    """
    data = bytes(source(path).data)
    if len(data) < 512:
        return None
    start = (data[0] - 1) * 512 if data[0] > 0 else 512
    position = start + 4
    groups: dict[int, str] = {}
    while position + 2 <= len(data):
        n_name = int.from_bytes(data[position:position + 1], "little", signed=True)
        if n_name == 0:
            return None
        ident = int.from_bytes(data[position + 1:position + 2], "little", signed=True)
        name = data[position + 2:position + 2 + abs(n_name)].decode("latin-1").strip()
        offset_at = position + 2 + abs(n_name)
        offset = int.from_bytes(data[offset_at:offset_at + 2], "little")
        cursor = offset_at + 2
        if ident < 0:
            groups[-ident] = name
            what = f"group {name}"
        else:
            size = abs(int.from_bytes(data[cursor:cursor + 1], "little", signed=True))
            n_dims = data[cursor + 1] if cursor + 1 < len(data) else 0
            dims = list(data[cursor + 2:cursor + 2 + n_dims])
            cursor += 2 + n_dims + size * int(np.prod(dims, dtype=np.int64))
            what = f"parameter {groups.get(ident, f'group {ident}')}:{name}"
        if cursor >= len(data):
            return None
        cursor += 1 + data[cursor]  # description length and text
        if offset == 0:  # the last record
            return None
        expected = offset_at + offset
        if expected != cursor:
            ahead = expected - cursor
            return (f"{what}: its offset points {abs(ahead)} byte(s) {'past' if ahead > 0 else 'before'} "
                    "the next record")
        position = cursor
    return None


def write_c3d(table: TargetTable, path: str | os.PathLike[str], ids: list[str] | None = None) -> Path:
    """Write a table as a C3D file (float32 points in mm), atomically.

    Frames are placed by their time on a uniform grid (``frame = round(time_s * rate)``);
    absent targets get NaN coordinates and residual -1.

    Parameters
    ----------
    table : TargetTable
    path : path-like
    ids : list of str or None
        Point labels in order; default: the table's IDs in order of appearance.

    Returns
    -------
    Path
    """
    import ezc3d

    from metro.core import atomic_path

    ids = table.target_ids if ids is None else list(ids)
    if any(len(label) > 32 for label in ids):
        raise IngestError("write_c3d: point labels longer than 32 characters: "
                          f"{[i for i in ids if len(i) > 32]}")
    frame, time_s, xyz, _ = table.as_arrays(ids)
    rate = uniform_rate_hz(time_s, "write_c3d") if len(time_s) > 1 else 1.0
    grid = np.rint(time_s * rate).astype(np.int64)
    first = int(grid[0])
    if first < 0:
        raise IngestError(f"write_c3d: negative first frame time {time_s[0]} s")
    n_frames = int(grid[-1] - first + 1)
    points = np.full((4, len(ids), n_frames), np.nan)
    points[3] = 1.0
    points[:3, :, grid - first] = xyz.transpose(2, 1, 0)  # (F, n, 3) -> (3, n, F)
    residuals = np.zeros((1, len(ids), n_frames))
    missing = ~np.isfinite(points[:3]).all(axis=0)  # -> (n, F)
    residuals[0][missing] = -1.0
    points[:3][:, missing] = np.nan
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(rate)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(ids)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"] = {"residuals": residuals}
    c3d["header"]["points"]["first_frame"] = first
    with atomic_path(path) as tmp:
        c3d.write(str(tmp.with_suffix(".c3d")))
        tmp.with_suffix(".c3d").replace(tmp)
    return Path(path)
