"""Input files read once per command: one open, the bytes kept, the SHA-256 taken from those bytes.

Every reader of metro's inputs (exports, trajectory CSVs, robot, layout and error
TOML) goes through :func:`read_input` (whole file in memory) or :func:`open_input`
(a large export: one open, one read-only memory map, closed by the caller). Sniffing,
encoding checks, hashing and parsing then all look at the same bytes, so the hash
stored as provenance is that of the bytes parsed, and each file is opened once.

Small inputs read with :func:`read_input` are kept in a short, bounded cache keyed by
the file's path, device, inode, size and modification time (ns): the layout TOML
read to validate it, to parse it and to store its text is read from disk once; a
file changed on disk is read again. A long-lived process holds at most
:data:`CACHE_BYTES` of it.

A memory-mapped export must not be cut short by another program while it is read
(the process would get SIGBUS): exports are finished files; a file that changed while
it was read is refused by the caller (its signature is compared after the parse).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import mmap
import os
import threading
from collections import OrderedDict
from pathlib import Path
from typing import BinaryIO

#: files at most this large are kept by :func:`read_input`'s cache
CACHE_FILE_BYTES = 64 << 20
#: the cache's whole size
CACHE_BYTES = 128 << 20
#: :func:`open_input` maps files at least this large (smaller ones are read into memory)
MAP_BYTES = 1 << 20


class InputFile:
    """One input file's bytes, read with one open: the value object every loader shares.

    Attributes
    ----------
    path : Path
        The path as given.
    data : bytes or mmap.mmap
        The whole content (a read-only memory map for a large export opened with
        :func:`open_input`; valid until :meth:`close`).
    size : int
        Bytes.
    signature : tuple
        ``(device, inode, size, mtime_ns)`` when it was opened.
    """

    __slots__ = ("__weakref__", "_digest", "_lock", "_map", "data", "path", "signature", "size")

    def __init__(self, path: Path, data: bytes | mmap.mmap, signature: tuple[int, int, int, int],
                 owned_map: mmap.mmap | None = None) -> None:
        self.path = path
        self.data = data
        self.size = len(data)
        self.signature = signature
        self._map = owned_map
        self._digest: str | None = None
        self._lock = threading.Lock()

    @property
    def sha256(self) -> str:
        """Hex SHA-256 of :attr:`data` (computed once; hashlib releases the GIL while it runs)."""
        with self._lock:
            if self._digest is None:
                self._digest = hashlib.sha256(self.data).hexdigest()
            return self._digest

    def text(self, encoding: str = "utf-8") -> str:
        """Return the content decoded (``UnicodeDecodeError`` when it is not ``encoding`` text)."""
        return bytes(self.data).decode(encoding) if isinstance(self.data, mmap.mmap) else self.data.decode(
            encoding)

    def stream(self, offset: int = 0, end: int | None = None) -> BinaryIO:
        """Return a binary file object over ``data[offset:end]`` (for parsers that read a file object).

        The bytes are not copied up front: :class:`BufferReader` hands out slices as
        the parser asks for them.
        """
        return BufferReader(self.data, offset, self.size if end is None else end)

    def lines(self, encoding: str = "utf-8", errors: str = "replace") -> io.TextIOWrapper:
        """Return the content as a text file (universal newlines), for line-by-line error diagnosis."""
        return io.TextIOWrapper(io.BufferedReader(self.stream()), encoding=encoding, errors=errors)

    def named(self, path: Path) -> InputFile:
        """Return the same bytes under another spelling of their path (messages name the path as given)."""
        other = InputFile(path, self.data, self.signature)
        other._digest = self._digest
        return other

    def close(self) -> None:
        """Release the memory map (a no-op for bytes read into memory).

        A hash still running in another thread is waited for first (it reads the map).
        """
        with self._lock:  # (held by a running :attr:`sha256`)
            if self._map is not None:
                with contextlib.suppress(BufferError):  # a view still exported (an error unwinding):
                    self._map.close()  # the map is freed with its last view
                self._map = None

    def __enter__(self) -> InputFile:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"InputFile({str(self.path)!r}, {self.size} bytes)"


class BufferReader(io.RawIOBase):
    """A read-only binary file object over a slice of a buffer (bytes or a memory map).

    Parameters
    ----------
    data : bytes or mmap.mmap
    start, end : int
        The slice it reads.
    """

    def __init__(self, data: bytes | mmap.mmap, start: int, end: int) -> None:
        super().__init__()
        self._data = data
        self._start = start
        self._end = end
        self._position = start

    def read(self, n: int | None = -1) -> bytes:
        """Up to ``n`` bytes (all that is left with ``n`` None or negative)."""
        stop = self._end if n is None or n < 0 else min(self._end, self._position + n)
        chunk = self._data[self._position:stop]
        self._position = stop
        return bytes(chunk)

    def readinto(self, buffer) -> int:  # noqa: ANN001 - any writable buffer
        """Copy the next bytes into ``buffer``; return how many."""
        view = memoryview(buffer).cast("B")
        stop = min(self._end, self._position + len(view))
        n = stop - self._position
        view[:n] = self._data[self._position:stop]
        self._position = stop
        return n

    def readline(self, limit: int | None = -1) -> bytes:
        """One line, with its line end."""
        newline = self._data.find(b"\n", self._position, self._end)
        stop = self._end if newline < 0 else newline + 1
        if limit is not None and limit >= 0:
            stop = min(stop, self._position + limit)
        return self.read(stop - self._position)

    def seek(self, offset: int, whence: int = 0) -> int:
        """Move within the slice (``whence`` 0, 1 or 2, as for files)."""
        base = {0: self._start, 1: self._position, 2: self._end}[whence]
        self._position = min(max(self._start, base + offset), self._end)
        return self._position - self._start

    def tell(self) -> int:
        """Position from the slice's start."""
        return self._position - self._start

    def readable(self) -> bool:
        """Return True: the buffer is readable."""
        return True

    def seekable(self) -> bool:
        """Return True: the buffer is seekable."""
        return True


