"""Small text helpers of the block formats (Qualisys TSV, Vicon CSV): last-line and block parsing."""

from __future__ import annotations

import io
import mmap
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .._exceptions import IngestError
from ._sniff import decimal_mismatch
from ._source import count_byte, read_csv_at, source


def last_line(path: Path, encoding: str) -> tuple[int, str]:
    """Return the 1-based number and text of the last non-blank line (reads the tail and counts lines)."""
    data = source(path).data
    n_newlines = count_byte(data, ord("\n"))
    tail = bytes(data[max(0, len(data) - 65536):])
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
    found = source(path)
    cut_copy: io.BytesIO | None = None
    n_names = n_columns
    if not wide_selection(usecols, n_columns, sep):
        usecols = None  # most columns kept: every one is parsed, and the parser refuses a row too long
    if usecols is not None:  # a wide export: the field count of every row is checked by a byte count
        cut = 2 * (max(usecols) + 1) < n_columns  # the columns kept lead the row: the rest is cut off
        cut_copy = _leading_fields(path, skiprows, sep, max(usecols) + 1 if cut else None, n_columns)
        n_names = max(usecols) + 2 if cut else n_columns  # a cut line ends with its delimiter
    dtype: type | dict = float
    if text_columns:
        dtype = {c: (str if c in set(text_columns) else float) for c in (usecols or range(n_columns))}
    options = {"sep": sep, "nrows": nrows, "engine": "c", "names": list(range(n_names)), "dtype": dtype,
               "encoding": encoding, "decimal": decimal, "skip_blank_lines": True, "index_col": False,
               "usecols": None if usecols is None else sorted(set(usecols))}
    try:
        with warnings.catch_warnings():
            # pandas only warns when the FIRST row has surplus fields, and drops them: the row would
            # be read shifted (a decimal comma in a comma-delimited export); an error names it
            warnings.simplefilter("error", pd.errors.ParserWarning)
            if cut_copy is not None:  # the cut copy starts at the block
                block = pd.read_csv(cut_copy, header=None, **options)
            else:
                block = read_csv_at(found, skiprows, **options)
    except (ValueError, pd.errors.ParserError, pd.errors.ParserWarning) as exc:
        raise IngestError(_diagnose(path, skiprows, sep, n_columns, encoding, exc, decimal,
                                    text_columns)) from None
    return block


def wide_selection(usecols: Sequence[int] | None, n_columns: int, sep: str) -> bool:
    """Whether :func:`read_block` reads these columns by selection (and checks every row's field count)."""
    return usecols is not None and sep != " " and 2 * len(set(usecols)) < n_columns


def _leading_fields(path: Path, skiprows: int, sep: str, n_fields: int | None, n_columns: int
                    ) -> io.BytesIO | None:
    """Return the lines after ``skiprows`` (the block), each cut after its first ``n_fields`` fields.

    The columns of a wide export that are not read (a Motive take's thousands of
    unlabelled-marker columns, after the labelled ones) then never reach the tokenizer: per
    4 MiB block, numpy finds the delimiters and line ends and each line is cut after its
    ``n_fields``-th delimiter (which it keeps: one empty field more). Lines are kept one
    for one. Every non-blank line must still have ``n_columns`` fields (counted in the same
    pass; the first line that has not is named), so a row shifted by a stray delimiter is
    refused, not read shifted. With ``n_fields`` None nothing is cut (None is returned):
    only the field counts are checked.
    """
    byte = sep.encode("latin-1")[0]
    out = io.BytesIO() if n_fields is not None else None
    data = source(path).data  # the export's one open (a memory map when large: no copy of the file)
    start = 0
    for _ in range(skiprows):
        newline = data.find(b"\n", start)
        start = len(data) if newline < 0 else newline + 1
    size = len(data)
    if size == start:
        return out
    number, released = skiprows, 0
    while start < size:
        stop = data.rfind(b"\n", start, min(size, start + (1 << 22))) + 1
        if stop <= start:  # a line longer than the block, or the last line without a line end
            stop = data.find(b"\n", start) + 1 or size
        number = _cut_block(path, data, start, stop, number, byte, n_fields, n_columns, out)
        done = stop - stop % mmap.PAGESIZE
        if isinstance(data, mmap.mmap) and hasattr(mmap, "MADV_DONTNEED") and done > released:
            data.madvise(mmap.MADV_DONTNEED, released, done - released)  # the pages read leave the process
            released = done  # (not the page cache: a later look at them maps them again)
        start = stop
    if out is not None:
        out.seek(0)
    return out


