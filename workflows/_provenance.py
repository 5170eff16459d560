"""Provenance of stored runs: the SHA-256 of every file read, one record builder.

:func:`run_provenance` is the one builder of a run's ``provenance`` attribute and
:func:`pose_provenance` of its ``pose_provenance``; :func:`core.file_sha256` the one hash of
the files they name (``metro ingest``, ``metro pose`` and the campaign runner alike).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from metro.core import InputFile, file_sha256, software_version, utc_timestamp
from metro.metrology import IngestError


def given_files(paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """List the given files and the files of the given directories."""
    files: list[Path] = []
    for item in paths:
        path = Path(item)
        if path.is_dir():
            files.extend(sorted(p for p in path.iterdir() if p.is_file()))
        elif path.is_file():
            files.append(path)
    return files


def source_files(paths: Sequence[str | os.PathLike[str]], table_sources: Sequence[str]) -> list[Path]:
    """Files actually read (the reader's list, else the given files / directory contents)."""
    found = [Path(s) for s in table_sources if Path(s).is_file()]
    return found or given_files(paths)


def _lower_priority() -> None:
    """Give the calling thread the lowest CPU priority (Linux: nice is per thread; else no-op).

    The hash then takes the cores the parse and the pose maths leave idle instead of
    slowing them down, and still gets a whole core where the caller waits for it.
    """
    with contextlib.suppress(AttributeError, OSError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)


def _signature(path: Path) -> tuple[int, int] | None:
    """Size and modification time (ns) of a file, None when it cannot be stat'ed."""
    try:
        info = os.stat(path)
    except OSError:
        return None
    return info.st_size, info.st_mtime_ns


def _digest(found: InputFile | None, path: Path) -> str:
    return found.sha256 if found is not None else file_sha256(path)


class BackgroundHashes:
    """SHA-256 of files computed in one worker thread while the caller parses them.

    hashlib releases the GIL on large updates, so hashing overlaps the parse instead
    of reading the input a second time after it.  :meth:`get` falls back to hashing in
    the calling thread for a file that was not submitted.

    A file given ``opened`` (:func:`metrology.open_export`) is hashed from the bytes
    the parser reads (no second open); a file of a directory is read by the hash on
    its own. Each file's size and
    modification time are taken when it is submitted (before the parse starts) and
    again when its hash is asked for (after the parse): a file that changed in that
    window (a logger still appending) is refused by name, never stored as a prefix
    with the SHA-256 of other bytes.
    """

    def __init__(self, files: Sequence[Path], opened: Sequence[InputFile] = ()) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="metro-sha256",
                                        initializer=_lower_priority)
        given = {Path(f.path): f for f in opened}  # already open: hashed from the bytes the parser reads
        self._before = {Path(f): _signature(Path(f)) for f in files}
        self._futures = {Path(f): self._pool.submit(_digest, given.get(Path(f)), Path(f)) for f in files}

    def get(self, path: Path) -> str:
        """Return the SHA-256 of ``path`` (waits for the worker, or hashes it here).

        Raises
        ------
        metrology.IngestError
            The file changed (size or modification time) since it was submitted.
        """
        path = Path(path)
        future = self._futures.get(path)
        digest = future.result() if future is not None else file_sha256(path)
        before, after = self._before.get(path), _signature(path)
        if path in self._before and before != after:
            sizes = (f"{before[0]} -> {after[0]} bytes" if before and after and before[0] != after[0]
                     else "modified")
            raise IngestError(f"{path}: the file changed while it was read ({sizes}); nothing stored: "
                              "read it again when the writer has finished")
        return digest

    def close(self) -> None:
        """Stop the worker (hashes not yet asked for are dropped)."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    def __enter__(self) -> BackgroundHashes:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def run_provenance(sources: Sequence[Mapping[str, Any]], format: str,
                   parameters: Mapping[str, Any]) -> dict[str, Any]:
    """Build the ``provenance`` attribute of a run: sources with SHA-256, reader, parameters, version, time.

    Parameters
    ----------
    sources : sequence of mapping
        ``{"path", "sha256"}`` per file read, ``"role"`` for the non-target files.
    format : str
        Reader used.
    parameters : mapping
        Everything the measurement was asked for.

    Returns
    -------
    dict
    """
    return {"sources": [dict(s) for s in sources], "format": format, "parameters": dict(parameters),
            "software_version": software_version(), "created_utc": utc_timestamp()}


def pose_provenance(series_parameters: Mapping[str, Any], align: str | float,
                    seed: int | None) -> dict[str, Any]:
    """Build the ``pose_provenance`` attribute of a run: the pose maths' parameters, version, time."""
    return {"parameters": {**series_parameters, "align": str(align), "seed": seed},
            "software_version": software_version(), "created_utc": utc_timestamp()}
