"""The ``points`` format: a long point list, one row per target per frame.

Reading sniffs the preamble, header, delimiter, decimal mark and units from the
first KB, then parses the whole file with ONE ``pandas.read_csv`` call (its C parser,
explicit dtypes) and validates it vectorised.  That call passes ``skipinitialspace``
only when the file needs it (a byte scan decides): it takes pandas off its parallel
block parser and about doubles the parse time.

Rules (docs/formats.md): only a ``#`` (or ``//``) that starts a line begins a comment;
a ``#`` inside a field is data (reflector names such as ``TMC 30-B #5320``). Every
row must have the header's field count: a row with one field more is an error naming
the file, line and both counts (pandas drops surplus fields silently under
``usecols``, so every column is parsed). NUL bytes that pad rows before their line end
are removed with a warning. A time column of date-times is read as seconds since the
first row. A header-less list of ``Name;X;Y;Z`` rows (trailing empty fields allowed)
is one frame.
"""

from __future__ import annotations

import mmap
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from metro.core import InputFile

from .._exceptions import IngestError
from ._sniff import (
    ALIAS_TO_KEY,
    SAMPLE_LINES,
    WHITESPACE,
    ColumnSpec,
    Dialect,
    TextHead,
    decimal_mismatch,
    detect_dialect,
    file_encoding,
    is_comment,
    is_number,
    iter_data_lines,
    length_unit_factor,
    line_of_row,
    map_columns,
    merge_whitespace_header,
    normalise_name,
    parse_columns_override,
    parse_preamble_line,
    read_head,
    split_line,
    strip_line_end_nuls,
    time_unit_factor,
)
from ._source import byte_facts, read_csv_at, source
from ._table import TargetTable
from ._validate import build_table
from ._writers import write_text_atomic

_REQUIRED = ("id", "x", "y", "z")
_UNIT_KEYS = ("units", "unit", "length unit", "length units", "coordinate units", "unit of length")


@dataclass(frozen=True)
class PointsLayout:
    """The sniffed layout of a points file (everything the single parse needs).

    Attributes
    ----------
    header_index : int
        0-based line index of the header row.
    header : list of str
    dialect : Dialect
    columns : dict of str to ColumnSpec
    preamble : dict of str to str
    encoding : str
    time_is_datetime : bool
        The time column holds date-times (read as seconds since the first row).
    headerless : bool
        No header: ``Name, X, Y, Z`` rows of one frame.
    """

    header_index: int
    header: list[str]
    dialect: Dialect
    columns: dict[str, ColumnSpec]
    preamble: dict[str, str]
    encoding: str
    time_is_datetime: bool = False
    headerless: bool = False


def sniff_points(path: Path, columns: str | dict[str, str] | None = None,
                 head: TextHead | None = None) -> PointsLayout:
    """Find the header, delimiter, decimal mark and columns of a points file.

    Parameters
    ----------
    path : Path
    columns : str or dict or None
        ``"frame=Epoch,time=T,..."`` override.
    head : TextHead or None
        Already-read start of the file.

    Returns
    -------
    PointsLayout
    """
    head = head or read_head(path)
    override = parse_columns_override(columns)
    preamble: dict[str, str] = {}
    previous: tuple[int, str] | None = None  # last non-comment line that was not taken as a header
    for index, line in enumerate(head.lines):
        if is_comment(line):
            kv = parse_preamble_line(line.strip().lstrip("#/").strip())
            if kv:
                preamble.setdefault(*kv)
            continue
        candidate = _header_candidate(line, override)
        if candidate:
            data_lines = _sample_after(head.lines, index)
            if not data_lines:
                if head.complete:
                    raise IngestError(f"{path}: line {index + 1}: header found but no data rows follow")
                raise IngestError(f"{path}: line {index + 1}: no data rows within the first "
                                  f"{len(head.lines)} line(s) after the header")
            dialect, header = detect_dialect(line, data_lines, path, index + 1)
            specs = map_columns(header, override, path, index + 1)
            numeric = [s.position for k, s in specs.items() if k != "id"]
            dialect = detect_dialect(line, data_lines, path, index + 1, numeric, dialect.delimiter)[0]
            return PointsLayout(index, header, dialect, specs, preamble, file_encoding(path),
                                time_is_datetime=_datetime_column(specs, data_lines, dialect))
        if previous is None and override is None:
            headerless = _headerless(path, head.lines, index)
            if headerless is not None:
                return headerless
        if _looks_like_data(line):
            if previous is not None and _named_fields(previous[1]) >= 4:
                raise IngestError(f"{path}: line {previous[0]}: missing column(s): the header "
                                  f"{previous[1].strip()[:80]!r} names no X, Y, Z columns; map them with "
                                  "columns='frame=...,time=...,id=...,x=...,y=...,z=...'")
            raise IngestError(f"{path}: line {index + 1}: data before any header row; expected a header "
                              "naming the point ID and X, Y, Z columns (or pass columns=...)")
        previous = (index + 1, line)
        kv = parse_preamble_line(line)
        if kv:
            preamble.setdefault(*kv)
    raise IngestError(f"{path}: no header row with point ID and X, Y, Z columns in the first "
                      f"{len(head.lines)} line(s)")


