r"""Compiled parse of clean delimited point lists (numba), for the ``points`` reader.

A long point list is a few million short lines of digits.  ``pandas.read_csv`` tokenises
every field into a buffer, converts it, builds a frame and a categorical; this kernel
reads each line once, straight into the table's buffers: frame numbers, times, ID codes
and the (rows, 3) coordinate and sigma buffers the campaign store and the pose kernel
take as they are.  The body is split at line ends between threads (the loop releases
the GIL).

It takes only what it can read exactly as pandas does, and declines the whole file on
anything else (the caller then runs ``pandas.read_csv``, whose results and messages are
the reference):

- one-byte delimiter (``,`` ``;`` tab) or runs of spaces and tabs (``" "``, pandas'
  ``sep=r"\s+"``: none counted at the start or end of a line), ``.`` or ``,`` as the
  decimal mark, ``\n`` or ``\r\n`` line ends, empty lines;
- numbers as ``[-]digits[.digits]`` with at most 15 significant digits: the integer
  mantissa is exact in a double and so is the power of ten, and one IEEE division gives
  the correctly rounded value, which is what pandas' own converter computes for them;
  exponents, signs ``+``, spaces, ``nan``/``inf`` and empty cells are declined;
- IDs up to 32 bytes without quotes, ``#``, control bytes or a leading space, at most
  256 distinct per thread, none of pandas' NA spellings (``NA``, ``null`` ...: pandas
  reads those as missing).

Held equal to the pandas path by ``tests/test_io_fastcsv.py``.
"""

from __future__ import annotations

import mmap
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .. import _engine
from .._jit import jit, jit_inline

#: role of a field in a line (the kernel's ``roles`` array)
SKIP, FRAME, TIME, ID, X, Y, Z, SX, SY, SZ = range(10)
#: field name of the reader's column specs -> role
ROLE_OF_KEY = {"frame": FRAME, "time": TIME, "id": ID, "x": X, "y": Y, "z": Z, "sx": SX, "sy": SY, "sz": SZ}

_MAX_KEY_BYTES = 32
_MAX_KEYS = 256
_MAX_DIGITS = 15  # 10**15 < 2**53: the mantissa is exact
_MAX_FRAME_DIGITS = 18
_POW10 = np.array([10.0 ** k for k in range(_MAX_DIGITS + 1)])
#: bytes per thread below which a second thread does not pay for itself
_MIN_BYTES_PER_THREAD = 4 << 20

_TAB, _NEWLINE, _RETURN, _SPACE, _QUOTE, _HASH, _MINUS = 9, 10, 13, 32, 34, 35, 45


@dataclass(frozen=True, eq=False)
class ParsedRows:
    """Columns of a cleanly parsed body, in file order.

    Attributes
    ----------
    frame : numpy.ndarray of int64, shape (rows,), or None
        None when the layout has no frame column.
    time : numpy.ndarray of float64, shape (rows,), or None
    id_codes : numpy.ndarray of intp, shape (rows,)
        Index into ``id_names`` (first appearance order).
    id_names : list of str
    xyz : numpy.ndarray of float64, shape (rows, 3)
        As written in the file (no unit factor applied).
    sigma : numpy.ndarray of float64, shape (rows, 3), or None
        NaN in the axes without a column; None when no sigma column exists.
    xyz_range : numpy.ndarray, shape (2, 3)
        Per-axis minimum and maximum of ``xyz``, tracked while parsing.
    sigma_range : numpy.ndarray, shape (2, 3), or None
        The same for ``sigma`` (NaN for the axes without a column).
    """

    frame: np.ndarray | None
    time: np.ndarray | None
    id_codes: np.ndarray
    id_names: list[str]
    xyz: np.ndarray
    sigma: np.ndarray | None
    xyz_range: np.ndarray
    sigma_range: np.ndarray | None


def warm_up() -> bool:
    """Compile the parser (or load it from the on-disk cache) on a two-line body.

    Returns
    -------
    bool
        False when numba is not available (nothing to compile).
    """
    if not _engine.available():
        return False
    body = np.frombuffer(b"0,0.0,B1,1.5,-2.25,3,0.01\n1,0.01,B1,1.5,-2.25,3,0.01\n", dtype=np.uint8)
    roles = np.array([FRAME, TIME, ID, X, Y, Z, SX], dtype=np.int64)
    return _parse_pieces([(body, 0, body.shape[0])], roles, ord(","), ord("."), "ascii") is not None


