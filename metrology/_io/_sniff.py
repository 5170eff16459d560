"""Text-export sniffing shared by the text readers: encoding, preamble, header, delimiter, units.

Only the first few KB of a file are inspected here; the bulk is parsed by one
``pandas.read_csv`` call in the reader. Everything that can go wrong is raised as
an :class:`~metrology.IngestError` naming the file and the line.
"""

from __future__ import annotations

import codecs
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .._exceptions import IngestError
from ._source import byte_facts, source

HEAD_BYTES = 65536
SAMPLE_LINES = 20
#: the head is read on (doubling) until it holds this many complete lines, up to MAX_HEAD_BYTES
HEAD_LINES = 64
MAX_HEAD_BYTES = 1 << 24
#: a target ID longer than this (characters) is not an ID (a runaway field): refused
MAX_ID_CHARS = 256

#: factor that converts a length in the unit to mm
LENGTH_UNITS_TO_MM: dict[str, float] = {
    "mm": 1.0, "m": 1000.0, "cm": 10.0, "um": 1e-3, "µm": 1e-3, "μm": 1e-3, "micron": 1e-3,
    "microns": 1e-3,
}
TIME_UNITS_TO_S: dict[str, float] = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}

DELIMITER_NAMES = {",": "comma", ";": "semicolon", "\t": "tab", " ": "whitespace"}
WHITESPACE = " "  # our token for "runs of spaces/tabs"

#: canonical column key -> normalised header names (lower case, no spaces/_/-/./units)
COLUMN_ALIASES: dict[str, tuple[str, ...]] = {
    "frame": ("epoch", "frame", "image", "frameno", "framenumber", "framenr", "epochno",
              "epochnumber", "epochnr", "imageno", "imagenumber", "frameindex", "epochindex"),
    "time": ("time", "timestamp", "t", "times", "timesec", "epochtime", "timeofday"),
    "id": ("point", "pointid", "pointname", "pointno", "pointnumber", "target", "targetid", "targetname",
           "name", "id", "label", "marker", "markername", "markerid"),
    "x": ("x", "xcoord", "xcoordinate", "coordx", "posx"),
    "y": ("y", "ycoord", "ycoordinate", "coordy", "posy"),
    "z": ("z", "zcoord", "zcoordinate", "coordz", "posz"),
    "sx": ("sx", "sigmax", "rmsx", "stdx", "sdx", "σx", "devx", "stddevx", "uncx", "ux"),
    "sy": ("sy", "sigmay", "rmsy", "stdy", "sdy", "σy", "devy", "stddevy", "uncy", "uy"),
    "sz": ("sz", "sigmaz", "rmsz", "stdz", "sdz", "σz", "devz", "stddevz", "uncz", "uz"),
}
COLUMN_KEYS = tuple(COLUMN_ALIASES)
#: accepted spellings of the keys in a ``columns="frame=Epoch,..."`` override
OVERRIDE_KEYS: dict[str, str] = {
    "frame": "frame", "epoch": "frame", "time": "time", "time_s": "time", "id": "id", "target": "id",
    "target_id": "id", "point": "id", "name": "id", "x": "x", "y": "y", "z": "z", "x_mm": "x",
    "y_mm": "y", "z_mm": "z", "sx": "sx", "sy": "sy", "sz": "sz", "sigma_x": "sx", "sigma_y": "sy",
    "sigma_z": "sz", "sigma_x_mm": "sx", "sigma_y_mm": "sy", "sigma_z_mm": "sz",
}
ALIAS_TO_KEY = {alias: key for key, aliases in COLUMN_ALIASES.items() for alias in aliases}
_UNIT_IN_BRACKETS = re.compile(r"[\[(]\s*([^\])]*?)\s*[\])]")
_UNIT_SUFFIX = re.compile(r"^(.*?)[_ ](mm|m|cm|um|µm|s|ms)$")
_PREAMBLE_KV = re.compile(r"^\s*(?:#|//)?\s*([A-Za-z][A-Za-z0-9 _/()\[\]-]{0,40}?)\s*[:=;\t,]\s*(.*?)\s*$")
_DECIMAL_COMMA_NUMBER = re.compile(r"^[+-]?\d+,\d+(?:[eE][+-]?\d+)?$")
_NUMBER = re.compile(r"^[+-]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][+-]?\d+)?$|^[+-]?(?:nan|inf|infinity)$",
                     re.IGNORECASE)