def _field_count_problem(path: Path, buf: np.ndarray, starts: np.ndarray, blank: np.ndarray, before: int,
                         byte: int, n_columns: int) -> str:
    """Name the first non-blank line without ``n_columns`` fields (the error path)."""
    positions = np.flatnonzero(buf == byte)
    counts = np.diff(np.append(np.searchsorted(positions, starts), positions.shape[0]))  # -> (L,)
    line = int(np.flatnonzero(~blank & (counts != n_columns - 1))[0])
    n = int(counts[line]) + 1
    hint = (" (a decimal comma, or a wrong delimiter?)" if byte == ord(",") else " (wrong delimiter?)") \
        if n > n_columns else " (truncated line?)"
    return f"{path}: line {before + line + 1}: {n} fields, expected {n_columns}{hint}"


def _prefix_bytes(block: bytes | mmap.mmap, start: int, byte: int, n_fields: int) -> int:
    """Bytes of the first ``n_fields`` fields (with their delimiters) of the line at ``start``."""
    delimiter, position = bytes([byte]), start
    for _ in range(n_fields):
        position = block.find(delimiter, position) + 1
    return position - start


def _cut_block(path: Path, data: bytes | mmap.mmap, begin: int, end: int, before: int, byte: int,
               n_fields: int | None, n_columns: int, out: io.BytesIO | None) -> int:
    """Check (and cut, into ``out``) the lines in ``data[begin:end]``; return the line number after them."""
    buf = np.frombuffer(data, dtype=np.uint8, count=end - begin, offset=begin)  # a view of the map
    ends = np.flatnonzero(buf == 10)  # -> (L,) line ends
    if ends.shape[0] == 0 or ends[-1] != buf.shape[0] - 1:  # the last line has no line end
        ends = np.append(ends, buf.shape[0])
    starts = np.concatenate([[0], ends[:-1] + 1])
    length = ends - starts
    blank = (length == 0) | ((length == 1) & (buf[np.minimum(starts, buf.shape[0] - 1)] == 13))
    if np.count_nonzero(buf == byte) != int((~blank).sum()) * (n_columns - 1):  # else every line is right
        problem = _field_count_problem(path, buf, starts, blank, before, byte, n_columns)
        del buf  # no view of the map may outlive it (the error unwinds through its closing)
        raise IngestError(problem)
    if out is not None:
        cuts = ends.copy()
        rows = np.flatnonzero(~blank)
        window = _prefix_bytes(data, begin + int(starts[rows[0]]), byte, n_fields) * 5 // 4 + 32 \
            if rows.size else 0
        # (the leading fields of the first line, and a margin; doubled for the lines they do not hold)
        while rows.size:
            columns = np.arange(window)
            index = starts[rows, None] + columns  # -> (r, window)
            inside = columns < length[rows, None]
            hits = np.cumsum((buf[np.minimum(index, buf.shape[0] - 1)] == byte) & inside, axis=1,
                             dtype=np.int32) >= n_fields
            found = hits[:, -1]
            cuts[rows[found]] = starts[rows[found]] + np.argmax(hits[found], axis=1) + 1
            rows = rows[~found]
            window *= 2
        pieces = [data[begin + a:begin + b] for a, b in zip(starts.tolist(), cuts.tolist(), strict=True)]
        out.write(b"\n".join(pieces) + b"\n")
    del buf  # the view must go before the map is closed
    return before + len(ends)


def _diagnose(path: Path, skiprows: int, sep: str, n_columns: int, encoding: str, exc: Exception,
              decimal: str, text_columns: Sequence[int] = ()) -> str:
    with source(path).lines(encoding) as handle:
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