def _signature(info: os.stat_result) -> tuple[int, int, int, int]:
    return info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns


_cache: OrderedDict[str, InputFile] = OrderedDict()
_cache_lock = threading.Lock()
_reading: dict[str, threading.Event] = {}


def read_input(path: str | os.PathLike[str]) -> InputFile:
    """Return a file's bytes, read with one open (or from the cache when the file is unchanged).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    InputFile
        With ``data`` as bytes.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError
        As :func:`open` raises them (the callers name the file kind).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> _ = f.write_bytes(b"abc")
    >>> read_input(f).sha256[:16], read_input(f).text()
    ('ba7816bf8f01cfea', 'abc')
    """
    path = Path(path)
    key = os.path.abspath(path)
    while True:
        try:
            signature = _signature(os.stat(path))
        except OSError:
            signature = None
        with _cache_lock:
            cached = _cache.get(key)
            if cached is not None and cached.signature == signature:
                _cache.move_to_end(key)
                return cached if cached.path == path else cached.named(path)
            reading = _reading.get(key)
            if reading is None:  # this thread reads it; another that asks meanwhile waits for it
                reading = _reading[key] = threading.Event()
                break
        reading.wait()
    try:
        with open(path, "rb") as handle:
            found = InputFile(path, handle.read(), _signature(os.fstat(handle.fileno())))
        if found.size <= CACHE_FILE_BYTES:
            with _cache_lock:
                _cache[key] = found
                _cache.move_to_end(key)
                while sum(item.size for item in _cache.values()) > CACHE_BYTES:
                    _cache.popitem(last=False)
        return found
    finally:
        with _cache_lock:
            _reading.pop(key).set()


def open_input(path: str | os.PathLike[str]) -> InputFile:
    """Open a (possibly large) export once: a read-only memory map, or its bytes when small.

    The caller closes it (``with open_input(path) as source: ...``). A file small
    enough for the cache comes from :func:`read_input`.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    InputFile

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError
    """
    path = Path(path)
    try:
        size = os.stat(path).st_size
    except OSError:
        size = 0
    if size < MAP_BYTES:
        return read_input(path)
    with open(path, "rb", buffering=0) as handle:
        info = os.fstat(handle.fileno())
        if info.st_size == 0:
            return InputFile(path, b"", _signature(info))
        data = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    if hasattr(mmap, "MADV_SEQUENTIAL"):
        data.madvise(mmap.MADV_SEQUENTIAL)
    return InputFile(path, data, _signature(info), owned_map=data)


def cached_sha256(path: str | os.PathLike[str]) -> str | None:
    """Return the SHA-256 of a file read by :func:`read_input` and unchanged since, else None."""
    try:
        info = os.stat(path)
    except OSError:
        return None
    with _cache_lock:
        cached = _cache.get(os.path.abspath(path))
    if cached is None or cached.signature != _signature(info):
        return None
    return cached.sha256