def _datetime_column(specs: dict[str, ColumnSpec], data_lines: list[tuple[int, str]],
                     dialect: Dialect) -> bool:
    """Whether the sampled time fields are date-times rather than numbers."""
    if "time" not in specs:
        return False
    position = specs["time"].position
    values = [fields[position] for _, text in data_lines
              if len(fields := split_line(text, dialect.delimiter)) > position and fields[position]]
    return bool(values) and not all(is_number(v) for v in values)


def _headerless(path: Path, lines: list[str], index: int) -> PointsLayout | None:
    """Return the layout of header-less ``Name;X;Y;Z`` rows (trailing empty fields allowed), else None."""
    sample = [(index + 1, lines[index]), *_sample_after(lines, index)]
    for delimiter in (";", "\t", ","):
        rows = [split_line(text, delimiter) for _, text in sample]
        width = len(rows[0])
        if width < 4 or any(len(r) != width for r in rows):
            continue
        if all(r[0] and not is_number(r[0]) and all(is_number(v) for v in r[1:4]) and not any(r[4:])
               for r in rows):
            header = ["Name", "X", "Y", "Z"] + [""] * (width - 4)
            specs = {key: ColumnSpec(key, position, header[position], None)
                     for position, key in enumerate(("id", "x", "y", "z"))}
            decimal = "," if delimiter != "," and any("," in v for r in rows for v in r[1:4]) else "."
            return PointsLayout(index - 1, header, Dialect(delimiter, decimal), specs, {},
                                file_encoding(path), headerless=True)
    return None


def _header_candidate(line: str, override: dict[str, str | None] | None) -> bool:
    for delimiter in ("\t", ";", ",", WHITESPACE):
        fields = split_line(line, delimiter)
        if delimiter == WHITESPACE:
            fields = merge_whitespace_header(fields)
        if len(fields) < 4 or all(is_number(f) for f in fields if f):
            continue
        keys = {ALIAS_TO_KEY.get(normalise_name(f)[0]) for f in fields} - {None}
        if override:
            lowered = {f.lower() for f in fields}
            keys |= {k for k, v in override.items() if v and (v.lower() in lowered or v.isdigit())}
        # a header names the coordinates; with one of them missing it still names 3 known columns,
        # so that the reader can say which column is missing
        if {"x", "y", "z"} <= keys or (len(keys) >= 3 and keys & {"x", "y", "z"}):
            return True
    return False


def _named_fields(line: str) -> int:
    """Most non-numeric fields of a line under any delimiter (a header has several)."""
    return max(sum(1 for f in split_line(line, d) if f and not is_number(f)) for d in ("\t", ";", ",", " "))


