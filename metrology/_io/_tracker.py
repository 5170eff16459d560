"""The ``tracker-csv`` format: laser-tracker exports, one measurement per row (rows are frames).

Two layouts are recognised by their header:

* **Leica tracker software CSV**: ``X  [mm],Y  [mm],Z  [mm],U(95)  [mm],U(95) X  [mm],
  U(95) Y  [mm],U(95) Z  [mm],Q0 ,Q1 ,Q2 ,Q3 ,Image RMS  [µm],Target,Temperature  [°C],
  Pressure  [mBar],Humidity  [%],Time Stamp,OTG Applied,Delete,`` (double spaces,
  a trailing empty field, Latin-1 bytes). ``U(95)`` are expanded uncertainties with
  k = 2: the standard uncertainty stored is ``U / 2`` per axis (the 3D ``U(95)``
  halved for each axis when per-axis values are missing: conservative). ``Q0..Q3``
  are the 6-DoF probe's orientation quaternion in the tracker frame, ``Q0`` the
  scalar part. ``Target`` is the reflector (``TMC 30-B #5320``), used as target ID
  unless ``target_id`` is given. Time stamps ``'11.10.2022 15:06:48.043`` (leading
  apostrophe) become seconds since the first row.
* **Single-target 6-DoF logs** (e.g. the ipa-robot-accuracy logger): ``;`` delimiter,
  decimal comma, columns ``measurement_x/y/z`` (mm), ``measurement_rx/ry/rz`` (deg,
  rotations about the moving axes, ``R = Rx(rx) Ry(ry) Rz(rz)``, converted to the
  project convention; registered against the logged commands this reading leaves
  0.11 deg RMS, the fixed-axes one 66 deg) each with a
  ``measurement_std_*`` standard deviation, ``measurement_temperature`` (°C), and
  commanded ``Goal x/y/z`` (m) / ``Goal roll/pitch/yaw`` (rad) columns. No ID column:
  ``target_id`` names the target (default: the column prefix, ``measurement``).
  Rows ending in NUL bytes (a logger's quirk) are read with a warning.

Conditions (temperature °C, pressure hPa, humidity %) are kept per frame in the
instrument poses and summarised in the table's ``metadata["conditions"]``.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .._exceptions import IngestError
from .._instrument_poses import InstrumentPoses
from ._sniff import decimal_mismatch, decode, length_unit_factor
from ._source import source
from ._table import TargetTable
from ._validate import build_table_from_dense

_BRACKET = re.compile(r"\[\s*([^\]]*?)\s*\]")
_SPACES = re.compile(r"\s+")
TIME_FORMATS = ("%d.%m.%Y %H:%M:%S.%f", "%d.%m.%Y %H:%M:%S", "%Y-%m-%d %H:%M:%S.%f", "%Y-%m-%d %H:%M:%S",
                "%Y-%m-%dT%H:%M:%S.%f", "%Y-%m-%dT%H:%M:%S")
#: (key, unit factor to the stored unit) of the ambient conditions, by normalised column name
CONDITION_COLUMNS = {"temperature": "temperature_c", "measurement_temperature": "temperature_c",
                     "pressure": "pressure_hpa", "humidity": "humidity_percent"}


@dataclass
class TrackerFile:
    """The parsed cells of a tracker export.

    Attributes
    ----------
    layout : str
        ``"leica"`` or ``"log"``.
    columns : dict of str to int
        Normalised name -> position.
    units : dict of str to str
        Normalised name -> unit written in the header.
    names : list of str
        Header names as written.
    cells : pandas.DataFrame
        Strings, one column per header name position.
    header_line : int
        1-based line of the header.
    decimal : str
    warnings : list of str
    """

    layout: str
    columns: dict[str, int]
    units: dict[str, str]
    names: list[str]
    cells: pd.DataFrame
    header_line: int
    decimal: str
    warnings: list[str] = field(default_factory=list)


def normalise_tracker_name(name: str) -> tuple[str, str | None]:
    """``'U(95) X  [mm]'`` -> ``('u(95) x', 'mm')``: lower case, single spaces, unit out of brackets."""
    unit = None
    match = _BRACKET.search(name)
    if match:
        unit = match.group(1).strip()
        name = name[:match.start()] + name[match.end():]
    return _SPACES.sub(" ", name.strip().lower()), unit


def read_tracker_text(path: Path) -> tuple[str, list[str]]:
    """Decode a tracker export; NUL bytes ending lines are stripped (warned), NULs elsewhere refused."""
    raw = bytes(source(path).data)  # the export's one open (metrology._io._source)
    warnings: list[str] = []
    if b"\x00" in raw:
        cleaned = re.sub(rb"\x00+(?=\r?\n|$)", b"", raw)
        if b"\x00" in cleaned:
            at = cleaned.find(b"\x00")
            raise IngestError(f"{path}: not a text export (binary data at byte {at})")
        n_rows = len(re.findall(rb"\x00+(?:\r?\n|$)", raw))
        warnings.append(f"{path}: {n_rows} row(s) end in NUL bytes (a logger's quirk); read without them")
        raw = cleaned
    if not raw.strip():
        raise IngestError(f"{path}: file is empty")
    return decode(raw, path), warnings


def parse_tracker_file(path: Path) -> TrackerFile:
    """Split a tracker export into header and string cells, checking every row's field count.

    Parameters
    ----------
    path : Path

    Returns
    -------
    TrackerFile
    """
    text, warnings = read_tracker_text(path)
    lines = text.splitlines()
    header_index = next((i for i, line in enumerate(lines) if line.strip()), None)
    if header_index is None:
        raise IngestError(f"{path}: file is empty")
    header_text = lines[header_index]
    delimiter = ";" if header_text.count(";") >= max(1, header_text.count(",")) else (
        "," if "," in header_text else "\t")
    names = header_text.split(delimiter)
    while names and not names[-1].strip():  # the trailing empty field of the Leica exports
        names = names[:-1]
    normalised = [normalise_tracker_name(n) for n in names]
    columns = {key: i for i, (key, _) in enumerate(normalised) if key}
    units = {key: unit for key, unit in normalised if key and unit}
    if {"x", "y", "z"} <= set(columns):
        layout = "leica"
    elif {"measurement_x", "measurement_y", "measurement_z"} <= set(columns):
        layout = "log"
    else:
        raise IngestError(f"{path}: line {header_index + 1}: no X [mm], Y [mm], Z [mm] or measurement_x/y/z "
                          "columns; not a laser-tracker export")
    body = pd.Series(lines[header_index + 1:], dtype=object)
    numbers = np.arange(header_index + 2, header_index + 2 + len(body))
    stripped = body.str.rstrip()
    keep = (stripped != "").to_numpy(dtype=bool)
    body, stripped, numbers = body[keep], stripped[keep], numbers[keep]
    if len(body) == 0:
        raise IngestError(f"{path}: line {header_index + 1}: header found but no data rows follow")
    counts = body.str.count(re.escape(delimiter)).to_numpy(dtype=np.int64) + 1
    n = len(names)
    trailing = stripped.str.endswith(delimiter).to_numpy(dtype=bool)
    effective = counts - trailing
    bad = (effective != n) & (counts != n)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise IngestError(f"{path}: line {int(numbers[i])}: {int(counts[i])} field(s) split by "
                          f"{'semicolon' if delimiter == ';' else 'comma' if delimiter == ',' else 'tab'} "
                          f"but the header (line {header_index + 1}) has {n}"
                          f"{' (truncated?)' if counts[i] < n else ''}")
    cells = pd.read_csv(io.StringIO("\n".join(body)), sep=delimiter, header=None, dtype=str,
                        keep_default_na=False, names=list(range(max(n, int(counts.max())))), index_col=False,
                        engine="c", quoting=3)
    cells = cells.iloc[:, :n]
    cells.index = numbers
    decimal = "."
    if delimiter == ";":
        sample = cells.iloc[:50].to_numpy().ravel()
        if any(re.fullmatch(r"[+-]?\d+,\d+(?:[eE][+-]?\d+)?", str(s).strip()) for s in sample):
            decimal = ","
    return TrackerFile(layout=layout, columns=columns, units=units, names=names, cells=cells,
                       header_line=header_index + 1, decimal=decimal, warnings=warnings)


def _numbers(path: Path, parsed: TrackerFile, key: str) -> np.ndarray:
    """Column ``key`` as floats, shape (F,); empty cells NaN; anything else non-numeric is an error."""
    position = parsed.columns[key]
    raw = parsed.cells.iloc[:, position].str.strip()
    text = raw.str.replace(",", ".", regex=False) if parsed.decimal == "," else raw
    values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
    bad = np.isnan(values) & (raw != "").to_numpy() & ~raw.str.lower().isin(["nan", "-nan"]).to_numpy()
    if parsed.decimal == ",":  # a decimal point in a decimal-comma file reads, but is another mark
        bad |= raw.str.contains(".", regex=False).to_numpy(dtype=bool)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        value = raw.iloc[row]
        problem = decimal_mismatch(value, parsed.decimal) or f"{value!r} is not a number"
        raise IngestError(f"{path}: line {int(parsed.cells.index[row])}, column {position + 1} "
                          f"'{parsed.names[position].strip()}': {problem}")
    return values


def _length_factor(path: Path, parsed: TrackerFile, key: str, default: str) -> float:
    unit = parsed.units.get(key, default)
    return length_unit_factor(unit, f"{path}: line {parsed.header_line}, column "
                                    f"'{parsed.names[parsed.columns[key]].strip()}'")


def _times(path: Path, parsed: TrackerFile, rate_hz: float | None, warnings: list[str]) -> np.ndarray:
    n = len(parsed.cells)
    key = next((k for k in ("time stamp", "timestamp", "time") if k in parsed.columns), None)
    if key is not None:
        raw = parsed.cells.iloc[:, parsed.columns[key]].str.strip().str.lstrip("'")
        for fmt in TIME_FORMATS:
            stamps = pd.to_datetime(raw, format=fmt, errors="coerce")
            if stamps.notna().all():
                seconds = (stamps - stamps.iloc[0]).dt.total_seconds().to_numpy()
                if n < 2 or np.all(np.diff(seconds) > 0):
                    return seconds
                break
    spacing = 1.0 / rate_hz if rate_hz else 1.0
    what = f"{rate_hz:g} Hz from rate_hz" if rate_hz else "1 s apart (no rate given)"
    warnings.append(f"{path}: no usable time stamps (missing, unparsed or not increasing); rows are frames "
                    f"{what}")
    return np.arange(n) * spacing


def _conditions(path: Path, parsed: TrackerFile) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for column, key in CONDITION_COLUMNS.items():
        if column in parsed.columns:
            values = _numbers(path, parsed, column)
            unit = (parsed.units.get(column) or "").lower()
            if key == "pressure_hpa" and unit in ("kpa",):
                values = values * 10.0
            elif key == "pressure_hpa" and unit in ("mmhg",):
                values = values * 1.333224
            out[key] = values
    return out


def _summary(conditions: dict[str, np.ndarray]) -> dict:
    return {k: {"min": float(np.nanmin(v)), "max": float(np.nanmax(v)), "mean": float(np.nanmean(v))}
            for k, v in conditions.items() if np.isfinite(v).any()}


def _ids(path: Path, parsed: TrackerFile, target_id: str | None) -> tuple[np.ndarray, str]:
    n = len(parsed.cells)
    if target_id is not None:
        if not str(target_id).strip():
            raise IngestError(f"{path}: target_id is empty")
        return np.full(n, str(target_id).strip(), dtype=object), "target_id given"
    if parsed.layout == "leica" and "target" in parsed.columns:
        names = parsed.cells.iloc[:, parsed.columns["target"]].str.strip().to_numpy(dtype=object)
        empty = names == ""
        if empty.any():
            row = int(np.flatnonzero(empty)[0])
            raise IngestError(f"{path}: line {int(parsed.cells.index[row])}, column "
                              f"{parsed.columns['target'] + 1} 'Target': empty reflector name (give "
                              "target_id)")
        return names, "the Target column (reflector)"
    prefix = "measurement" if parsed.layout == "log" else "T1"
    return np.full(n, prefix, dtype=object), f"no ID column; {prefix!r} from the column names"


def _position_sigma(path: Path, parsed: TrackerFile) -> tuple[np.ndarray | None, str]:
    """Per-axis standard uncertainty (F, 3) in mm and the assumption made, or None."""
    n = len(parsed.cells)
    if parsed.layout == "log":
        keys = [f"measurement_std_{a}" for a in "xyz"]
        if all(k in parsed.columns for k in keys):
            return np.column_stack([_numbers(path, parsed, k) for k in keys]), \
                "measurement_std_* read as standard uncertainties (k = 1)"
        return None, "none given by the export"
    per_axis = [f"u(95) {a}" for a in "xyz"]
    if all(k in parsed.columns for k in per_axis):
        u = np.column_stack([_mm(path, parsed, k) for k in per_axis])
        return u / 2.0, "U(95) X/Y/Z expanded uncertainties, k = 2: standard uncertainty U/2"
    if "u(95)" in parsed.columns:
        u = _mm(path, parsed, "u(95)")
        return np.repeat((u / 2.0)[:, None], 3, axis=1), \
            "3D U(95), k = 2: U/2 taken for each axis (conservative)"
    return np.full((n, 3), np.nan), "none given by the export"


def _positions(path: Path, parsed: TrackerFile) -> np.ndarray:
    if parsed.layout == "log":
        keys = [f"measurement_{a}" for a in "xyz"]
        return np.column_stack([_mm(path, parsed, k) for k in keys])
    return np.column_stack([_mm(path, parsed, a) for a in "xyz"])


def _mm(path: Path, parsed: TrackerFile, key: str) -> np.ndarray:
    """Column ``key`` converted to mm by the unit in its header (mm when none), shape (F,)."""
    return _numbers(path, parsed, key) * _length_factor(path, parsed, key, "mm")


def read_tracker_csv(path: str | os.PathLike[str], *, target_id: str | None = None,
                     rate_hz: float | None = None, units: str | None = None,
                     layout_groups: dict[str, list[str]] | None = None) -> TargetTable:
    """Read a laser-tracker export as targets: one measured point per row, rows are frames.

    Parameters
    ----------
    path : path-like
    target_id : str or None
        ID of the measured target (the exports without an ID column); overrides the
        Leica ``Target`` (reflector) column.
    rate_hz : float or None
        Row rate, when the export has no usable time stamps (else rows are 1 s apart,
        with a warning).
    units : str or None
        Must agree with the header units when given (``[mm]``); the logs are in mm.
    layout_groups : dict or None

    Returns
    -------
    TargetTable
        Sigmas from the export (``U(95)/2`` or the logged standard deviations);
        ``metadata`` holds the layout, the uncertainty assumption and the conditions.
    """
    path = Path(path)
    parsed = parse_tracker_file(path)
    warnings = list(parsed.warnings)
    xyz = _positions(path, parsed)  # -> (F, 3)
    if units is not None:
        declared = parsed.units.get("x" if parsed.layout == "leica" else "measurement_x", "mm")
        if length_unit_factor(units, "units=") != length_unit_factor(declared, "header"):
            raise IngestError(f"{path}: line {parsed.header_line}: the header says {declared} but "
                              f"units={units!r}")
    sigma, assumption = _position_sigma(path, parsed)
    ids, id_note = _ids(path, parsed, target_id)
    time_s = _times(path, parsed, rate_hz, warnings)
    n = xyz.shape[0]
    frame = np.arange(n, dtype=np.int64)
    column, unique_index = pd.factorize(pd.Series(ids, dtype=object), sort=False)
    uniques = [str(u) for u in unique_index]
    dense = np.full((n, len(uniques), 3), np.nan)
    dense[frame, column] = xyz
    visible = np.zeros((n, len(uniques)), dtype=bool)
    visible[frame, column] = np.isfinite(xyz).all(axis=1)
    lines = parsed.cells.index.to_numpy()
    names = parsed.names
    key_column = {"x": "x", "y": "y", "z": "z"} if parsed.layout == "leica" else {
        a: f"measurement_{a}" for a in "xyz"}

    def locate(frame_pos: int, _target_pos: int, key: str) -> str:
        col = parsed.columns.get(key_column.get(key, ""), None)
        where = f", column {col + 1} '{names[col].strip()}'" if col is not None else ""
        return f"line {int(lines[frame_pos])}{where}"

    table = build_table_from_dense(frame, time_s, uniques, dense, visible, path=path, format="tracker-csv",
                                   locate=locate, unit_note="unit mm from the header", warnings=warnings,
                                   layout_groups=layout_groups)
    if sigma is not None:
        data = table.data.copy()
        rows = data["frame"].to_numpy()
        for k, name in enumerate(("sigma_x_mm", "sigma_y_mm", "sigma_z_mm")):
            data[name] = sigma[rows, k]
        table = replace(table, data=data)
    meta = {"instrument": "laser tracker", "layout": parsed.layout, "uncertainty_assumption": assumption,
            "target_id_from": id_note, "conditions": _summary(_conditions(path, parsed))}
    if parsed.layout == "leica" and "target" in parsed.columns:
        meta["reflectors"] = sorted(set(parsed.cells.iloc[:, parsed.columns["target"]].str.strip()) - {""})
    return replace(table, metadata=meta)


def read_tracker_poses(path: str | os.PathLike[str], *, target_id: str | None = None,
                       rate_hz: float | None = None) -> dict[str, InstrumentPoses]:
    """Read the 6-DoF probe poses of a laser-tracker export.

    Parameters
    ----------
    path : path-like
    target_id : str or None
        Body name (default: the Leica reflector, or ``measurement`` for the logs).
    rate_hz : float or None
        As in :func:`read_tracker_csv`.

    Returns
    -------
    dict of str to InstrumentPoses
        ``probe2tracker`` poses; ``sigma`` from the export (position ``U(95)/2`` for
        Leica, whose rotation uncertainty is not exported: NaN; the logged standard
        deviations for the logs); ``conditions`` per frame.
    """
    path = Path(path)
    parsed = parse_tracker_file(path)
    warnings = list(parsed.warnings)
    position = _positions(path, parsed)
    time_s = _times(path, parsed, rate_hz, warnings)
    n = position.shape[0]
    frame = np.arange(n, dtype=np.int64)
    conditions = _conditions(path, parsed)
    sigma_xyz, assumption = _position_sigma(path, parsed)
    ids, id_note = _ids(path, parsed, target_id)
    meta = {"instrument": "laser tracker", "layout": parsed.layout, "body_from": id_note}
    sigma = np.full((n, 6), np.nan)  # position from the export's uncertainties; rotation per layout below
    if sigma_xyz is not None:
        sigma[:, :3] = sigma_xyz
    if parsed.layout == "log":
        keys = [f"measurement_r{a}" for a in "xyz"]
        if not all(k in parsed.columns for k in keys):
            raise IngestError(f"{path}: line {parsed.header_line}: no measurement_rx/ry/rz columns; a 3-DoF "
                              "log holds no poses")
        angles = np.column_stack([_numbers(path, parsed, k) for k in keys])
        std_r = [f"measurement_std_r{a}" for a in "xyz"]
        if all(k in parsed.columns for k in std_r):
            sigma[:, 3:] = np.column_stack([_numbers(path, parsed, k) for k in std_r])
        # Moving axes (R = Rx Ry Rz): registered to the robot by the logged Goal poses, this reading
        # leaves 0.11 deg RMS orientation residual on the ipa cubes log, the fixed-axes one 66 deg.
        poses = InstrumentPoses.from_euler(str(ids[0]), frame, time_s, position, angles, sequence="XYZ")
        rotation = "measurement_rx/ry/rz in deg read as R = Rx(rx) Ry(ry) Rz(rz) (moving axes)"
        warnings.append(f"{path}: measurement_rx/ry/rz read as R = Rx Ry Rz (moving axes) and converted to "
                        "the project convention; their standard deviations are carried over to the converted "
                        "angles")
    else:
        keys = ["q0", "q1", "q2", "q3"]
        if not all(k in parsed.columns for k in keys):
            raise IngestError(f"{path}: line {parsed.header_line}: no Q0..Q3 columns; a 3-DoF export holds "
                              "no poses")
        quat = np.column_stack([_numbers(path, parsed, k) for k in keys])
        assumption += "; rotation uncertainty not exported"
        uniques = [str(u) for u in pd.unique(pd.Series(ids, dtype=object))]
        if len(uniques) > 1 and target_id is None:
            raise IngestError(f"{path}: several reflectors ({', '.join(uniques)}) in one 6-DoF export; give "
                              "target_id to name the probe")
        poses = InstrumentPoses.from_quaternions(str(ids[0]), frame, time_s, position, quat,
                                                 scalar_first=True)
        rotation = "unit quaternion Q0 (scalar), Q1, Q2, Q3"
    untracked = int((~poses.tracked).sum())
    if untracked:
        warnings.append(f"{path}: no 6-DoF pose in {untracked} of {n} row(s)")
    sigma = np.where(poses.tracked[:, None], sigma, np.nan)
    body = replace(poses, sigma=sigma, uncertainty_note=assumption, instrument_frame="tracker",
                   source=[str(path)], format="tracker-csv", conditions=conditions, warnings=warnings,
                   metadata={**meta, "rotation": rotation, "conditions": _summary(conditions)})
    return {body.body: body}


def write_tracker_csv(body: InstrumentPoses, path: str | os.PathLike[str], *,
                      reflector: str = "TMC 30-B #5320", start: str = "2022-10-11 15:06:48",
                      digits: int = 6) -> Path:
    """Write probe poses as a Leica tracker CSV export (Latin-1, the header quirks included), atomically.

    Per row: ``X Y Z`` (mm), ``U(95)`` and ``U(95) X/Y/Z`` (``2 sigma`` from the body's
    sigmas; empty without), ``Q0..Q3`` (scalar first), the reflector, conditions (20 °C,
    1013.25 mBar, 45 % unless the body carries them) and the time stamp with its
    leading apostrophe; untracked frames are written without a pose (empty cells).

    Parameters
    ----------
    body : InstrumentPoses
    path : path-like
    reflector : str
    start : str
        Time stamp of the first row (ISO).
    digits : int

    Returns
    -------
    Path
    """
    n = len(body)
    sigma = np.full((n, 3), np.nan) if body.sigma is None else body.sigma[:, :3]
    u = 2.0 * sigma
    quat = body.quaternions(scalar_first=True)
    tracked = body.tracked
    stamps = pd.Timestamp(start) + pd.to_timedelta(body.time_s - body.time_s[0], unit="s")
    stamp_text = ["'" + s.strftime("%d.%m.%Y %H:%M:%S.") + f"{s.microsecond // 1000:03d}" for s in stamps]
    cond = body.conditions

    def num(values: np.ndarray) -> list[str]:
        return [f"{v:.{digits}f}" if np.isfinite(v) else "" for v in values]

    columns = {
        "X  [mm]": num(body.poses[:, 0]), "Y  [mm]": num(body.poses[:, 1]), "Z  [mm]": num(body.poses[:, 2]),
        "U(95)  [mm]": num(np.where(tracked, np.linalg.norm(u, axis=1), np.nan)),
        "U(95) X  [mm]": num(np.where(tracked, u[:, 0], np.nan)),
        "U(95) Y  [mm]": num(np.where(tracked, u[:, 1], np.nan)),
        "U(95) Z  [mm]": num(np.where(tracked, u[:, 2], np.nan)),
        "Q0 ": num(quat[:, 0]), "Q1 ": num(quat[:, 1]), "Q2 ": num(quat[:, 2]), "Q3 ": num(quat[:, 3]),
        "Image RMS  [µm]": num(np.where(tracked, 1.0, np.nan)), "Target": [reflector] * n,
        "Temperature  [°C]": num(cond.get("temperature_c", np.full(n, 20.0))),
        "Pressure  [mBar]": num(cond.get("pressure_hpa", np.full(n, 1013.25))),
        "Humidity  [%]": num(cond.get("humidity_percent", np.full(n, 45.0))),
        "Time Stamp": stamp_text, "OTG Applied": ["True"] * n, "Delete": ["False"] * n,
    }
    header = ",".join(columns) + ","
    rows = [",".join(cells) + "," for cells in zip(*columns.values(), strict=True)]
    from metro.core import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w", encoding="latin-1", newline="\r\n") as handle:
        handle.write(header + "\n")
        for line in rows:
            handle.write(line + "\n")
    return path



GOAL_COLUMNS = ("goal x", "goal y", "goal z", "goal roll", "goal pitch", "goal yaw")


def read_tracker_commands(path: str | os.PathLike[str], *, rate_hz: float | None = None):
    """Read the commanded ``Goal`` poses logged beside the measurements (the 6-DoF logs).

    ``Goal x/y/z`` are in m and ``Goal roll/pitch/yaw`` in rad, as the robot controller
    logged them; roll, pitch, yaw are read as rotations about the fixed x, y, z axes
    (``R = Rz(yaw) Ry(pitch) Rx(roll)``, the ROS / UR convention), which is the project
    convention, so the angles only change unit. Rows are frames with the times of
    :func:`read_tracker_csv` (same warning when the log has no usable time stamps).

    Parameters
    ----------
    path : path-like
    rate_hz : float or None
        Row rate when the log has no usable time stamps.

    Returns
    -------
    kinematics.Trajectory
        Commanded poses (mm, deg), in the robot's base frame (not the tracker's).
    """
    from metro.kinematics import Trajectory

    path = Path(path)
    parsed = parse_tracker_file(path)
    lacking = [k for k in GOAL_COLUMNS if k not in parsed.columns]
    if lacking:
        raise IngestError(f"{path}: line {parsed.header_line}: no commanded pose columns "
                          f"({', '.join(repr(k.title()) for k in lacking)} missing)")
    values = np.column_stack([_numbers(path, parsed, k) for k in GOAL_COLUMNS])  # -> (F, 6)
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise IngestError(f"{path}: line {int(parsed.cells.index[row])}: empty Goal cell (every row is a "
                          "commanded pose)")
    poses = np.concatenate([values[:, :3] * 1000.0, np.rad2deg(values[:, 3:])], axis=1)
    warnings: list[str] = []
    time_s = _times(path, parsed, rate_hz, warnings)
    return Trajectory(time_s, poses)
