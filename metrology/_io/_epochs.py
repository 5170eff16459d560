"""The ``points-per-epoch`` format: one point-list file per epoch (``Name X Y Z [SX SY SZ]``).

A directory, a glob or a list of files. Each file may carry ``#`` comment or
``Key: value`` preamble lines (``Epoch: 12``, ``Time [s]: 3.0``, ``Units: mm``)
and an optional header row; without a header the columns are ``Name X Y Z``
optionally followed by ``SX SY SZ``. Frame number: a frame/epoch column, an
``Epoch:`` line, or the last integer in the file name (else the file's rank).
Time: a time column, a ``Time:`` line, a ``t<seconds>s`` part of the file name,
or ``frame / rate_hz``.
"""

from __future__ import annotations

import glob as globbing
import io
import os
import re
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from metro.core import atomic_path, read_input

from .._exceptions import IngestError
from ._points import _looks_like_data, resolve_length_unit, row_problem
from ._sniff import (
    ALIAS_TO_KEY,
    WHITESPACE,
    ColumnSpec,
    Dialect,
    decode,
    detect_dialect,
    is_comment,
    length_unit_factor,
    map_columns,
    merge_whitespace_header,
    normalise_name,
    parse_columns_override,
    parse_preamble_line,
    split_line,
    strip_line_end_nuls,
    time_unit_factor,
)
from ._table import TargetTable
from ._validate import build_table

_TIME_IN_NAME = re.compile(r"(?:^|[_\-. ])t(?:ime)?[=_]?(\d+(?:[.p]\d+)?)s?(?=$|[_\-. ])", re.IGNORECASE)
_LAST_INTEGER = re.compile(r"(\d+)(?!.*\d)")
_TIME_KEYS = ("time", "time [s]", "time (s)", "time_s", "timestamp", "epoch time")
_EPOCH_KEYS = ("epoch", "frame", "image", "epoch number", "frame number")