def _looks_like_data(line: str) -> bool:
    for delimiter in ("\t", ";", ",", " "):
        fields = split_line(line, delimiter)
        if len(fields) >= 4 and sum(is_number(f) for f in fields) >= 3:
            return True
    return False


def _sample_after(lines: list[str], index: int) -> list[tuple[int, str]]:
    sample = []
    for number in range(index + 1, len(lines)):
        if not is_comment(lines[number]):
            sample.append((number + 1, lines[number]))
            if len(sample) >= SAMPLE_LINES:
                break
    return sample


def resolve_length_unit(specs: dict[str, ColumnSpec], preamble: dict[str, str], units: str | None,
                        path: Path, header_line: int) -> tuple[float, str]:
    """Decide the coordinate unit from header, preamble and argument; reject conflicts.

    Returns
    -------
    tuple of (float, str)
        Factor to mm and a note saying where the unit came from.
    """
    header_units = {k: specs[k].unit for k in ("x", "y", "z") if k in specs and specs[k].unit}
    distinct = sorted(set(header_units.values()))
    if len(distinct) > 1:
        listed = ", ".join(f"{specs[k].name!r}" for k in header_units)
        raise IngestError(f"{path}: line {header_line}: mixed units in the coordinate columns ({listed})")
    preamble_unit = next((preamble[k] for k in _UNIT_KEYS if k in preamble), None)
    declared = [(u, where) for u, where in (
        (distinct[0] if distinct else None, f"header line {header_line}"),
        (preamble_unit, "the Units line"),
        (units, "units=")) if u]
    if not declared:
        return 1.0, "no unit declared, mm assumed"
    factors = {length_unit_factor(u, f"{path}: {where}") for u, where in declared}
    if len(factors) > 1:
        listed = ", ".join(f"{u!r} from {where}" for u, where in declared)
        raise IngestError(f"{path}: conflicting units: {listed}")
    unit, where = declared[0]
    return factors.pop(), f"unit {unit} from {where}"


def read_points(path: str | os.PathLike[str], *, units: str | None = None,
                columns: str | dict[str, str] | None = None, rate_hz: float | None = None,
                layout_groups: dict[str, list[str]] | None = None) -> TargetTable:
    """Read a long point-list export (``points`` format).

    Parameters
    ----------
    path : path-like
    units : str or None
        Length unit of the coordinates when the file does not say (must agree when it does).
    columns : str or dict or None
        Column override, ``"frame=Epoch,time=T,id=Name,x=X,y=Y,z=Z"``.
    rate_hz : float or None
        Frame rate used for the time when the file has no time column.
    layout_groups : dict or None
        Group name -> IDs, for the "fewer than 3 targets" warning.

    Returns
    -------
    TargetTable
    """
    path = Path(path)
    layout = sniff_points(path, columns)
    specs, header_line = layout.columns, layout.header_index + 1
    missing = [k for k in _REQUIRED if k not in specs]
    if "frame" not in specs and "time" not in specs and not layout.headerless:
        missing.append("frame or time")
    if missing:
        raise IngestError(f"{path}: line {header_line}: missing column(s) {', '.join(missing)} "
                          f"(header: {', '.join(layout.header)}); name them with columns='x=...'")
    if "time" not in specs and rate_hz is None and not layout.headerless:
        raise IngestError(f"{path}: line {header_line}: no time column; pass the frame rate (rate_hz) or "
                          "map one with columns='time=...'")
    factor, unit_note = resolve_length_unit(specs, layout.preamble, units, path, header_line)
    warnings = [f"{path}: {unit_note}"] if unit_note.startswith("no unit") else []
    parsed, nul_lines = _parse(path, layout)
    if nul_lines:
        warnings.append(f"{path}: {nul_lines} line(s) end in NUL bytes (removed; a logger's padding)")
    if layout.headerless:
        warnings.append(f"{path}: no header: rows read as point name, X, Y, Z of one frame")
    if len(parsed) == 0:
        raise IngestError(f"{path}: line {header_line}: no data rows after the header")
    time_factor = 1.0
    if "time" in specs and not layout.time_is_datetime:
        time_factor = time_unit_factor(specs["time"].unit, f"{path}: line {header_line}")
    frame, time_s, ids, xyz, sigma = _pandas_columns(parsed, specs, factor, time_factor, path, header_line,
                                                     layout)
    if layout.headerless:
        frame = np.zeros(len(parsed), dtype=np.int64)
        time_s = np.zeros(len(parsed))
    if frame is None:
        frame = np.unique(time_s, return_inverse=True)[1].astype(np.int64)
    if time_s is None:
        time_s = frame / float(rate_hz)

    def locate(row: int, key: str) -> str:
        return _locate(path, layout, row, key)

    return build_table(frame, time_s, ids, xyz, sigma, path=path, source=[path], format="points",
                       locate=locate, unit_note=unit_note, warnings=warnings, layout_groups=layout_groups)


