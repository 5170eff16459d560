"""SHA-256 of files (provenance of inputs, models and campaign steps)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from ._inputs import CACHE_FILE_BYTES, cached_sha256, read_input

_BLOCK_BYTES = 8 << 20


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Return the hex SHA-256 of a file's content, or of a folder's files.

    A file already read by this process (:func:`core.read_input`) and unchanged is not
    read again; a small one is read through it (its bytes kept for the parser). A large
    file is read in 8 MiB blocks: each read and each ``update`` releases the GIL,
    so a hash running in a worker thread overlaps a parse instead of competing with
    it (25 GIL round trips per 200 MB).  Not a memory map: a file cut short while it
    is hashed (a recorder rewriting an export) would kill the process with SIGBUS
    instead of giving a hash that provenance then refuses as changed.  A folder
    hashes, in sorted order, each file's relative path and content hash.

    Parameters
    ----------
    path : path-like
        A file or a folder.

    Returns
    -------
    str
        64 hex digits.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> _ = f.write_bytes(b"abc")
    >>> file_sha256(f)[:16]
    'ba7816bf8f01cfea'
    """
    path = Path(path)
    known = cached_sha256(path)  # read by this command already (core._inputs): not read again
    if known is not None:
        return known
    if path.is_dir():
        digest = hashlib.sha256()
        for child in sorted(p for p in path.rglob("*") if p.is_file()):
            digest.update(str(child.relative_to(path)).encode())
            digest.update(bytes.fromhex(file_sha256(child)))
        return digest.hexdigest()
    if path.stat().st_size <= CACHE_FILE_BYTES:  # a small file: its bytes are kept for the reader
        return read_input(path).sha256
    digest = hashlib.sha256()
    block = bytearray(_BLOCK_BYTES)
    view = memoryview(block)
    with open(path, "rb", buffering=0) as handle:
        while n := handle.readinto(block):
            digest.update(view[:n])
    return digest.hexdigest()