def epoch_files(paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> list[Path]:
    """Expand a directory, a glob pattern or a list of files into the epoch files, sorted.

    Parameters
    ----------
    paths : path-like or sequence of path-like

    Returns
    -------
    list of Path
    """
    items = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    files: list[Path] = []
    for item in items:
        text = os.fspath(item)
        if Path(text).is_dir():
            found = sorted(p for p in Path(text).iterdir() if p.is_file() and not p.name.startswith("."))
            if not found:
                raise IngestError(f"{text}: directory holds no epoch files")
            files += found
        elif any(ch in text for ch in "*?["):
            found = sorted(Path(p) for p in globbing.glob(text) if Path(p).is_file())
            if not found:
                raise IngestError(f"{text}: the pattern matches no files")
            files += found
        else:
            if not Path(text).is_file():
                raise IngestError(f"{text}: no such file")
            files.append(Path(text))
    return sorted(files, key=_natural_key)


def _natural_key(path: Path) -> tuple:
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", str(path)))


def read_points_per_epoch(paths, *, units: str | None = None, columns: str | dict[str, str] | None = None,
                          rate_hz: float | None = None,
                          layout_groups: dict[str, list[str]] | None = None) -> TargetTable:
    """Read one point-list file per epoch into one table.

    Parameters
    ----------
    paths : path-like or sequence of path-like
        A directory, a glob pattern, or files.
    units : str or None
        Coordinate unit when the files do not declare one (must agree when they do).
    columns : str or dict or None
        Column override (header names or 1-based positions), e.g. ``"id=Name,x=E,y=N,z=H"``.
    rate_hz : float or None
        Frame rate for the time when neither a column, a ``Time:`` line nor the file name gives it.
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.

    Returns
    -------
    TargetTable
    """
    files = epoch_files(paths)
    override = parse_columns_override(columns)
    texts = [_read_epoch_text(path) for path in files]
    parsed = [text[:3] for text in texts]
    nul_lines = [text[3] for text in texts]
    first_path, (first_preamble, first_header, first_rows) = files[0], parsed[0]
    dialect, header, specs = _epoch_layout(first_path, first_header, first_rows, override)
    factor, unit_note = resolve_length_unit(specs, first_preamble, units, first_path,
                                            first_header[0] if first_header else 1)
    frames, times, buffers, line_starts, row_counts = [], [], [], [], []
    for rank, (path, (preamble, header_line, rows)) in enumerate(zip(files, parsed, strict=True)):
        if not rows:
            raise IngestError(f"{path}: no point rows")
        if (header_line is None) != (first_header is None) or (
                header_line is not None and split_line(header_line[1], dialect.delimiter) != split_line(
                    first_header[1], dialect.delimiter)):
            raise IngestError(f"{path}: the header differs from {first_path.name}'s; all epoch files must "
                              "share "
                              "one layout")
        frames.append(_epoch_number(path, preamble, rank))
        times.append(_epoch_time(path, preamble))
        buffers.append("\n".join(text for _, text in rows))
        line_starts.append([number for number, _ in rows])
        row_counts.append(len(rows))
    n_columns = len(header)
    # the point-list rules (docs/formats.md): only a line that starts with # or // is a comment (those
    # lines are not in the buffers), a # inside a field is data; every column is parsed (no usecols),
    # so a row with a field more than the header is refused, never cut
    dtypes: dict[int, Any] = {position: "str" for position in range(n_columns)}
    dtypes.update({spec.position: ("category" if key == "id" else float) for key, spec in specs.items()})
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)  # surplus fields of a first row
            block = pd.read_csv(io.StringIO("\n".join(buffers)), sep=dialect.sep, header=None, engine="c",
                                decimal=dialect.decimal, names=list(range(n_columns)), index_col=False,
                                dtype=dtypes, skipinitialspace=dialect.delimiter != WHITESPACE)
    except (ValueError, pd.errors.ParserError, pd.errors.ParserWarning) as exc:
        raise IngestError(_diagnose(files, parsed, dialect, header, specs, first_header, exc)) from None
    counts = np.asarray(row_counts)
    file_of_row = np.repeat(np.arange(len(files)), counts)
    row_in_file = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)

    def locate(row: int, key: str) -> str:
        f = int(file_of_row[row])
        spec = specs.get(key)
        column = f", column {spec.name!r}" if spec else ""
        return f"{files[f].name}: line {line_starts[f][int(row_in_file[row])]}{column}"

    frame = np.repeat(np.asarray(frames, dtype=np.int64), counts)
    if "frame" in specs:
        frame = block[specs["frame"].position].to_numpy(dtype=float).astype(np.int64)
    if "time" in specs:
        time_s = block[specs["time"].position].to_numpy(dtype=float) * time_unit_factor(
            specs["time"].unit, f"{first_path}: column {specs['time'].name!r}")
    else:
        missing = [files[i].name for i, t in enumerate(times) if t is None]
        if missing:
            if rate_hz is None:
                raise IngestError(f"{files[0].parent}/{missing[0]}: no time (no time column, no 'Time:' "
                                  "line, no "
                                  "t<seconds>s in the file name); pass the frame rate (rate_hz)")
            times = [frames[i] / float(rate_hz) if t is None else t for i, t in enumerate(times)]
        time_s = np.repeat(np.asarray(times, dtype=float), counts)
    xyz = [block[specs[k].position].to_numpy(dtype=float) * factor for k in "xyz"]
    sigma = None
    if any(k in specs for k in ("sx", "sy", "sz")):
        sigma = [block[specs[k].position].to_numpy(dtype=float) * (
            factor if specs[k].unit is None
            else length_unit_factor(specs[k].unit, f"{first_path}: {specs[k].name}"))
            if k in specs else np.full(len(block), np.nan) for k in ("sx", "sy", "sz")]
    messages = [f"{first_path.parent}: {unit_note}"] if unit_note.startswith("no unit") else []
    messages += [f"{path}: {count} line(s) end in NUL bytes (removed; a logger's padding)"
                 for path, count in zip(files, nul_lines, strict=True) if count]
    where = files[0].parent if len({f.parent for f in files}) == 1 else files[0]
    return build_table(frame, time_s, block[specs["id"].position], xyz, sigma, path=where, source=files,
                       format="points-per-epoch", locate=locate, unit_note=unit_note, warnings=messages,
                       layout_groups=layout_groups)