def _pandas_columns(frame_data: pd.DataFrame, specs: dict[str, ColumnSpec], factor: float, time_factor: float,
                    path: Path, header_line: int, layout: PointsLayout) -> tuple:
    """frame, time, ids, xyz and sigma columns in mm and s from the ``read_csv`` frame."""
    time_s = None
    if "time" in specs and layout.time_is_datetime:
        time_s = _datetime_seconds(frame_data[specs["time"].position], path, layout)
    elif "time" in specs:
        time_s = _scaled(frame_data[specs["time"].position], time_factor)
    frame = frame_data[specs["frame"].position].to_numpy(dtype=np.int64) if "frame" in specs else None
    xyz = [frame_data[specs[k].position].to_numpy(dtype=float) for k in "xyz"]
    if factor != 1.0:
        xyz = [column * factor for column in xyz]
    sigma = None
    if any(k in specs for k in ("sx", "sy", "sz")):
        sigma = []
        for key in ("sx", "sy", "sz"):
            sigma_factor = _sigma_factor(specs, key, factor, path, header_line)
            sigma.append(np.full(len(frame_data), np.nan) if sigma_factor is None
                         else _scaled(frame_data[specs[key].position], sigma_factor))
    return frame, time_s, frame_data[specs["id"].position], xyz, sigma


_DATETIME_FORMATS = ("ISO8601", "%d.%m.%Y %H:%M:%S.%f", "%d.%m.%Y %H:%M:%S", "%m/%d/%Y %H:%M:%S.%f",
                     "%m/%d/%Y %H:%M:%S")


def _datetime_seconds(column: pd.Series, path: Path, layout: PointsLayout) -> np.ndarray:
    """Seconds since the first row of a date-time column (a leading apostrophe is ignored)."""
    text = column.astype(str).str.strip().str.lstrip("'")
    best = None
    for form in _DATETIME_FORMATS:
        stamps = pd.to_datetime(text, format=form, errors="coerce")
        if not stamps.isna().any():
            return (stamps - stamps.iloc[0]).dt.total_seconds().to_numpy(dtype=float)
        if best is None or stamps.isna().sum() < best.isna().sum():
            best = stamps
    row = int(np.flatnonzero(best.isna().to_numpy())[0])
    raise IngestError(f"{path}: {_locate(path, layout, row, 'time')}: {text.iloc[row]!r} is not a date-time "
                      "(expected e.g. 2022-10-11 15:06:48.043 or 11.10.2022 15:06:48.043)")


def _sigma_factor(specs: dict[str, ColumnSpec], key: str, factor: float, path: Path,
                  header_line: int) -> float | None:
    """Factor to mm of a sigma column (its own unit, else the coordinates'), None without the column."""
    if key not in specs:
        return None
    unit = specs[key].unit
    return factor if unit is None else length_unit_factor(unit, f"{path}: line {header_line}, column "
                                                                f"{specs[key].name!r}")