def is_number(token: str) -> bool:
    """Whether a text token reads as a number (decimal point or comma, nan, inf)."""
    return bool(_NUMBER.match(token.strip()))


def decimal_mismatch(value: str, decimal: str) -> str | None:
    """Say why a field is not a number of this file when it is one written with the other decimal mark.

    Parameters
    ----------
    value : str
        The field as written.
    decimal : str
        The file's decimal mark, ``"."`` or ``","``.

    Returns
    -------
    str or None
        ``"'12,5' has a decimal comma but the file uses decimal points (mixed decimal
        marks)"``, or None when the field does not use the other mark.

    Examples
    --------
    >>> decimal_mismatch("12,5", ".")
    "'12,5' has a decimal comma but the file uses decimal points (mixed decimal marks)"
    >>> decimal_mismatch("12.5", ".") is None
    True
    """
    other = "," if decimal == "." else "."
    text = value.strip()
    if other not in text or not is_number(text):
        return None
    mark, marks = ("comma", "points") if other == "," else ("point", "commas")
    return f"{value!r} has a decimal {mark} but the file uses decimal {marks} (mixed decimal marks)"


@dataclass(frozen=True)
class ColumnSpec:
    """One header column recognised as a canonical key.

    Attributes
    ----------
    key : str
        ``frame``, ``time``, ``id``, ``x``, ``y``, ``z``, ``sx``, ``sy`` or ``sz``.
    position : int
        0-based position in the row.
    name : str
        The header text as written.
    unit : str or None
        Unit written in the header (``[mm]``, ``(m)``, ``_mm`` ...), lower case.
    """

    key: str
    position: int
    name: str
    unit: str | None


@dataclass(frozen=True)
class TextHead:
    """What the first KB of a text export say about its layout.

    Attributes
    ----------
    path : Path
    lines : list of str
        The first complete lines of the file (without line ends).
    complete : bool
        True when ``lines`` hold the whole file.
    preamble : dict
        ``key: value`` pairs from comment / preamble lines before the header,
        keys lower case.
    """

    path: Path
    lines: list[str]
    complete: bool
    preamble: dict[str, str] = field(default_factory=dict)


def read_head(path: Path, n_bytes: int = HEAD_BYTES) -> TextHead:
    """Read and decode the start of a text file; reject empty and binary files.

    Parameters
    ----------
    path : Path
        An export (its bytes come from :func:`_source.source`: the one open of the read).
    n_bytes : int
        How much to look at.

    Returns
    -------
    TextHead
        With an empty preamble (filled by :func:`find_header`).
    """
    data = source(path).data  # the export opened once (metrology._io._source)
    raw = data[:n_bytes + 1]
    # a long line (a 100 kB comment before the header) must not push the header out of
    # the head: read on, doubling, until it holds enough complete lines or the file ends
    while len(raw) > n_bytes and n_bytes < MAX_HEAD_BYTES and _complete_lines(raw) < HEAD_LINES:
        n_bytes *= 2
        raw = data[:n_bytes + 1]
    if not raw.strip():
        raise IngestError(f"{path}: file is empty")
    complete = len(raw) <= n_bytes
    raw = raw[:n_bytes]
    raw = strip_line_end_nuls(raw)[0]  # a logger's padding before line ends, not binary data
    nul = raw.find(b"\x00")
    kind = _binary_kind(raw)
    if kind is not None:
        raise IngestError(f"{path}: {kind}")
    if nul >= 0:
        raise IngestError(f"{path}: not a text export (binary data at byte {nul}); for C3D files use "
                          "format 'c3d'")
    text = decode(raw, path, final=complete)
    lines = text.splitlines()
    if not complete and lines:
        lines = lines[:-1]  # the last line may be cut by the byte limit
    return TextHead(path=path, lines=lines, complete=complete)


_LINE_END_NULS = re.compile(rb"\x00+(?=\r|\n|$)")


def strip_line_end_nuls(raw: bytes) -> tuple[bytes, int]:
    r"""Remove runs of NUL bytes that end a line (or the data); return the bytes and the lines cleaned.

    Some data loggers pad rows with ``\x00`` before the line end; a NUL elsewhere is
    binary data and stays (the caller refuses the file).

    Examples
    --------
    >>> strip_line_end_nuls(b"a;1\x00\x00\nb;2\n")
    (b'a;1\nb;2\n', 1)
    """
    if b"\x00" not in raw:
        return raw, 0
    cleaned, count = _LINE_END_NULS.subn(b"", raw)
    return cleaned, count