def _read_epoch_text(path: Path) -> tuple[dict[str, str], tuple[int, str] | None, list[tuple[int, str]], int]:
    """Return (preamble, (line, header text) or None, [(line, row text)], lines that ended in NULs)."""
    try:
        raw = read_input(path).data  # (the run's hash of this file then reads these bytes, not the file)
    except OSError as exc:
        raise IngestError(f"{path}: cannot read ({exc.strerror})") from None
    if not raw.strip():
        raise IngestError(f"{path}: file is empty")
    raw, nul_lines = strip_line_end_nuls(raw)  # a logger's padding, as in the point lists
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise IngestError(f"{path}: not a text point list (binary data at byte {nul})")
    preamble: dict[str, str] = {}
    header = None
    rows: list[tuple[int, str]] = []
    for number, line in enumerate(decode(raw, path).splitlines(), start=1):
        if is_comment(line):
            kv = parse_preamble_line(line.strip().lstrip("#/").strip())
            if kv and not rows:
                preamble.setdefault(*kv)
            continue
        if rows:
            rows.append((number, line))
            continue
        if _looks_like_data(line):
            rows.append((number, line))
        elif header is None and _is_header(line):
            header = (number, line)
        else:
            kv = parse_preamble_line(line)
            if kv is None:
                raise IngestError(f"{path}: line {number}: {line[:60]!r} is neither a point row, a header "
                                  "nor a "
                                  "'Key: value' line")
            preamble.setdefault(*kv)
    return preamble, header, rows, nul_lines


def _is_header(line: str) -> bool:
    for delimiter in ("\t", ";", ",", " "):
        fields = split_line(line, delimiter)
        if delimiter == " ":
            fields = merge_whitespace_header(fields)
        keys = {ALIAS_TO_KEY.get(normalise_name(f)[0]) for f in fields}
        if {"x", "y", "z"} <= keys:
            return True
    return False


def _epoch_layout(path: Path, header: tuple[int, str] | None, rows: list[tuple[int, str]],
                  override: dict[str, str] | None) -> tuple[Dialect, list[str], dict[str, ColumnSpec]]:
    if not rows:
        raise IngestError(f"{path}: no point rows")
    if header is not None:
        dialect, names = detect_dialect(header[1], rows[:20], path, header[0])
        specs = map_columns(names, override, path, header[0])
        numeric = [s.position for k, s in specs.items() if k != "id"]
        dialect = detect_dialect(header[1], rows[:20], path, header[0], numeric, dialect.delimiter)[0]
    else:
        counts = {}
        for delimiter in ("\t", ";", ",", " "):
            lengths = {len(split_line(text, delimiter)) for _, text in rows[:20]}
            if len(lengths) == 1 and lengths.pop() in (4, 7):
                counts[delimiter] = len(split_line(rows[0][1], delimiter))
                break
        if not counts:
            raise IngestError(f"{path}: line {rows[0][0]}: without a header, rows must be 'Name X Y Z' or "
                              "'Name X "
                              "Y Z SX SY SZ' (4 or 7 fields) with one delimiter")
        delimiter, n_fields = next(iter(counts.items()))
        names = ["Name", "X", "Y", "Z", "SX", "SY", "SZ"][:n_fields]
        specs = map_columns(names, override, path, rows[0][0])
        dialect = detect_dialect(delimiter.join(names), rows[:20], path, rows[0][0],
                                 [s.position for k, s in specs.items() if k != "id"], delimiter)[0]
    missing = [k for k in ("id", "x", "y", "z") if k not in specs]
    if missing:
        raise IngestError(f"{path}: missing column(s) {', '.join(missing)} ({', '.join(names)}); map them "
                          "with "
                          "columns='x=...'")
    return dialect, names, specs


