"""Small text helpers of the block formats (Qualisys TSV, Vicon CSV): last-line and block parsing."""

from __future__ import annotations

import io
import os
import re
import warnings
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from .._exceptions import IngestError
from ._sniff import decimal_mismatch


def last_line(path: Path, encoding: str) -> tuple[int, str]:
    """Return the 1-based number and text of the last non-blank line (reads the tail and counts lines)."""
    size = os.path.getsize(path)
    with open(path, "rb") as handle:
        n_newlines = sum(chunk.count(b"\n") for chunk in iter(lambda: handle.read(1 << 20), b""))
        handle.seek(max(0, size - 65536))
        tail = handle.read()
    lines = tail.decode(encoding, errors="replace").splitlines()
    trailing_blank = 0
    for text in reversed(lines):
        if text.strip():
            break
        trailing_blank += 1
    if trailing_blank == len(lines):
        return 0, ""
    ends_with_newline = tail.endswith(b"\n")
    number = n_newlines + (0 if ends_with_newline else 1) - trailing_blank
    return number, lines[len(lines) - 1 - trailing_blank]


def check_last_line(path: Path, delimiter: str, n_columns: int, encoding: str, what: str) -> None:
    """Reject a file whose last line has fewer fields than the header promises (a truncated file)."""
    number, text = last_line(path, encoding)
    n_fields = len(text.split(delimiter))
    if number and n_fields < n_columns:
        raise IngestError(f"{path}: line {number}: the last {what} has {n_fields} of {n_columns} field(s) "
                          "(truncated file?)")


def read_block(path: Path, *, skiprows: int, sep: str, n_columns: int, encoding: str,
               nrows: int | None = None, decimal: str = ".", usecols: Sequence[int] | None = None,
               text_columns: Sequence[int] = ()) -> pd.DataFrame:
    """Parse a numeric block with one ``read_csv`` call; empty cells are NaN; errors name the line.

    Parameters
    ----------
    path : Path
    skiprows : int
        Lines before the block.
    sep, decimal : str
    n_columns : int
        Columns every row must have.
    encoding : str
    nrows : int or None
        Rows of the block (None: to the end of the file).
    usecols : sequence of int or None
        Only these columns are converted (the others are skipped by the tokenizer, never
        stored): the time and memory of a wide export then follow the columns kept.
    text_columns : sequence of int
        Columns read as text (``str``, empty cells NaN) instead of numbers.

    Returns
    -------
    pandas.DataFrame
        Float columns ``0 .. n_columns - 1`` (those of ``usecols`` only, when given).
    """
    source: Path | io.BytesIO = path
    n_names = n_columns
    if usecols is not None and (sep == " " or 2 * len(set(usecols)) >= n_columns):
        usecols = None  # most columns kept: every one is parsed, and the parser refuses a row too long
    if usecols is not None:  # a wide export: the field count of every row is checked by a byte count
        cut = 2 * (max(usecols) + 1) < n_columns  # the columns kept lead the row: the rest is cut off
        source = _leading_fields(path, skiprows, sep, max(usecols) + 1 if cut else None, n_columns) or path
        n_names = max(usecols) + 2 if cut else n_columns  # a cut line ends with its delimiter
    dtype: type | dict = float
    if text_columns:
        dtype = {c: (str if c in set(text_columns) else float) for c in (usecols or range(n_columns))}
    skip = skiprows if source is path else 0  # the cut copy starts at the block
    try:
        with warnings.catch_warnings():
            # pandas only warns when the FIRST row has surplus fields, and drops them: the row would
            # be read shifted (a decimal comma in a comma-delimited export); an error names it
            warnings.simplefilter("error", pd.errors.ParserWarning)
            block = pd.read_csv(source, sep=sep, header=None, skiprows=skip, nrows=nrows, engine="c",
                                names=list(range(n_names)), dtype=dtype, encoding=encoding,
                                decimal=decimal, skip_blank_lines=True, index_col=False,
                                usecols=None if usecols is None else sorted(set(usecols)))
    except (ValueError, pd.errors.ParserError, pd.errors.ParserWarning) as exc:
        raise IngestError(_diagnose(path, skiprows, sep, n_columns, encoding, exc, decimal, text_columns)) from None
    return block


