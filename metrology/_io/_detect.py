"""Format detection and the one entry point every caller uses: :func:`read_targets`."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence
from pathlib import Path

from .._exceptions import IngestError
from ._sniff import read_head
from ._source import opened, source

FORMATS: tuple[str, ...] = ("points", "points-per-epoch", "qualisys-tsv", "qualisys-6d-tsv", "optitrack-csv",
                            "tracker-csv", "vicon-csv", "c3d", "trc")
#: formats that hold instrument poses of bodies (read with :func:`read_instrument_poses`)
POSE_FORMATS: tuple[str, ...] = ("qualisys-6d-tsv", "optitrack-csv", "tracker-csv")
#: formats that hold targets (read with :func:`read_targets`)
TARGET_FORMATS: tuple[str, ...] = tuple(f for f in FORMATS if f != "qualisys-6d-tsv")


def detect_format(path: str | os.PathLike[str]) -> str:
    """Name the export format of a file, directory or glob pattern.

    Rules, in order: a directory or a glob pattern is ``points-per-epoch``; a
    file whose second byte is the C3D key 0x50 (or named ``*.c3d``) is ``c3d``; a
    text file whose first line starts with a QTM key (``FILE_VERSION``,
    ``NO_OF_FRAMES`` ...) is ``qualisys-6d-tsv`` when its key lines hold
    ``BODY_NAMES`` and no ``MARKER_NAMES``, else ``qualisys-tsv``; one whose first
    line starts with ``Format Version,`` is ``optitrack-csv``; one whose header holds
    ``X [mm]`` with ``U(95)`` or ``Q0`` columns, or ``measurement_x/y/z``, is
    ``tracker-csv``; one with a ``Trajectories`` line within its first lines is
    ``vicon-csv``; one whose first line starts with ``PathFileType`` is ``trc``;
    anything else is read as ``points``.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    str
        One of :data:`FORMATS`.
    """
    text = os.fspath(path)
    if Path(text).is_dir() or any(ch in text for ch in "*?["):
        return "points-per-epoch"
    path = Path(text)
    if not path.exists():
        raise IngestError(f"{path}: no such file")
    with opened(path) as found:  # the read that follows (read_targets) shares this open
        magic = found.data[:2]
        c3d_key = len(magic) == 2 and magic[1] == 0x50 and magic[0] in range(1, 128)
        if c3d_key or path.suffix.lower() == ".c3d":
            return "c3d"
        lines = _head_lines(path)
    if lines and lines[0].split("\t")[0].strip().upper() in QTM_FIRST_KEYS:
        keys = {line.split("\t")[0].strip().upper() for line in lines[:60]}
        return "qualisys-6d-tsv" if "BODY_NAMES" in keys and "MARKER_NAMES" not in keys else "qualisys-tsv"
    if lines and lines[0].split(",")[0].strip() == "Format Version":
        return "optitrack-csv"
    if lines and lines[0].split("\t")[0].strip() == "PathFileType":
        return "trc"
    if lines and _is_tracker_header(lines[0]):
        return "tracker-csv"
    if any(line.split(",")[0].strip().lower() == "trajectories" for line in lines[:50]):
        return "vicon-csv"
    return "points"


QTM_FIRST_KEYS = ("FILE_VERSION", "NO_OF_FRAMES", "NO_OF_CAMERAS", "NO_OF_MARKERS", "NO_OF_BODIES")


def _head_lines(path: Path) -> list[str]:
    """Return the non-blank first lines; NUL bytes ending lines (a logger's quirk) are not binary."""
    raw = source(path).data[:8192]
    if b"\x00" in raw:
        import re

        cleaned = re.sub(rb"\x00+(?=\r?\n|$)", b"", raw)
        if b"\x00" not in cleaned and cleaned.strip():
            from ._sniff import decode

            lines = decode(cleaned, path, final=len(raw) < 8192).splitlines()
            return [line for line in lines[:-1] if line.strip()]
    head = read_head(path, n_bytes=8192)
    return [line for line in head.lines if line.strip()]


def _is_tracker_header(line: str) -> bool:
    from ._tracker import normalise_tracker_name

    delimiter = ";" if line.count(";") >= max(1, line.count(",")) else ","
    names = {normalise_tracker_name(n)[0] for n in line.split(delimiter)}
    if {"measurement_x", "measurement_y", "measurement_z"} <= names:
        return True
    return {"x", "y", "z"} <= names and bool(names & {"u(95)", "u(95) x", "q0"})


def read_targets(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    format: str | None = None,
    units: str | None = None,
    columns: str | dict[str, str] | None = None,
    rate_hz: float | None = None,
    layout=None,
    *,
    strip_prefix: bool = False,
    target_id: str | None = None,
    accept_truncated: bool = False,
):
    """Read any supported export into a :class:`TargetTable`.

    Parameters
    ----------
    paths : path-like or sequence of path-like
        A file, a directory or glob of epoch files, or several epoch files.
    format : str or None
        One of :data:`FORMATS`; None detects it (:func:`detect_format`).
    units : str or None
        Length unit of the coordinates when the file does not declare it; must
        agree with the file when it does (``mm``, ``m``, ``cm``, ``µm``).
    columns : str or dict or None
        Column override for the point-list formats, ``"frame=Epoch,time=T,id=Name,x=X,y=Y,z=Z"``.
    rate_hz : float or None
        Frame rate, for point lists without a time column.
    layout : kinematics.TargetLayout or path-like or None
        Nominal layout. When given, frames with fewer than 3 targets of a group
        are counted in the warnings, and an export whose IDs are not the layout's
        (uncoded targets) gets its IDs assigned by registration
        (:func:`assign_target_ids`).
    strip_prefix : bool
        Drop ``subject:`` prefixes of C3D / Vicon labels.
    target_id : str or None
        ID of the single target of a ``tracker-csv`` export without an ID column.
    accept_truncated : bool
        Read a file that holds fewer frames than its header declares (C3D, Motive CSV,
        QTM TSV, TRC), with a warning and a ``metadata["truncated"]`` record, instead of
        refusing it (:class:`TruncatedFileError`): the one truncation policy of docs/formats.md.

    Returns
    -------
    TargetTable
    """
    items = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not items:
        raise IngestError("read_targets: no input file given")
    with contextlib.ExitStack() as stack:  # each export file opened once: detection, sniff and parse share it
        for item in items:
            if Path(item).is_file():
                stack.enter_context(opened(item))
        return _read_targets(items, format, units, columns, rate_hz, layout, strip_prefix, target_id,
                             accept_truncated)


def _read_targets(items, format, units, columns, rate_hz, layout, strip_prefix, target_id,  # noqa: ANN001
                  accept_truncated):
    """:func:`read_targets` with its exports open."""
    from ._c3d import read_c3d_files
    from ._epochs import read_points_per_epoch
    from ._optitrack import read_optitrack_csv
    from ._points import read_points
    from ._qualisys import read_qualisys_tsv
    from ._tracker import read_tracker_csv
    from ._trc import read_trc
    from ._vicon import read_vicon_csv

    if format is None:
        detected = {os.fspath(item): detect_format(item) for item in items}
        formats = set(detected.values())
        if "c3d" in formats and len(formats) > 1:
            listed = ", ".join(f"{Path(k).name} is {v}" for k, v in detected.items())
            raise IngestError(f"one ingest reads one format; {listed}: ingest each format into its own run")
        if formats == {"c3d"}:  # several C3D files: the parts of one capture (read_c3d_files)
            format = "c3d"
        elif len(items) > 1 or formats == {"points-per-epoch"}:
            format = "points-per-epoch"
        else:
            format = formats.pop()
    if format not in FORMATS:
        raise IngestError(f"format {format!r} is not one of {', '.join(FORMATS)}")
    if format not in TARGET_FORMATS:
        raise IngestError(f"{items[0]}: a {format} export holds rigid-body poses, not targets (read it as "
                          "instrument poses)")
    if target_id is not None and format != "tracker-csv":
        raise IngestError(f"target_id= applies to tracker-csv exports only, not to {format}")
    if format not in ("points-per-epoch", "c3d") and len(items) > 1:
        raise IngestError(f"format {format} reads one file; got {len(items)} (use points-per-epoch for epoch "
                          "files; several C3D files are read as the parts of one capture)")
    if columns is not None and format not in ("points", "points-per-epoch"):
        raise IngestError(f"columns= applies to the points formats only, not to {format}")
    layout = _load_layout(layout)
    groups = None
    if layout is not None:
        groups = {"base": list(layout.base_ids), "platform": list(layout.platform_ids)}
    single = items[0]
    if format == "points":
        table = read_points(single, units=units, columns=columns, rate_hz=rate_hz)
    elif format == "points-per-epoch":
        table = read_points_per_epoch(items, units=units, columns=columns, rate_hz=rate_hz)
    elif format == "qualisys-tsv":
        table = read_qualisys_tsv(single, units=units, accept_truncated=accept_truncated)
    elif format == "optitrack-csv":
        table = read_optitrack_csv(single, units=units, accept_truncated=accept_truncated,
                                   **_motive_selection(single, layout))
    elif format == "trc":
        table = read_trc(single, units=units, accept_truncated=accept_truncated)
    elif format == "tracker-csv":
        table = read_tracker_csv(single, target_id=target_id, rate_hz=rate_hz, units=units)
    elif format == "vicon-csv":
        table = read_vicon_csv(single, units=units, strip_prefix=strip_prefix)
    else:
        table = read_c3d_files(items, units=units, strip_prefix=strip_prefix,
                               accept_truncated=accept_truncated)
    if layout is None:
        return table
    from ._uncoded import assign_target_ids
    from ._validate import with_group_warnings

    known = set(layout.target_ids)
    present = set(table.target_ids)
    if not present & known:
        return assign_target_ids(table, layout)
    return with_group_warnings(table, groups)


def _motive_selection(path, layout) -> dict:
    """Which markers of a Motive take to parse: the layout's (when it names labelled ones), else all labelled.

    A layout none of whose IDs is a labelled marker of the take means uncoded targets:
    the unlabelled markers are then read too, and get their IDs by registration.
    """
    if layout is None:
        return {}
    from ._optitrack import is_unlabeled, motive_marker_names

    names = motive_marker_names(path)
    wanted = [name for name in names if name in set(layout.target_ids)]
    if wanted:
        return {"targets": wanted}
    return {"include_unlabeled": any(is_unlabeled(name) for name in names)}


def _load_layout(layout):
    if layout is None:
        return None
    if isinstance(layout, (str, os.PathLike)):
        from metro.kinematics import TargetLayout

        return TargetLayout.from_toml(layout)
    return layout


def read_instrument_poses(path: str | os.PathLike[str], format: str | None = None, *,
                          units: str | None = None, target_id: str | None = None,
                          rate_hz: float | None = None, accept_truncated: bool = False):
    """Read the body poses an instrument exported (6-DoF probe, mocap rigid bodies).

    Parameters
    ----------
    path : path-like
    format : str or None
        One of :data:`POSE_FORMATS`; None detects it (:func:`detect_format`).
    units : str or None
        Length unit when the export does not declare it (must agree when it does).
    target_id : str or None
        Body name of a single-probe ``tracker-csv`` export.
    rate_hz : float or None
        Row rate of a ``tracker-csv`` export without usable time stamps.
    accept_truncated : bool
        Read a QTM 6D or Motive export with fewer rows than it declares (as :func:`read_targets`).

    Returns
    -------
    dict of str to InstrumentPoses
        Body name -> poses in the project convention, in the instrument's frame.
    """
    if not Path(path).is_file():
        return _read_instrument_poses(path, format, units, target_id, rate_hz, accept_truncated)
    with opened(path):  # detection, sniff and parse share one open
        return _read_instrument_poses(path, format, units, target_id, rate_hz, accept_truncated)


def _read_instrument_poses(path, format, units, target_id, rate_hz, accept_truncated):  # noqa: ANN001
    """:func:`read_instrument_poses` with the export open."""
    from ._optitrack import read_optitrack_poses
    from ._qualisys import read_qualisys_6d_tsv
    from ._tracker import read_tracker_poses

    if format is None:
        format = detect_format(path)
    if format not in POSE_FORMATS:
        raise IngestError(f"{path}: a {format} export holds no instrument poses (formats with body poses: "
                          f"{', '.join(POSE_FORMATS)})")
    if target_id is not None and format != "tracker-csv":
        raise IngestError(f"target_id= applies to tracker-csv exports only, not to {format}")
    if format == "qualisys-6d-tsv":
        return read_qualisys_6d_tsv(path, units=units, accept_truncated=accept_truncated)
    if format == "optitrack-csv":
        return read_optitrack_poses(path, units=units, accept_truncated=accept_truncated)
    if units is not None:
        raise IngestError(f"{path}: units= does not apply to tracker-csv poses (the header gives the units)")
    return read_tracker_poses(path, target_id=target_id, rate_hz=rate_hz)
