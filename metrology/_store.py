"""The index layout of a campaign (schema_version 2): a small index file and one HDF5 file per part.

::

    campaign.h5        the index: root attributes, /metadata, /runs/<run> (the run's attributes)
                       holding HDF5 external links to its parts, links to the groups of later
                       steps (/calibration/..., /models/...), and /index (file, SHA-256, size)
    campaign.h5.d/     runs/<run>/<part>.<token>.h5, groups/<token>.h5: each holds one object
                       at the path it has in the campaign (``/runs/r1/targets``)

A write stages its part files outside any lock (temporary name, fsync, SHA-256), then,
under the campaign's write lock, renames them to their final names, writes a new index
(temporary file, fsync, rename) and removes the files the new index no longer names.
So a write costs what it writes plus the index, and needs no free disk beyond that.
A killed writer leaves either the old or the new index, never a mix: a staged file not
yet named by an index is a leftover, removed by the next write of its folder (a temporary
only when its process is gone). Design and measurements: docs/hdf5-layout.md.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import socket
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import numpy as np

from metro.core import (
    OutputError,
    file_sha256,
    interrupts_deferred,
    is_disk_full,
    software_version,
    utc_timestamp,
)

from ._hdf5 import _decode_attr, _put

if TYPE_CHECKING:
    import h5py

PART_SCHEMA = "metro-campaign-part"
INDEX_GROUP = "index"  # the file table of the index (not part of the campaign's content)
STORE_SUFFIX = ".d"


def store_folder(index: Path) -> Path:
    """Return the folder of the run files of an index (``campaign.h5`` -> ``campaign.h5.d``)."""
    return index.with_name(index.name + STORE_SUFFIX)


@dataclass(frozen=True)
class FileRecord:
    """What the index records of a part file: its content hash and size."""

    sha256: str
    size_bytes: int


@dataclass
class IndexModel:
    """The content of an index, in memory (small: attributes and link targets, no series).

    Attributes
    ----------
    version : int
        1: a single-file campaign (no links, no file table), 2: an index.
    root, metadata : dict
        Root and ``/metadata`` attributes, as stored (encoded).
    runs : dict of str to dict
        Run name -> the run group's attributes, as stored.
    parts : dict of str to list of str
        Run name -> parts present (keys of the run group).
    groups : dict of str to dict
        Attributes of the other groups of the index (path -> attributes), where any.
    links : dict of str to str
        Campaign path (``/runs/r1/targets``) -> file holding it, relative to the index's folder.
    files : dict of str to FileRecord
        The file table: every file a link names.
    top : list of str
        Top-level groups besides ``metadata``, ``runs`` and the file table.
    """

    version: int
    root: dict[str, Any]
    metadata: dict[str, Any]
    runs: dict[str, dict[str, Any]]
    parts: dict[str, list[str]]
    groups: dict[str, dict[str, Any]] = field(default_factory=dict)
    links: dict[str, str] = field(default_factory=dict)
    files: dict[str, FileRecord] = field(default_factory=dict)
    top: list[str] = field(default_factory=list)

    def copy(self) -> IndexModel:
        """Return a copy a commit may change (attribute values are immutable: one level deep)."""
        return IndexModel(self.version, dict(self.root), dict(self.metadata),
                          {name: dict(attrs) for name, attrs in self.runs.items()},
                          {name: list(parts) for name, parts in self.parts.items()},
                          {path: dict(attrs) for path, attrs in self.groups.items()}, dict(self.links),
                          dict(self.files), list(self.top))

    def drop(self, path: str) -> None:
        """Forget the object at ``path`` and everything below it."""
        path = "/" + path.strip("/")
        for key in [k for k in self.links if k == path or k.startswith(path + "/")]:
            del self.links[key]
        for key in [k for k in self.groups if k == path or k.startswith(path + "/")]:
            del self.groups[key]
        parts = path.split("/")
        if len(parts) == 3 and parts[1] == "runs":
            self.runs.pop(parts[2], None)
        self.refresh()

    def link_above(self, path: str) -> str | None:
        """Return the link whose object holds ``path`` strictly inside it, if any."""
        return next((k for k in self.links if path.startswith(k + "/")), None)

    def refresh(self) -> None:
        """Recompute the parts, top-level groups and file table from the links."""
        parts: dict[str, set[str]] = {name: set() for name in self.runs}
        top: set[str] = set()
        for key in [*self.links, *self.groups]:
            segments = key.strip("/").split("/")
            if segments[0] == "runs" and len(segments) >= 3:
                parts.setdefault(segments[1], set()).add(segments[2])
            elif segments[0] not in ("runs", "metadata", INDEX_GROUP):
                top.add(segments[0])
        self.parts = {name: sorted(p) for name, p in parts.items()}
        self.top = sorted(top)
        named = set(self.links.values())
        self.files = {f: r for f, r in self.files.items() if f in named}


def read_model(handle: h5py.File, version: int) -> IndexModel:
    """Read the index (or a single-file campaign's listing) from an open file; no series read."""
    import h5py

    root = dict(handle.attrs)
    metadata = dict(handle["metadata"].attrs) if "metadata" in handle else {}
    runs_group = handle.get("runs")
    runs = {name: dict(group.attrs) for name, group in runs_group.items()} if runs_group is not None else {}
    if version == 1:
        parts = {name: list(runs_group[name].keys()) for name in runs} if runs_group is not None else {}
        top = sorted(k for k in handle if k not in ("metadata", "runs"))
        return IndexModel(1, root, metadata, runs, parts, top=top)
    model = IndexModel(version, root, metadata, runs, {})
    table = handle.get(INDEX_GROUP)
    if table is not None:
        files = [f.decode("utf-8") for f in table["file"][...]]
        hashes = [h.decode("ascii") for h in table["sha256"][...]]
        sizes = table["size_bytes"][...]
        model.files = {f: FileRecord(h, int(s)) for f, h, s in zip(files, hashes, sizes, strict=True)}
        # each file holds one object: the links, read from the table in one go (no walk over
        # every run's links, which costs a few ms per run in h5py)
        objects = [o.decode("utf-8") for o in table["object"][...]]
        model.links = dict(zip(objects, files, strict=True))

    def walk(group: h5py.Group, path: str) -> None:  # the groups of later steps (few): their attributes
        for key in group:
            child = f"{path}/{key}"
            if isinstance(group.get(key, getlink=True), h5py.ExternalLink):
                continue
            sub = group[key]
            if isinstance(sub, h5py.Group):
                if sub.attrs:
                    model.groups[child] = dict(sub.attrs)
                walk(sub, child)

    for key in handle:
        if key not in ("metadata", "runs", INDEX_GROUP):
            if isinstance(handle.get(key, getlink=True), h5py.ExternalLink):
                continue
            top = handle[key]
            if isinstance(top, h5py.Group):
                if top.attrs:
                    model.groups[f"/{key}"] = dict(top.attrs)
                walk(top, f"/{key}")
    model.refresh()
    return model


def write_index(path: Path, model: IndexModel) -> None:
    """Write ``model`` as the index at ``path`` (temporary file, fsync, rename)."""
    import h5py

    from metro.core import atomic_path

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as handle:
        for key, value in model.root.items():
            handle.attrs[key] = value
        meta = handle.create_group("metadata")
        for key, value in model.metadata.items():
            meta.attrs[key] = value
        made: dict[str, h5py.Group] = {"": handle, "/metadata": meta}

        def group_at(group_path: str) -> h5py.Group:  # created once, then looked up here (not in h5py)
            if group_path not in made:
                parent, _, leaf = group_path.rpartition("/")
                made[group_path] = group_at(parent).create_group(leaf)
            return made[group_path]

        for name in sorted(model.runs):
            group = group_at(f"/runs/{name}")
            for key, value in model.runs[name].items():
                group.attrs[key] = value
        group_at("/runs")
        for group_path in sorted(model.groups):
            group = group_at(group_path)
            for key, value in model.groups[group_path].items():
                group.attrs[key] = value
        for link_path in sorted(model.links):
            parent, _, leaf = link_path.rpartition("/")
            group_at(parent)[leaf] = h5py.ExternalLink(model.links[link_path], link_path)
        table = handle.create_group(INDEX_GROUP)
        names = sorted(model.files)
        held = {file: path for path, file in model.links.items()}
        _put(table, "file", _utf8(names), "1", "none")
        _put(table, "object", _utf8([held[n] for n in names]), "1", "none")
        _put(table, "sha256", np.array([model.files[n].sha256 for n in names], dtype="S64"), "1", "none")
        sizes = np.array([model.files[n].size_bytes for n in names], dtype=np.int64)
        _put(table, "size_bytes", sizes, "byte", "none")


def _utf8(texts: list[str]) -> np.ndarray:
    encoded = [t.encode("utf-8") for t in texts]
    return np.array(encoded, dtype=f"S{max((len(e) for e in encoded), default=1)}")


def new_index_model(metadata: dict[str, Any]) -> IndexModel:
    """Return the model of an empty index with the root attributes of a new campaign."""
    from ._campaign import SCHEMA

    root = {"schema": SCHEMA, "schema_version": 2, "creator": f"metro {software_version()}",
            "created_utc": utc_timestamp()}
    return IndexModel(2, root, dict(metadata), {}, {})


# --------------------------------------------------------------------------- staging
_HOST = socket.gethostname()


def _temporary(final: Path) -> Path:
    return final.with_name(f".{final.name}.{_HOST}.{os.getpid()}.tmp")


def _is_stale_temporary(name: str) -> bool:
    """Tell a temporary of this host whose process is gone (others are left alone: they may be writing)."""
    if not (name.startswith(".") and name.endswith(".tmp")):
        return False
    parts = name[:-4].rsplit(".", 2)
    if len(parts) != 3 or parts[1] != _HOST or not parts[2].isdigit():
        return False
    try:
        os.kill(int(parts[2]), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def fsync_path(path: Path, directory: bool = False) -> None:
    """Flush a file's (or a folder's entries') data to the disk."""
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass
class StagedFile:
    """A part file written under its temporary name, waiting for the index to name it."""

    temporary: Path
    final: Path
    relative: str          # the name the index records (relative to the index's folder)
    campaign_path: str     # the object it holds
    record: FileRecord | None = None  # its SHA-256 and size, once :meth:`Staging.finish` has them


class Staging:
    """Part files of one write, staged outside the lock and committed (or discarded) together.

    Each file is written by the caller's thread; its fsync and its SHA-256 (a read back
    from the page cache) then run on two worker threads, at the same time as each other
    and as the writing of the next file (both release the GIL). :meth:`finish` waits for
    them; :meth:`publish` and :meth:`discard` do so first.

    Parameters
    ----------
    index : Path
        The campaign's index file.
    """

    def __init__(self, index: Path, shown: str | Path | None = None) -> None:
        self.index = index
        self.shown = index if shown is None else shown  # the campaign as the user named it
        self.folder = store_folder(index)
        self.files: list[StagedFile] = []
        self._pending: list[tuple[StagedFile, Future[None], Future[FileRecord]]] = []
        self._pool: ThreadPoolExecutor | None = None

    def add(self, campaign_path: str, fill: Callable[[h5py.Group], None]) -> StagedFile:
        """Write one part file holding the group ``campaign_path``, filled by ``fill``.

        Parameters
        ----------
        campaign_path : str
            The object's path in the campaign (``/runs/r1/targets``, ``/calibration/c1``).
        fill : callable
            Receives the new (empty) group and writes its datasets and attributes.

        Returns
        -------
        StagedFile
            Its ``record`` is set by :meth:`finish`.
        """
        import h5py

        segments = campaign_path.strip("/").split("/")
        token = secrets.token_hex(6)
        if segments[0] == "runs" and len(segments) >= 3:
            leaf = ".".join(quote(s, safe="") for s in segments[2:])
            relative = f"runs/{quote(segments[1], safe='')[:120]}/{leaf[:80]}.{token}.h5"
        else:
            relative = f"groups/{quote(segments[0], safe='')[:40]}.{token}.h5"
        final = self.folder / relative
        final.parent.mkdir(parents=True, exist_ok=True)
        temporary = _temporary(final)
        try:
            with h5py.File(temporary, "w") as handle:
                handle.attrs["schema"] = PART_SCHEMA
                handle.attrs["schema_version"] = 2
                handle.attrs["object"] = campaign_path
                handle.attrs["creator"] = f"metro {software_version()}"
                handle.attrs["written_by"] = f"{_HOST}:{os.getpid()}"  # host and process of the writer
                fill(handle.require_group(campaign_path))
        except BaseException as exc:
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()
            self._raise_disk_full(exc)
            raise
        staged = StagedFile(temporary, final, f"{self.folder.name}/{relative}", campaign_path)
        with interrupts_deferred():  # named in the staging (and its threads known) before a Ctrl-C unwinds
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="metro-stage")
            self._pending.append((staged, self._pool.submit(fsync_path, temporary),
                                  self._pool.submit(_file_record, temporary)))
            self.files.append(staged)
        return staged

    def finish(self) -> None:
        """Wait until every staged file is on the disk and hashed (its ``record`` set).

        Raises
        ------
        core.OutputError
            The disk is full (the campaign is unchanged: the caller discards the files).
        """
        pending, self._pending = self._pending, []
        failure: BaseException | None = None
        try:
            for staged, synced, hashed in pending:
                try:
                    synced.result()
                    staged.record = hashed.result()
                except Exception as exc:  # (all waited for first: nothing runs on after the error)
                    failure = failure or exc
        finally:
            if not self._pending and self._pool is not None:
                self._pool.shutdown()
                self._pool = None
        if failure is not None:
            self._raise_disk_full(failure)
            raise failure

    def _raise_disk_full(self, exc: BaseException) -> None:
        if is_disk_full(exc):
            raise OutputError(f"No space left on device; {self.shown} unchanged") from None

    def publish(self) -> None:
        """Rename every staged file to its final name (under the lock, just before the index)."""
        self.finish()
        for staged in self.files:
            os.replace(staged.temporary, staged.final)
        for folder in {s.final.parent for s in self.files}:
            fsync_path(folder, directory=True)

    def discard(self) -> None:
        """Remove every staged file, under either name (a failed or refused write)."""
        with contextlib.suppress(Exception):
            self.finish()
        for staged in self.files:
            for path in (staged.temporary, staged.final):
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
        self.files.clear()

    def folders(self) -> set[Path]:
        """Return the folders this write touched."""
        return {s.final.parent for s in self.files}


def _file_record(path: Path) -> FileRecord:
    return FileRecord(file_sha256(path), path.stat().st_size)


def remove_unnamed(index: Path, model: IndexModel, folders: set[Path] | None = None) -> list[Path]:
    """Remove the part files no index names (leftovers of killed writers), in ``folders`` or all.

    Runs under the write lock, after the new index is in place. Temporaries are removed
    only when their process (on this host) is gone.
    """
    folder = store_folder(index)
    named = {(index.parent / rel).resolve() for rel in model.links.values()}
    if folders is None:
        folders = {p for p in folder.rglob("*") if p.is_dir()} if folder.is_dir() else set()
    removed: list[Path] = []
    for where in folders:
        if not where.is_dir():
            continue
        for entry in where.iterdir():
            if not entry.is_file():
                continue
            temporary = entry.name.startswith(".") and entry.name.endswith(".tmp")
            if (temporary and _is_stale_temporary(entry.name)) or (
                    not temporary and entry.suffix == ".h5" and entry.resolve() not in named):
                with contextlib.suppress(FileNotFoundError):
                    entry.unlink()
                removed.append(entry)
        with contextlib.suppress(OSError):
            if where != folder and not any(where.iterdir()):
                where.rmdir()
    return removed


def leftovers(index: Path, model: IndexModel) -> list[Path]:
    """Files in the store folder that the index does not name (nothing is removed)."""
    folder = store_folder(index)
    if not folder.is_dir():
        return []
    named = {(index.parent / rel).resolve() for rel in model.links.values()}
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.resolve() not in named)


@contextlib.contextmanager
def staging(index: Path, shown: str | Path | None = None) -> Iterator[Staging]:
    """Yield a :class:`Staging`; its files are discarded if the body raises."""
    stage = Staging(index, shown)
    try:
        yield stage
    except BaseException:
        stage.discard()
        raise


def decoded(attrs: dict[str, Any]) -> dict[str, Any]:
    """Attribute values as the readers give them (JSON decoded)."""
    return {str(k): _decode_attr(v) for k, v in attrs.items()}


def verify_file(index: Path, relative: str, record: FileRecord) -> str | None:
    """Return why a part file does not match its record, or None when it does."""
    path = index.parent / relative
    if not path.is_file():
        return f"{relative}: missing"
    size = path.stat().st_size
    if size != record.size_bytes:
        return f"{relative}: {size} bytes, the index recorded {record.size_bytes}"
    if file_sha256(path) != record.sha256:
        return f"{relative}: SHA-256 differs from the one the index recorded (changed after it was written)"
    return None