def _scaled(column: pd.Series, factor: float) -> np.ndarray:
    """Return the column as float64 times ``factor`` (the parsed column itself when the factor is 1)."""
    values = column.to_numpy(dtype=float)
    return values if factor == 1.0 else values * factor


def _parse(path: Path, layout: PointsLayout) -> tuple[pd.DataFrame, int]:
    """Parse with one ``pandas.read_csv`` call; on failure, find the offending line for the message.

    The ID column is read as a categorical (codes straight from the parser, no Python
    string per row); :func:`build_table` turns it into the ``str`` column of the table.
    Every column is parsed (no ``usecols``): the C parser then refuses a row with more
    fields than the header instead of dropping the surplus.

    Returns
    -------
    tuple
        The frame and the number of lines that ended in NUL bytes.
    """
    dtypes: dict[int, str] = {position: "str" for position in range(len(layout.header))}
    dtypes.update({spec.position: ("int64" if key == "frame" else "category" if key == "id" else "float64")
                   for key, spec in layout.columns.items()})
    if layout.time_is_datetime:
        dtypes[layout.columns["time"].position] = "str"
    every_option = _every_option(layout)
    chosen = _parser_options(path, layout, every_option)
    found, nul_lines = _cleaned(path, layout)
    attempts = [chosen] if chosen == every_option else [chosen, every_option]
    # the coordinates (and sigmas) joined into the table's (rows, 3) buffers by the parse
    rows_of = [[layout.columns[k].position for k in keys] for keys in (("x", "y", "z"), ("sx", "sy", "sz"))
               if all(k in layout.columns for k in keys)]
    failure: Exception | None = None
    for options in attempts:
        try:
            return read_csv_at(
                found, layout.header_index + 1, rows_of=rows_of, sep=layout.dialect.sep,
                decimal=layout.dialect.decimal, names=list(range(len(layout.header))), index_col=False,
                dtype=dtypes, skip_blank_lines=True, engine="c", encoding=layout.encoding,
                **options), nul_lines
        except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            failure = exc
    raise IngestError(_diagnose(path, layout, failure)) from None


_COMMENT_LINE = re.compile(rb"(?:^|(?<=[\r\n]))[ \t]*(?:#|//)[^\r\n]*")  # LF, CRLF and CR line ends


def _cleaned(path: Path, layout: PointsLayout) -> tuple[InputFile, int]:
    """Return the export's bytes, without comment lines and line-end NULs when it has any.

    A comment line after the header is blanked (the parser skips blank lines; a ``#``
    inside a field stays data). Decided by byte scans of the one open of the file.
    """
    found = source(path)
    if layout.encoding not in _ASCII_COMPATIBLE or found.size == 0:
        return found, 0
    data, facts = found.data, byte_facts(found)
    start = _data_start(data, layout.header_index + 1)
    has_nul = facts.nul
    has_comment = max(facts.last_hash, facts.last_slashes) >= start
    if not (has_nul or has_comment):
        return found, 0
    raw, nul_lines = strip_line_end_nuls(bytes(data))
    if has_comment:
        raw = raw[:start] + _COMMENT_LINE.sub(b"", raw[start:])
    return InputFile(found.path, raw, found.signature), nul_lines


#: encodings in which the bytes of ``#``, space, delimiters and line ends are those characters
_ASCII_COMPATIBLE = ("utf-8", "utf-8-sig", "latin-1")
_SCAN_BLOCK_BYTES = 1 << 24


def _every_option(layout: PointsLayout) -> dict[str, Any]:
    """Return the ``read_csv`` options any file of this layout may need."""
    options: dict[str, Any] = {}
    if layout.dialect.delimiter != WHITESPACE:
        options["skipinitialspace"] = True
    return options