def parse_clean(path, start: int, roles: list[int], delimiter: str, decimal: str, encoding: str,
                threads: int | None = None) -> ParsedRows | None:
    """Parse the data lines of a points file from byte ``start`` on, or decline (None).

    Parameters
    ----------
    path : path-like
    start : int
        Byte offset of the first data line (after the header).
    roles : list of int
        Role of each field of a line (:data:`SKIP`, :data:`FRAME`, ...), one per header column.
    delimiter, decimal : str
        One character each; a space delimiter means runs of spaces and tabs.
    encoding : str
        Of the IDs; an ASCII-compatible one (the caller checks).
    threads : int or None
        None: as many as the CPUs allow and the size repays.

    Returns
    -------
    ParsedRows or None
        None when some line is not of the clean form the kernel reads exactly as pandas does.
    """
    if len(delimiter) != 1 or delimiter in "\r\n\"" or decimal not in (".", ",") or decimal == delimiter:
        return None
    roles_array = np.asarray(roles, dtype=np.int64)
    if np.count_nonzero(roles_array == ID) != 1:
        return None
    with open(path, "rb") as handle:
        try:
            data = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError):  # empty or unmappable
            return None
    try:
        return _parse_mapped(data, start, roles_array, ord(delimiter), ord(decimal), encoding, threads)
    finally:
        data.close()