def _complete_lines(raw: bytes) -> int:
    """Count the line ends in ``raw`` (LF, or CR for old Mac files)."""
    return max(raw.count(b"\n"), raw.count(b"\r"))


_CONTROL = re.compile("[\x00-\x08\x0b\x0e-\x1f]")  # control characters other than tab, LF, FF, CR


def decode(raw: bytes, path: Path, final: bool = True) -> str:
    """Decode bytes as UTF-8 (BOM allowed), falling back to Latin-1; reject control-character junk.

    With ``final`` False (``raw`` is the head of a longer file) a UTF-8 character cut by
    the end of ``raw`` is dropped, not a reason for Latin-1.
    """
    try:
        text, _ = codecs.utf_8_decode(raw[3:] if raw.startswith(codecs.BOM_UTF8) else raw, "strict", final)
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    control = len(_CONTROL.findall(text))  # C speed: a wide export's head is megabytes
    if control > max(2, len(text) // 100):
        raise IngestError(f"{path}: not a text export ({control} control characters in the first "
                          f"{len(raw)} bytes)")
    return text


def file_encoding(path: Path) -> str:
    """Return the whole file's encoding: UTF-8 (``utf-8-sig`` with a BOM) when every byte is, else Latin-1.

    Every byte is looked at (a Latin-1 ``°`` in a comment or a name after the first MB
    makes the file Latin-1): ASCII blocks are passed at memory speed
    (``bytes.isascii``), only blocks with other bytes are decoded.
    """
    found = source(path)
    data = found.data
    bom = data[:3] == codecs.BOM_UTF8
    if byte_facts(found).ascii:  # (the one pass over the bytes the other checks share)
        return "utf-8"
    decoder = codecs.getincrementaldecoder("utf-8")()
    for start in range(0, len(data), _ENCODING_BLOCK_BYTES):
        block = data[start:start + _ENCODING_BLOCK_BYTES]
        if block.isascii() and not decoder.getstate()[0]:
            continue
        try:
            decoder.decode(block)
        except UnicodeDecodeError:
            return "latin-1"
    try:
        decoder.decode(b"", final=True)
    except UnicodeDecodeError:  # the file ends inside a multi-byte sequence
        return "latin-1"
    return "utf-8-sig" if bom else "utf-8"


_ENCODING_BLOCK_BYTES = 1 << 22


def is_comment(line: str) -> bool:
    """Whether a line is blank or a ``#`` / ``//`` comment."""
    stripped = line.strip()
    return not stripped or stripped.startswith(("#", "//"))


def split_line(line: str, delimiter: str) -> list[str]:
    """Split one line by a delimiter (``" "`` means runs of whitespace); fields stripped."""
    if delimiter == WHITESPACE:
        return line.split()
    return [field_.strip() for field_ in line.split(delimiter)]


def normalise_name(name: str) -> tuple[str, str | None]:
    """Normalise a header name and extract the unit it carries.

    Parameters
    ----------
    name : str
        E.g. ``"X [mm]"``, ``"Sigma X (µm)"``, ``"x_mm"``, ``"Time [s]"``.

    Returns
    -------
    tuple of (str, str or None)
        The alias key (lower case, without spaces, ``_``, ``-``, ``.``) and the unit.

    Examples
    --------
    >>> normalise_name("Sigma X (µm)")
    ('sigmax', 'µm')
    >>> normalise_name("x_mm")
    ('x', 'mm')
    """
    text = name.strip().strip('"').strip("'")
    unit = None
    match = _UNIT_IN_BRACKETS.search(text)
    if match:
        unit = match.group(1).strip().lower() or None
        text = (text[: match.start()] + text[match.end():]).strip()
    else:
        suffix = _UNIT_SUFFIX.match(text.lower())
        if suffix:
            text, unit = suffix.group(1), suffix.group(2)
    key = re.sub(r"[\s_\-.:#]", "", text.lower())
    return key, unit


def map_columns(header: Sequence[str], override: dict[str, str] | None, path: Path,
                header_line: int) -> dict[str, ColumnSpec]:
    """Map header names to canonical keys, applying a ``columns=`` override.

    Parameters
    ----------
    header : sequence of str
        Header fields in order.
    override : dict or None
        Canonical key -> header name (case-insensitive) or 1-based column number.
    path : Path
    header_line : int
        1-based line number of the header, for messages.

    Returns
    -------
    dict of str to ColumnSpec
    """
    specs: dict[str, ColumnSpec] = {}
    for position, name in enumerate(header):
        key, unit = normalise_name(name)
        canonical = ALIAS_TO_KEY.get(key)
        if canonical is None or canonical in specs:
            continue
        specs[canonical] = ColumnSpec(canonical, position, name, unit)
    for key, wanted in (override or {}).items():
        if wanted is None:  # switched off
            specs.pop(key, None)
            continue
        position = _find_column(header, wanted)
        if position is None:
            raise IngestError(f"{path}: line {header_line}: column {wanted!r} (given for {key}) is not "
                              f"in the header ({', '.join(header)})")
        specs = {k: v for k, v in specs.items() if v.position != position or k == key}
        specs[key] = ColumnSpec(key, position, header[position], normalise_name(header[position])[1])
    return specs


def _find_column(header: Sequence[str], wanted: str) -> int | None:
    if wanted.isdigit():
        index = int(wanted) - 1
        return index if 0 <= index < len(header) else None
    lowered = [h.strip().lower() for h in header]
    return lowered.index(wanted.strip().lower()) if wanted.strip().lower() in lowered else None


def parse_columns_override(columns: str | dict[str, str] | None) -> dict[str, str] | None:
    """Parse ``"frame=Epoch,time=T,id=Name,x=X,..."`` into canonical key -> header name.

    Parameters
    ----------
    columns : str or dict or None
        ``KEY=none`` (or ``{KEY: None}``) switches a detected column off.

    Returns
    -------
    dict or None
        Canonical key -> header name, or None for a column switched off.
    """
    if columns is None:
        return None
    items = columns.items() if isinstance(columns, dict) else (
        part.split("=", 1) if "=" in part else (part, "") for part in str(columns).split(",") if part.strip())
    parsed: dict[str, str | None] = {}
    for key, value in items:
        canonical = OVERRIDE_KEYS.get(str(key).strip().lower())
        if canonical is not None and (value is None or str(value).strip().lower() == "none"):
            parsed[canonical] = None
            continue
        if canonical is None or not str(value).strip():
            raise IngestError(
                f"columns: cannot read {key}={value!r}; expected KEY=HEADER with KEY one of "
                f"frame, time, id, x, y, z, sx, sy, sz (e.g. 'frame=Epoch,time=T,id=Name', or "
                f"'time=none' to ignore a column)")
        parsed[canonical] = str(value).strip()
    return parsed


def parse_preamble_line(line: str) -> tuple[str, str] | None:
    """``Units: mm`` / ``# Units = mm`` / ``# Time [s]: 0.25`` -> (key lower, value), else None."""
    match = _PREAMBLE_KV.match(line)
    if not match:
        return None
    return match.group(1).strip().lower(), match.group(2).strip()


def length_unit_factor(unit: str, where: str) -> float:
    """Factor from a length unit to mm, or an :class:`IngestError` naming ``where``."""
    factor = LENGTH_UNITS_TO_MM.get(unit.strip().lower().replace("micrometre", "um"))
    if factor is None:
        raise IngestError(f"{where}: unknown length unit {unit!r}; expected one of mm, m, cm, µm")
    return factor


def time_unit_factor(unit: str | None, where: str) -> float:
    """Factor from a time unit to seconds (None -> seconds)."""
    if unit is None:
        return 1.0
    factor = TIME_UNITS_TO_S.get(unit.strip().lower())
    if factor is None:
        raise IngestError(f"{where}: unknown time unit {unit!r}; expected s or ms")
    return factor


def merge_whitespace_header(tokens: list[str]) -> list[str]:
    """Re-join whitespace-split header tokens: ``X [mm]`` and ``Point ID`` are one name each.

    Examples
    --------
    >>> merge_whitespace_header(["Point", "ID", "X", "[mm]", "Sigma", "X"])
    ['Point ID', 'X [mm]', 'Sigma X']
    """
    merged: list[str] = []
    for token in tokens:
        if merged and (_UNIT_IN_BRACKETS.fullmatch(token) or _joins(merged[-1], token)):
            merged[-1] = f"{merged[-1]} {token}"
        else:
            merged.append(token)
    return merged


def _joins(previous: str, token: str) -> bool:
    joined = ALIAS_TO_KEY.get(normalise_name(previous + token)[0])
    alone = ALIAS_TO_KEY.get(normalise_name(previous)[0])
    return joined is not None and alone in (None, joined)


@dataclass(frozen=True)
class Dialect:
    """Delimiter and decimal mark of a delimited text export."""

    delimiter: str
    decimal: str

    @property
    def sep(self) -> str:
        """The ``sep`` argument for :func:`pandas.read_csv`."""
        return r"\s+" if self.delimiter == WHITESPACE else self.delimiter


def detect_dialect(header_line: str, data_lines: Sequence[tuple[int, str]], path: Path,
                   header_number: int, numeric_positions: Sequence[int] | None = None,
                   delimiter: str | None = None) -> tuple[Dialect, list[str]]:
    """Choose the delimiter that splits the header and the sample rows into equal field counts.

    Parameters
    ----------
    header_line : str
    data_lines : sequence of (int, str)
        (1-based line number, text) of the first data rows.
    path : Path
    header_number : int
        1-based line number of the header.
    numeric_positions : sequence of int or None
        Columns whose fields decide the decimal mark (all when None).
    delimiter : str or None
        Force a delimiter.

    Returns
    -------
    tuple of (Dialect, list of str)
        The dialect and the header fields.
    """
    candidates = [delimiter] if delimiter else ["\t", ";", ",", WHITESPACE]
    first_failure: tuple[str, int, int, int] | None = None
    for candidate in candidates:
        header = split_line(header_line, candidate)
        if candidate == WHITESPACE:
            header = merge_whitespace_header(header)
        if len(header) < 4:
            continue
        bad = next(((number, len(split_line(text, candidate))) for number, text in data_lines
                    if len(split_line(text, candidate)) != len(header)), None)
        if bad is None:
            return Dialect(candidate, _decimal_mark(candidate, data_lines, numeric_positions)), header
        if first_failure is None:
            first_failure = (candidate, len(header), *bad)
    if first_failure is None:
        raise IngestError(f"{path}: line {header_number}: cannot split the header into at least 4 columns "
                          "with any delimiter (comma, semicolon, tab, whitespace)")
    candidate, n_header, number, n_fields = first_failure
    raise IngestError(f"{path}: line {number}: {n_fields} field(s) split by {DELIMITER_NAMES[candidate]} but "
                      f"the header (line {header_number}) has {n_header}; wrong or mixed delimiter")


def _decimal_mark(delimiter: str, data_lines: Sequence[tuple[int, str]],
                  numeric_positions: Sequence[int] | None) -> str:
    if delimiter == ",":
        return "."
    for _, text in data_lines:
        fields = split_line(text, delimiter)
        chosen = fields if numeric_positions is None else [
            fields[i] for i in numeric_positions if i < len(fields)]
        if any(_DECIMAL_COMMA_NUMBER.match(f) for f in chosen):
            return ","
    return "."


def iter_data_lines(path: Path, start_line: int, encoding: str) -> Iterator[tuple[int, str]]:
    """Yield (1-based line number, text) of non-comment lines from ``start_line`` on (error path only)."""
    with source(path).lines(encoding) as handle:
        for number, text in enumerate(handle, start=1):
            if number >= start_line and not is_comment(text):
                yield number, text.rstrip("\r\n").rstrip("\x00")


def line_of_row(path: Path, start_line: int, row: int, encoding: str) -> int:
    """1-based file line of data row ``row`` (0-based, comments and blanks skipped); error path only."""
    for index, (number, _) in enumerate(iter_data_lines(path, start_line, encoding)):
        if index == row:
            return number
    return -1


def _binary_kind(raw: bytes) -> str | None:
    """Name a file that is text in a wrapper metro does not read (UTF-16/32, gzip, zip)."""
    if raw.startswith((b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff")):
        return "UTF-32 text: save the export as UTF-8 (or Latin-1) and ingest that"
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        return "UTF-16 text: save the export as UTF-8 (or Latin-1) and ingest that"
    if raw.startswith(b"\x1f\x8b"):
        return "gzip-compressed: decompress it first (gunzip) and ingest the file inside"
    if raw.startswith(b"PK\x03\x04"):
        return "a zip archive: extract it first and ingest the files inside"
    return None