def _epoch_number(path: Path, preamble: dict[str, str], rank: int) -> int:
    for key in _EPOCH_KEYS:
        if key in preamble:
            try:
                return int(float(preamble[key]))
            except ValueError:
                raise IngestError(f"{path}: '{key}: {preamble[key]}' is not an epoch number") from None
    match = _LAST_INTEGER.search(_TIME_IN_NAME.sub("", path.stem))
    return int(match.group(1)) if match else rank


def _epoch_time(path: Path, preamble: dict[str, str]) -> float | None:
    """Time of an epoch from its ``Time:`` line or its file name; None when neither gives it."""
    for key in _TIME_KEYS:
        if key in preamble:
            value = preamble[key].split()[0] if preamble[key] else ""
            factor = time_unit_factor(normalise_name(key)[1], f"{path}: {key}")
            try:
                return float(value.replace(",", ".")) * factor
            except ValueError:
                raise IngestError(f"{path}: '{key}: {preamble[key]}' is not a time") from None
    match = _TIME_IN_NAME.search(path.stem)
    if match:
        return float(match.group(1).replace("p", "."))
    return None


def _diagnose(files, parsed, dialect: Dialect, header: list[str], specs: dict[str, ColumnSpec],
              first_header: tuple[int, str] | None, exc: Exception) -> str:
    """Find the first malformed row of the epoch files (error path only), by the point-list rules."""
    expected = (f"the header ({files[0].name} line {first_header[0]}) has" if first_header is not None
                else "the first rows have")
    for path, (_, _, rows) in zip(files, parsed, strict=True):
        for number, text in rows:
            problem = row_problem(split_line(text, dialect.delimiter), specs, dialect, len(header), expected)
            if problem:
                return f"{path}: line {number}{problem}"
    return f"{files[0].parent}: cannot parse the epoch files ({str(exc).splitlines()[0]})"


def write_points_per_epoch(table: TargetTable, out_dir: str | os.PathLike[str], digits: int = 10,
                           stem: str = "epoch") -> list[Path]:
    """Write one ``Name X Y Z [SX SY SZ]`` file per frame into a directory, each atomically.

    Each file carries ``# Epoch:``, ``# Time [s]:`` and ``# Units: mm`` lines and is
    named ``<stem>_<frame:06d>.txt``.

    Parameters
    ----------
    table : TargetTable
    out_dir : path-like
    digits : int
        Decimals of coordinates and sigmas.
    stem : str
        File-name prefix.

    Returns
    -------
    list of Path
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data = table.data
    has_sigma = table.has_sigma
    columns = ["target_id", "x_mm", "y_mm", "z_mm"] + (["sigma_x_mm", "sigma_y_mm", "sigma_z_mm"] if has_sigma
                                                        else [])
    header = "Name X Y Z" + (" SX SY SZ" if has_sigma else "")
    if data["target_id"].str.contains(r"\s", regex=True).any():
        raise IngestError("write_points_per_epoch: target IDs contain whitespace")
    frame = data["frame"].to_numpy()
    starts = np.flatnonzero(np.r_[True, frame[1:] != frame[:-1]])
    ends = np.r_[starts[1:], frame.shape[0]]
    written = []
    time_s = data["time_s"].to_numpy()
    # the rows are formatted once for the whole table (one C-level to_csv), then cut per epoch:
    # a call per epoch cost ~2 ms of pandas overhead, most of a 60,000-epoch export
    rows = data[columns].to_csv(sep=" ", header=False, index=False, float_format=f"%.{digits}f",
                                na_rep="", lineterminator="\n").split("\n")
    for start, end in zip(starts, ends, strict=True):  # one file per epoch: the loop is over files
        number = int(frame[start])
        path = out_dir / f"{stem}_{number:06d}.txt"
        lines = ["# metro points-per-epoch export", f"# Epoch: {number}",
                 f"# Time [s]: {time_s[start]:.{digits}f}", "# Units: mm", header, *rows[start:end], ""]
        with atomic_path(path) as tmp:
            tmp.write_text("\n".join(lines), encoding="utf-8", newline="\n")
        written.append(path)
    return written
