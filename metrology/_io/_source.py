"""The readers' file access: each export opened once per read, its bytes shared by every step.

:func:`opened` opens an export once (:func:`core.open_input`: a read-only memory map
of a large file) and makes it the source of every helper that asks for that path
while the block runs (:func:`source`): format detection, the head sniffing, the
encoding scan, the last-line check, the parse and the hash all read the same bytes.
Nested ``opened`` calls for the same path reuse it, so a workflow that opens the
export (to hash it beside the parse) and a reader that opens it again share one open.

:func:`read_csv_at` is the one bulk parse of the text readers: ``pandas.read_csv``
over the bytes from a line on, split at line ends into chunks parsed in threads when
the file is large (pandas' C parser releases the GIL; a bare ``read_csv`` of a path
does the same internally, but only for a path it opens itself).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import weakref
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from metro.core import InputFile, open_input, read_input

from .._exceptions import IngestError

_OPEN: contextvars.ContextVar[dict[str, InputFile] | None] = contextvars.ContextVar("metro_open_inputs",
                                                                                     default=None)


def _key(path: str | os.PathLike[str]) -> str:
    return os.path.abspath(os.fspath(path))


def _read(reader: Callable[[Path], InputFile], path: Path) -> InputFile:
    """``reader(path)`` with the file-system errors said as one line naming the file."""
    try:
        return reader(path)
    except FileNotFoundError:
        raise IngestError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise IngestError(f"{path}: is a directory (use the points-per-epoch format for a directory of epoch "
                          "files)") from None
    except PermissionError:
        raise IngestError(f"{path}: permission denied") from None


@contextlib.contextmanager
def opened(path: str | os.PathLike[str] | InputFile) -> Iterator[InputFile]:
    """Open an export for the block (or reuse the one already open for its path).

    Parameters
    ----------
    path : path-like or core.InputFile

    Yields
    ------
    core.InputFile
        Closed when the block that opened it ends.
    """
    if isinstance(path, InputFile):
        key, given = _key(path.path), path
    else:
        key, given = _key(path), None
    table = _OPEN.get() or {}
    if key in table:
        yield table[key]
        return
    found = given if given is not None else _read(open_input, Path(path))  # type: ignore[arg-type]
    token = _OPEN.set({**table, key: found})
    try:
        yield found
    finally:
        _OPEN.reset(token)
        if given is None:
            found.close()


def source(path: str | os.PathLike[str]) -> InputFile:
    """Return the bytes of ``path``: the export :func:`opened` holds, else the file read now (one open).

    Raises
    ------
    IngestError
        The file does not exist, is a directory or cannot be read (permission).
    """
    table = _OPEN.get()
    found = table.get(_key(path)) if table else None
    if found is not None:
        return found
    return _read(read_input, Path(path))


def line_offset(data, n_lines: int) -> int | None:  # noqa: ANN001 - bytes or mmap
    r"""Byte offset after the first ``n_lines`` lines ended by ``\n``; None when a lone ``\r`` ends one.

    (A parser counting ``\r`` as a line end would then skip other bytes: the caller
    lets it skip the lines itself.)
    """
    position = 0
    for _ in range(n_lines):
        newline = data.find(b"\n", position)
        if newline < 0:
            return None
        position = newline + 1
    head = bytes(data[:position])
    if b"\r" in head.replace(b"\r\n", b""):
        return None
    return position


def count_byte(data, byte: int) -> int:  # noqa: ANN001 - bytes or mmap
    """How often ``byte`` occurs in ``data`` (in blocks: no temporary the size of the file)."""
    if isinstance(data, bytes):
        return data.count(bytes([byte]))
    view = np.frombuffer(data, dtype=np.uint8)
    try:
        return sum(int(np.count_nonzero(view[i:i + _BLOCK] == byte)) for i in range(0, view.shape[0], _BLOCK))
    finally:
        del view


_BLOCK = 1 << 24


@dataclass(frozen=True)
class ByteFacts:
    """What every byte of an export says, found in one pass (:func:`byte_facts`).

    Attributes
    ----------
    ascii : bool
        Every byte is below 0x80.
    nul : bool
        A NUL byte occurs.
    last_hash, last_slashes, last_space : int
        Offset of the last ``#``, ``//`` and space (-1: none): one occurs at or after an
        offset exactly when its last one does.
    """

    ascii: bool
    nul: bool
    last_hash: int
    last_slashes: int
    last_space: int


#: blocks of this size stay in the CPU cache while each byte search runs over them
_FACT_BLOCK = 1 << 20
_facts: weakref.WeakKeyDictionary[InputFile, ByteFacts] = weakref.WeakKeyDictionary()


def byte_facts(found: InputFile) -> ByteFacts:
    """Scan the export's bytes once (in cache-sized blocks) for the facts the readers decide by.

    The encoding check, the NUL and comment checks and the space check of the point
    lists each needed a pass over the whole file; one pass of memory traffic serves them all.
    Computed once per open file.
    """
    known = _facts.get(found)
    if known is not None:
        return known
    data, size = found.data, found.size
    ascii, nul = True, False
    last = {b"#": -1, b"//": -1, b" ": -1}
    for begin in range(0, size, _FACT_BLOCK):
        block = data[begin:begin + _FACT_BLOCK + 1]  # one byte of overlap: a "//" across two blocks
        ascii = ascii and block.isascii()
        nul = nul or block.find(b"\x00") >= 0
        for needle in last:
            # (a one-byte search runs at memchr speed, a two-byte one some 60x slower: "/" first)
            at = block.rfind(needle) if needle != b"//" or block.rfind(b"/") >= 0 else -1
            if at >= 0:
                last[needle] = begin + at  # (blocks in order: the last block holding one wins)
    known = ByteFacts(ascii, nul, last[b"#"], last[b"//"], last[b" "])
    _facts[found] = known
    return known
#: a text block at least this large is parsed in chunks, in threads
PARALLEL_BYTES = 8 << 20
_CHUNK_BYTES = 8 << 20


def _workers() -> int:
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, 6))


def read_csv_at(found: InputFile, skiprows: int, *, rows_of: Sequence[Sequence[int]] = (),
                **options) -> pd.DataFrame:
    """``pandas.read_csv`` of the bytes after the first ``skiprows`` lines (no header row).

    A block of at least :data:`PARALLEL_BYTES` is cut at line ends into chunks that
    threads parse at once (the C parser releases the GIL); the chunks are joined in
    order (categorical columns by their union), which gives the frame a single parse
    gives. A chunk that fails sends the whole block through one parse, whose error the
    caller diagnoses.

    Parameters
    ----------
    found : core.InputFile
    skiprows : int
        Lines before the block.
    rows_of : sequence of sequence of int
        Groups of float64 columns (positions in ``names``) that a chunked parse joins
        into one C-ordered (rows, k) buffer each, the frame's columns being views of it:
        the canonical table's (rows, 3) coordinate and sigma buffers
        (:func:`_table.interleave` takes them as they are), without a second copy.
    **options
        ``pandas.read_csv`` keywords; ``names`` is required, ``header`` is None.

    Returns
    -------
    pandas.DataFrame
    """
    start = line_offset(found.data, skiprows)
    workers = _workers()
    small = start is None or found.size - start < PARALLEL_BYTES
    if small or workers < 2 or options.get("nrows") is not None or options.get("skiprows"):
        return pd.read_csv(found.stream(), header=None, skiprows=skiprows, **options)
    bounds = [start]
    n_chunks = max(workers, min(4 * workers, (found.size - start) // _CHUNK_BYTES))
    for k in range(1, n_chunks):
        cut = found.data.find(b"\n", start + (found.size - start) * k // n_chunks)
        if cut < 0:
            break
        if cut + 1 > bounds[-1]:
            bounds.append(cut + 1)
    bounds.append(found.size)
    spans = list(zip(bounds[:-1], bounds[1:], strict=True))

    def parse(span: tuple[int, int]) -> pd.DataFrame:
        return pd.read_csv(found.stream(*span), header=None, **options)

    names = options["names"]
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="metro-parse") as pool:
        try:
            parts = list(pool.map(parse, spans))
        except (ValueError, pd.errors.ParserError, UnicodeDecodeError, OverflowError):
            return pd.read_csv(found.stream(), header=None, skiprows=skiprows, **options)
        return _join(parts, [[names[k] for k in group] for group in rows_of], pool, workers)


def _join(parts: list[pd.DataFrame], rows_of: Sequence[Sequence[Any]] = (),
          pool: ThreadPoolExecutor | None = None, workers: int = 1) -> pd.DataFrame:
    """Concatenate chunk frames in order; categorical columns get the union of their categories.

    Numeric columns of one dtype in every chunk are copied into their joined array by
    slice assignments (NumPy releases the GIL for them: spread over ``workers`` threads
    of ``pool``);
    the columns of each group in ``rows_of`` (names) go into one (rows, k) buffer when
    they are all float64. Others column by column with numpy (``pandas.concat`` of
    Series costs about ten times more).
    """
    first = parts[0]
    ends = np.cumsum([len(part) for part in parts])
    begins = ends - [len(part) for part in parts]
    total = int(ends[-1]) if len(parts) else 0
    into: dict[Any, np.ndarray] = {}  # column name -> its view of a group's (rows, k) buffer
    for group in rows_of:
        if all(part[name].dtype == np.float64 for part in parts for name in group):
            rows = np.empty((total, len(group)))
            into.update({name: rows[:, k] for k, name in enumerate(group)})
    columns: dict[Any, Any] = {}
    copies: list[tuple[np.ndarray, np.ndarray]] = []  # (destination slice, chunk column)
    for name in first.columns:
        dtype = first[name].dtype
        if isinstance(dtype, pd.CategoricalDtype):
            pieces = [part[name] for part in parts]
            columns[name] = pd.api.types.union_categoricals(pieces, sort_categories=True)
        elif dtype.kind in "biuf" and all(part[name].dtype == dtype for part in parts):
            joined = into[name] if name in into else np.empty(total, dtype)
            copies += [(joined[begin:end], part[name].to_numpy())
                       for part, begin, end in zip(parts, begins, ends, strict=True)]
            columns[name] = joined
        elif dtype.kind in "biuf":  # chunks of different numeric dtypes: numpy's promotion
            columns[name] = np.concatenate([part[name].to_numpy() for part in parts])
        else:  # text columns keep their pandas dtype
            columns[name] = pd.concat([part[name] for part in parts], ignore_index=True)
    batches = [copies[k::workers] for k in range(workers)]
    for done in (pool.map(_copy, batches) if pool is not None else map(_copy, batches)):
        del done
    return pd.DataFrame(columns, columns=first.columns, copy=False)


def _copy(pairs: list[tuple[np.ndarray, np.ndarray]]) -> None:
    for destination, piece in pairs:
        destination[...] = piece