def _parser_options(path: Path, layout: PointsLayout, every_option: dict[str, Any]) -> dict[str, Any]:
    """Choose the ``read_csv`` options this file needs, each only where it changes the result.

    ``skipinitialspace`` when some field after the header starts with a space: it takes
    pandas off its parallel block parser (about twice the time).  Decided by a byte scan
    at memchr speed; a file in another encoding gets it.
    """
    options = dict(every_option)
    found = source(path)
    data = found.data
    if layout.encoding not in _ASCII_COMPATIBLE or not data:
        return dict(every_option)
    start = _data_start(data, layout.header_index + 1)
    no_space = byte_facts(found).last_space < start
    if "skipinitialspace" in options and (no_space or not _field_starts_with_space(
            data, start, layout.dialect.delimiter.encode("latin-1"))):
        del options["skipinitialspace"]
    return options


def _data_start(data: bytes | mmap.mmap, skipped_lines: int) -> int:
    r"""Byte offset after the first ``skipped_lines`` lines, or 0 when the file has fewer.

    Every ``\r``, ``\n`` and ``\r\n`` ends a line here, which is at least as many line
    ends as the parser counts: the offset is never past the parser's first data row.
    The lines are those of the sniffed head, however long (a 100 kB comment line).
    """
    position = 0
    for _ in range(skipped_lines):
        newline = data.find(b"\n", position)
        carriage = data.find(b"\r", position, newline if newline >= 0 else len(data))  # not past the LF
        ends = [e for e in (newline, carriage) if e >= 0]
        if not ends:
            return 0
        end = min(ends)
        position = end + (2 if data[end:end + 2] == b"\r\n" else 1)
    return position


def _field_starts_with_space(data: bytes | mmap.mmap, start: int, delimiter: bytes) -> bool:
    """Whether a space follows the delimiter or a line end (or opens the data) at or after ``start``."""
    if data.find(b" ", start) < 0:
        return False
    if data[start:start + 1] == b" ":
        return True
    before_field = np.frombuffer(delimiter + b"\n\r", dtype=np.uint8)
    view = np.frombuffer(data, dtype=np.uint8)  # released on return, before the caller closes the map
    for begin in range(start, view.shape[0], _SCAN_BLOCK_BYTES):
        block = view[begin:begin + _SCAN_BLOCK_BYTES + 1]  # one byte of overlap with the next block
        spaces = np.flatnonzero(block[1:] == ord(" "))  # -> positions of spaces, minus one
        if np.isin(block[spaces], before_field).any():
            return True
    return False


def _diagnose(path: Path, layout: PointsLayout, exc: Exception) -> str:
    for number, text in iter_data_lines(path, layout.header_index + 2, layout.encoding):
        problem = row_problem(split_line(text, layout.dialect.delimiter), layout.columns, layout.dialect,
                              len(layout.header), f"the header (line {layout.header_index + 1}) has",
                              layout.time_is_datetime)
        if problem:
            return f"{path}: line {number}{problem}"
    return f"{path}: cannot parse ({str(exc).splitlines()[0]})"


def row_problem(fields: list[str], columns: dict[str, ColumnSpec], dialect: Dialect, n_fields: int,
                expected: str, time_is_datetime: bool = False) -> str | None:
    """Describe what is wrong with one split data row of a point list, or None (error path only).

    Parameters
    ----------
    fields : list of str
        The row split by the file's delimiter.
    columns : dict of str to ColumnSpec
    dialect : Dialect
    n_fields : int
        Fields every row must have.
    expected : str
        Who says so, e.g. ``"the header (line 3) has"``.
    time_is_datetime : bool
        The time column holds date-times (not checked as numbers).

    Returns
    -------
    str or None
        The message after ``"<file>: line <n>"``: ``": 7 field(s), ..."`` or
        ``", column 'X': '12,5' has a decimal comma ..."``.
    """
    if len(fields) != n_fields:
        hint = " (truncated line?)" if len(fields) < n_fields else " (an extra field: nothing read)"
        return f": {len(fields)} field(s), {expected} {n_fields}{hint}"
    for key, spec in columns.items():
        if key == "id" or (key == "time" and time_is_datetime):
            continue
        value = fields[spec.position]
        mixed = decimal_mismatch(value, dialect.decimal)
        if mixed:
            return f", column {spec.name!r}: {mixed}"
        ok = value.lstrip("+-").isdigit() if key == "frame" else _reads_as_float(value, dialect)
        if not ok:
            kind = "an integer" if key == "frame" else "a number"
            return (f", column {spec.name!r}: {value!r} is not {kind} "
                    f"(delimiter {dialect.delimiter!r}, decimal {dialect.decimal!r})")
    return None