def _parse_mapped(data: mmap.mmap, start: int, roles: np.ndarray, delimiter: int, decimal: int, encoding: str,
                  threads: int | None) -> ParsedRows | None:
    end = data.rfind(b"\n") + 1  # the body the kernel reads: every line ends with "\n" there
    tail = data[max(end, start):]
    if tail.strip(b"\r") and tail.strip() == b"":  # a last line of spaces: pandas decides
        return None
    buffer = np.frombuffer(data, dtype=np.uint8)
    try:
        bounds = _chunk_bounds(data, start, max(end, start), threads)
        pieces = [(buffer, a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]
        if tail.strip(b"\r"):
            pieces.append((np.frombuffer(tail + b"\n", dtype=np.uint8), 0, len(tail) + 1))
        return _parse_pieces(pieces, roles, delimiter, decimal, encoding)
    finally:
        del buffer, pieces  # no export of the map left when the caller closes it


def _chunk_bounds(data: mmap.mmap, start: int, end: int, threads: int | None) -> list[int]:
    """Byte offsets splitting ``[start, end)`` at line ends into one piece per thread."""
    if threads is None:
        threads = min(_engine.usable_cpus(), max(1, (end - start) // _MIN_BYTES_PER_THREAD))
    bounds = [start]
    for k in range(1, threads):
        cut = data.find(b"\n", start + (end - start) * k // threads)
        cut = end if cut < 0 else min(cut + 1, end)
        bounds.append(max(cut, bounds[-1]))
    bounds.append(end)
    return bounds


def _parse_pieces(pieces, roles: np.ndarray, delimiter: int, decimal: int,
                  encoding: str) -> ParsedRows | None:
    with ThreadPoolExecutor(max(1, len(pieces))) as pool:
        counts = list(pool.map(lambda piece: int(_count_lines(*piece)), pieces))
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        total = int(offsets[-1])
        has = {role: bool(np.any(roles == role)) for role in range(10)}
        frame = np.empty(total if has[FRAME] else 0, dtype=np.int64)
        time_s = np.empty(total if has[TIME] else 0)
        codes = np.empty(total, dtype=np.intp)
        xyz = np.empty((total, 3))
        any_sigma = has[SX] or has[SY] or has[SZ]
        sigma = np.empty((total, 3) if any_sigma else (0, 3))
        keys = [np.zeros((_MAX_KEYS, _MAX_KEY_BYTES), dtype=np.uint8) for _ in pieces]
        key_lengths = [np.zeros(_MAX_KEYS, dtype=np.int64) for _ in pieces]
        ranges = np.empty((len(pieces), 4, 3))  # per piece: xyz min, xyz max, sigma min, sigma max
        ranges[:, 0::2], ranges[:, 1::2] = np.inf, -np.inf

        def parse(k: int):
            buffer, a, b = pieces[k]
            return _parse_lines(buffer, a, b, delimiter, decimal, roles, _POW10, frame, time_s, codes, xyz,
                                sigma, offsets[k], keys[k], key_lengths[k], ranges[k])

        results = list(pool.map(parse, range(len(pieces))))
    _engine.mark_loaded("csv")
    if any(status != 0 for _, status, _ in results):
        return None
    names: list[str] = []
    index: dict[str, int] = {}
    row = 0
    for k, (stop, _, n_keys) in enumerate(results):
        local = []
        for j in range(n_keys):
            try:
                name = bytes(keys[k][j, :key_lengths[k][j]]).decode(encoding)
            except UnicodeDecodeError:
                return None
            if name not in index:
                index[name] = len(names)
                names.append(name)
            local.append(index[name])
        first, n_rows = int(offsets[k]), int(stop - offsets[k])
        remap = np.asarray(local, dtype=np.intp)
        if row != first or not np.array_equal(remap, np.arange(n_keys)):  # blank lines; another piece's IDs
            _move_rows(row, first, n_rows, remap, frame, time_s, codes, xyz, sigma)
        row += n_rows
    if row == 0 or _na_spelling(names):
        return None
    low, high = ranges[:, 0::2].min(axis=0), ranges[:, 1::2].max(axis=0)  # -> (2, 3) each: xyz, sigma
    for axis, role in enumerate((SX, SY, SZ)):
        if any_sigma and not has[role]:
            sigma[:row, axis] = np.nan
            low[1, axis] = high[1, axis] = np.nan

    def rows(column: np.ndarray) -> np.ndarray:
        return column if row == column.shape[0] else column[:row]  # a view only after blank lines

    return ParsedRows(frame=rows(frame) if has[FRAME] else None, time=rows(time_s) if has[TIME] else None,
                      id_codes=rows(codes), id_names=names, xyz=rows(xyz),
                      sigma=rows(sigma) if any_sigma else None, xyz_range=np.stack([low[0], high[0]]),
                      sigma_range=np.stack([low[1], high[1]]) if any_sigma else None)


def _move_rows(row: int, first: int, n_rows: int, remap: np.ndarray, *columns: np.ndarray) -> None:
    """Move a piece's rows from ``first`` down to ``row`` and map its ID codes to the global ones."""
    frame, time_s, codes, xyz, sigma = columns
    target, source = slice(row, row + n_rows), slice(first, first + n_rows)
    codes[target] = remap[codes[source]]
    for column in (frame, time_s, xyz, sigma):
        if column.shape[0] and row != first:
            column[target] = column[source]  # row < first: a forward copy never reads what it overwrote


def _na_spelling(names: list[str]) -> bool:
    """Whether an ID is one pandas reads as missing (``NA``, ``null``, ``nan`` ...)."""
    from pandas._libs.parsers import STR_NA_VALUES

    return any(name in STR_NA_VALUES for name in names)


@jit
def _count_lines(buffer, start, stop):  # pragma: no cover - compiled
    count = 0
    for i in range(start, stop):
        if buffer[i] == _NEWLINE:
            count += 1
    return count


@jit_inline
def _digit_run(buffer, i, mantissa):  # pragma: no cover - compiled
    """Append the decimal digits from ``buffer[i]`` on to ``mantissa``; return (end, mantissa, count)."""
    count = 0
    d = np.int64(buffer[i]) - 48
    while np.uint64(d) < 10:
        mantissa = mantissa * 10 + d
        count += 1
        i += 1
        d = np.int64(buffer[i]) - 48
    return i, mantissa, count


@jit
def _parse_lines(buffer, start, stop, delimiter, decimal, roles, pow10, frame, time_s, codes, xyz, sigma,
                 row0, keys, key_lengths, ranges):  # pragma: no cover - compiled
    r"""Parse the lines of ``buffer[start:stop]`` (each ends with ``\n``) into row ``row0`` on.

    Returns ``(next row, status, distinct IDs)``; status 0 when every line was clean,
    else the line is one the kernel does not read (the caller falls back to pandas).
    ``ranges`` (4, 3) gets the per-axis minima and maxima of xyz (rows 0, 1) and
    sigma (rows 2, 3).
    """
    n_fields = roles.shape[0]
    i = start
    row = row0
    n_keys = 0
    previous = -1
    runs = delimiter == _SPACE  # whitespace-delimited: runs of spaces and tabs, none at the ends
    tab_ends = runs or delimiter == _TAB
    while i < stop:
        c = buffer[i]
        if runs:
            while c == _SPACE or c == _TAB:  # noqa: SIM109 - compiled code
                i += 1
                c = buffer[i]
        if c == _NEWLINE:
            i += 1
            continue
        if c == _RETURN and buffer[i + 1] == _NEWLINE:
            i += 2
            continue
        for f in range(n_fields):
            role = roles[f]
            if role == ID or role == SKIP:  # noqa: SIM109 - compiled code
                begin = i
                c = buffer[i]
                while c != delimiter and c != _NEWLINE and c != _RETURN and not (tab_ends and c == _TAB):
                    if c == _QUOTE or c == _HASH or c < _SPACE or (c == _SPACE and i == begin):  # noqa: SIM109
                        return row, 1, n_keys  # quoting, a comment, a leading space, a control byte
                    i += 1
                    c = buffer[i]
                if role == ID:
                    length = i - begin
                    if length == 0 or length > _MAX_KEY_BYTES:
                        return row, 2, n_keys
                    code = previous + 1
                    if code >= n_keys:
                        code = 0
                    found = -1
                    for attempt in range(n_keys + 1):
                        if attempt > 0:
                            code = attempt - 1
                        if code < n_keys and key_lengths[code] == length:
                            same = True
                            for j in range(length):
                                if keys[code, j] != buffer[begin + j]:
                                    same = False
                                    break
                            if same:
                                found = code
                                break
                    if found < 0:
                        if n_keys == keys.shape[0]:
                            return row, 3, n_keys
                        found = n_keys
                        for j in range(length):
                            keys[found, j] = buffer[begin + j]
                        key_lengths[found] = length
                        n_keys += 1
                    codes[row] = found
                    previous = found
            else:
                negative = buffer[i] == _MINUS
                if negative:
                    i += 1
                i, mantissa, digits = _digit_run(buffer, i, np.int64(0))
                fraction = 0
                if buffer[i] == decimal:
                    if role == FRAME:
                        return row, 4, n_keys
                    i, mantissa, fraction = _digit_run(buffer, i + 1, mantissa)
                    if digits + fraction == 0:
                        return row, 4, n_keys
                if digits + fraction == 0 or digits + fraction > (_MAX_FRAME_DIGITS if role == FRAME
                                                                   else _MAX_DIGITS):
                    return row, 4, n_keys
                if role == FRAME:
                    frame[row] = -mantissa if negative else mantissa
                else:
                    value = np.float64(mantissa) / pow10[fraction]
                    if negative:
                        value = -value
                    if role == TIME:
                        time_s[row] = value
                    else:
                        axis = role - X if role <= Z else role - SX
                        base = 0 if role <= Z else 2
                        if role <= Z:
                            xyz[row, axis] = value
                        else:
                            sigma[row, axis] = value
                        if value < ranges[base, axis]:
                            ranges[base, axis] = value
                        if value > ranges[base + 1, axis]:
                            ranges[base + 1, axis] = value
            if f < n_fields - 1:
                if runs:
                    if buffer[i] != _SPACE and buffer[i] != _TAB:
                        return row, 5, n_keys
                    while buffer[i] == _SPACE or buffer[i] == _TAB:
                        i += 1
                else:
                    if buffer[i] != delimiter:
                        return row, 5, n_keys
                    i += 1
        if runs:
            while buffer[i] == _SPACE or buffer[i] == _TAB:
                i += 1
        if buffer[i] == _RETURN:
            i += 1
        if buffer[i] != _NEWLINE:
            return row, 6, n_keys
        i += 1
        row += 1
    return row, 0, n_keys