def _leading_fields(path: Path, skiprows: int, sep: str, n_fields: int | None, n_columns: int
                    ) -> io.BytesIO | None:
    """The lines after ``skiprows`` (the block), each cut after its first ``n_fields`` fields.

    With ``n_fields`` None nothing is cut (None is returned): only the field counts are checked.

    The columns of a wide export that are not read (a Motive take's thousands of
    unlabelled-marker columns, after the labelled ones) then never reach the tokenizer:
    one regular expression per 4 MiB block keeps the leading fields of each line (a cut
    line keeps its delimiter: one empty field more). Lines are kept one for one. Every
    non-blank line must still have ``n_columns`` fields (one count of the delimiter per
    block; the first line that has not is named), so a row shifted by a stray delimiter
    is refused, not read shifted.
    """
    byte = sep.encode("latin-1")
    delimiter = re.escape(byte)
    line = re.compile(b"([^\n]*)\n" if n_fields is None else b"((?:[^" + delimiter + b"\n]*" + delimiter
                      + b"){" + str(n_fields).encode() + b"}|[^\n]*)[^\n]*\n")
    out = io.BytesIO()
    number = skiprows
    with open(path, "rb") as handle:
        for _ in range(skiprows):
            handle.readline()
        rest = b""
        for chunk in iter(lambda: handle.read(1 << 22), b""):
            chunk = rest + chunk
            cut = chunk.rfind(b"\n") + 1
            rest = chunk[cut:]
            pieces = line.findall(chunk, 0, cut)
            blank = sum(1 for piece in pieces if not piece.strip())
            if chunk.count(byte, 0, cut) != (len(pieces) - blank) * (n_columns - 1):
                _refuse_field_count(path, chunk[:cut], number, byte, n_columns)
            number += len(pieces)
            if n_fields is not None:
                out.write(b"\n".join(pieces) + b"\n" if pieces else b"")
        if rest:
            _refuse_field_count(path, rest + b"\n", number, byte, n_columns)
            out.write(rest)
    out.seek(0)
    return out if n_fields is not None else None


def _refuse_field_count(path: Path, block: bytes, before: int, byte: bytes, n_columns: int) -> None:
    """Raise naming the first non-blank line of ``block`` without ``n_columns`` fields (error path)."""
    for offset, text in enumerate(block.split(b"\n")[:-1], start=1):
        if text.strip() and text.count(byte) != n_columns - 1:
            n = text.count(byte) + 1
            hint = (" (a decimal comma, or a wrong delimiter?)" if byte == b"," else " (wrong delimiter?)") \
                if n > n_columns else " (truncated line?)"
            raise IngestError(f"{path}: line {before + offset}: {n} fields, expected {n_columns}{hint}")


def _diagnose(path: Path, skiprows: int, sep: str, n_columns: int, encoding: str, exc: Exception,
              decimal: str, text_columns: Sequence[int] = ()) -> str:
    with open(path, encoding=encoding, errors="replace") as handle:
        for number, text in enumerate(handle, start=1):
            if number <= skiprows or not text.strip():
                continue
            fields = text.rstrip("\r\n").split(sep)
            if len(fields) > n_columns:
                hint = "a decimal comma, or a wrong delimiter?" if sep == "," else "wrong delimiter?"
                return f"{path}: line {number}: {len(fields)} fields, expected {n_columns} ({hint})"
            for column, value in enumerate(fields):
                value = value.strip()
                if not value or column in text_columns:
                    continue
                mixed = decimal_mismatch(value, decimal)
                if mixed:
                    return f"{path}: line {number}, column {column + 1}: {mixed}"
                try:
                    float(value.replace(",", ".") if decimal == "," else value)
                except ValueError:
                    return f"{path}: line {number}, column {column + 1}: {value!r} is not a number"
    return f"{path}: cannot parse the data block ({str(exc).splitlines()[0]})"