def _reads_as_float(value: str, dialect: Dialect) -> bool:
    if decimal_mismatch(value, dialect.decimal):
        return False
    text = value.replace(",", ".") if dialect.decimal == "," else value
    try:
        float(text)
    except ValueError:
        return value == ""  # empty cells are reported by the finite check with their line
    return True


def _locate(path: Path, layout: PointsLayout, row: int, key: str) -> str:
    spec = layout.columns.get(key)
    column = f", column {spec.name!r}" if spec else ""
    number = line_of_row(path, layout.header_index + 2, row, layout.encoding)
    text = next((t for n, t in iter_data_lines(path, number, layout.encoding) if n == number), "")
    n_fields = len(split_line(text, layout.dialect.delimiter))
    short = (f" (the line has {n_fields} of {len(layout.header)} fields: truncated?)"
             if n_fields < len(layout.header) else "")
    return f"line {number}{column}{short}"


def write_points_csv(table: TargetTable, path: str | os.PathLike[str], delimiter: str = ",",
                     decimal: str = ".", digits: int = 10, header_style: str = "metro") -> Path:
    r"""Write a table as a long point list (``points`` format), atomically.

    Parameters
    ----------
    table : TargetTable
    path : path-like
    delimiter : str
        ``","``, ``";"``, ``"\\t"`` or ``" "``.
    decimal : str
        ``"."`` or ``","`` (not with a comma delimiter).
    digits : int
        Decimals written for coordinates, sigmas and times (10 keeps 1e-10 mm).
    header_style : str
        ``"metro"`` (``Frame,Time [s],Point ID,X [mm],...``) or ``"vendor"``
        (``Epoch;Timestamp;Target;X(mm);...;Sigma X(mm)``), both readable.

    Returns
    -------
    Path
    """
    if delimiter not in (",", ";", "\t", " "):
        raise IngestError(f"write_points_csv: delimiter {delimiter!r} not one of ',', ';', tab, space")
    if decimal not in (".", ",") or (decimal == "," and delimiter == ","):
        raise IngestError(f"write_points_csv: decimal {decimal!r} is not usable with delimiter {delimiter!r}")
    headers = {
        "metro": ["Frame", "Time [s]", "Point ID", "X [mm]", "Y [mm]", "Z [mm]", "SX [mm]", "SY [mm]",
                  "SZ [mm]"],
        "vendor": ["Epoch", "Timestamp[s]", "Target", "X(mm)", "Y(mm)", "Z(mm)", "SigmaX(mm)", "SigmaY(mm)",
                   "SigmaZ(mm)"],
    }
    if header_style not in headers:
        raise IngestError(f"write_points_csv: header_style {header_style!r} not one of {sorted(headers)}")
    header = headers[header_style]
    if delimiter == " ":
        header = [h.replace(" ", "") for h in header]
    data = table.data
    has_sigma = table.has_sigma
    names = ["frame", "time_s", "target_id", "x_mm", "y_mm", "z_mm"]
    if has_sigma:
        names += ["sigma_x_mm", "sigma_y_mm", "sigma_z_mm"]
    else:
        header = header[:6]
    if delimiter == " " and data["target_id"].str.contains(r"\s", regex=True).any():
        raise IngestError("write_points_csv: target IDs contain whitespace; use another delimiter")
    lines = ["# metro points export", "# Units: mm", delimiter.join(header)]
    write_text_atomic(path, lines, data[names], delimiter=delimiter, decimal=decimal, digits=digits)
    return Path(path)
