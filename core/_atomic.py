"""Atomic, durable file output: write to a temporary sibling, fsync it, rename it into place.

Every output metro writes goes through :func:`atomic_path` (or :func:`atomic_directory`),
which also holds the promises of docs/reliability.md: links are written through (the
link's target is replaced, the link kept), a read-only output is refused, the mode of
a replaced file is kept, a full disk is one clean error, temporaries left by killed
processes are cleaned, and every committed output is recorded so that an interrupted
command can say truthfully what it stored (:func:`committed_outputs`). The temporary is
flushed to the disk (``fsync``) before the rename and its folder after it, so an output
said to be stored survives a power cut (the old or the new file, never an empty one).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import secrets
import shutil
import signal
import stat
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from ._exceptions import MetroError


class OutputError(MetroError):
    """An output cannot be written where asked (an input, read-only, disk full)."""


#: outputs committed (renamed into place) by this process, in order
_COMMITTED: list[Path] = []
#: set by :func:`note_interrupt`: no further output is committed
_INTERRUPTED = threading.Event()
#: staging folders of this process's open :func:`atomic_directory` blocks (resolved paths)
_STAGING: set[Path] = set()


def note_interrupt() -> None:
    """Record that the user interrupted this process: no output is committed from now on.

    A SIGINT handler calls this before raising :class:`KeyboardInterrupt`, so that an
    interrupt that Python swallows (raised inside a finalizer or a weakref callback) still
    stops the next commit instead of letting the command finish as if nothing happened.
    """
    _INTERRUPTED.set()


def interrupt_noted() -> bool:
    """Tell whether :func:`note_interrupt` was called in this process."""
    return _INTERRUPTED.is_set()


def committed_outputs() -> list[Path]:
    """Return the outputs this process has renamed into place so far, in order.

    Returns
    -------
    list of Path
        The final (resolved) paths; a path appears once per commit.
    """
    return list(_COMMITTED)


def output_path(path: str | os.PathLike[str]) -> Path:
    """Return where an output named ``path`` is really written: through symlinks.

    Parameters
    ----------
    path : path-like
        The output as given (it may be a link, or a link to a link).

    Returns
    -------
    Path
        The resolved target (absolute); writing it keeps the link.
    """
    return Path(os.path.realpath(os.fspath(path)))


def refuse_output_onto_input(output: str | os.PathLike[str] | None,
                             inputs: Iterable[str | os.PathLike[str] | None]) -> None:
    """Refuse an output that is one of the inputs (same file, through links too).

    Parameters
    ----------
    output : path-like or None
        The output file (None: nothing to check).
    inputs : iterable of path-like or None
        The files read by the same command (None entries are skipped).

    Raises
    ------
    OutputError
        ``output`` is the same file as an input; nothing has been written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "camp.h5"
    >>> _ = f.write_bytes(b"x")
    >>> refuse_output_onto_input(f.with_name("out.csv"), [f])   # different: fine
    >>> refuse_output_onto_input(f, [f])
    Traceback (most recent call last):
    ...
    metro.core._atomic.OutputError: ...camp.h5: output is also an input of this command; ...
    """
    if output is None:
        return
    out = output_path(output)
    for item in inputs:
        if item is None:
            continue
        try:
            same = os.path.samefile(out, item)
        except OSError:  # one of them does not exist: compare the resolved names
            same = out == output_path(item)
        if same:
            raise OutputError(f"{output}: output is also an input of this command; choose another "
                              f"output file (nothing was changed)")


def _check_writable(final: Path, shown: str | os.PathLike[str]) -> int | None:
    """Return the mode of an existing ``final`` to keep, refusing a read-only one."""
    try:
        st = final.stat()
    except FileNotFoundError:
        return None
    if not stat.S_ISREG(st.st_mode) and not stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{shown}: not a regular file; not replaced")
    mode = stat.S_IMODE(st.st_mode)
    # the write bits, not os.access: root may write anything, and would silently drop a 0444
    if not mode & 0o222 or not os.access(final, os.W_OK):
        raise OutputError(f"{shown}: read-only (mode {mode:04o}); not replaced (make it writable "
                          f"first or write elsewhere)")
    return mode


def _pid_alive(pid: int, since: float) -> bool:
    """Tell whether process ``pid`` exists and started no later than ``since`` (epoch s)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    with contextlib.suppress(OSError):  # Linux: a reused pid started after the file was made
        return os.stat(f"/proc/{pid}").st_mtime <= since + 1.0
    return True


def remove_stale_temporaries(path: str | os.PathLike[str], *, folder: bool = False) -> list[Path]:
    """Remove the temporaries of ``path`` left by processes that no longer run.

    Only names this module makes (``.<name>.<pid>.<random>.tmp`` beside ``path``) are
    considered, and only those whose process is gone (or whose pid now belongs to a
    younger process) are removed: a temporary of a running writer, and any file this
    module did not name, is never touched.

    Parameters
    ----------
    path : path-like
        An output path (resolved through links like :func:`atomic_path` does), or with
        ``folder=True`` a folder: the stale temporaries of every output in it.
    folder : bool
        Clean a whole folder instead of one output's temporaries.

    Returns
    -------
    list of Path
        The temporaries removed.
    """
    final = output_path(path)
    where = final if folder else final.parent
    removed: list[Path] = []
    if not where.is_dir():
        return removed
    pattern = ".*.tmp" if folder else f".{_glob_escape(final.name)}.*.tmp"
    for entry in where.glob(pattern):
        parts = entry.name[1:-len(".tmp")].rsplit(".", 2)
        if len(parts) != 3 or not parts[1].isdigit() or len(parts[2]) != 8 or \
                (not folder and parts[0] != final.name):
            continue  # not a name of ours (or another output's whose name extends this one)
        try:
            made = entry.lstat().st_mtime
        except FileNotFoundError:
            continue
        if _pid_alive(int(parts[1]), made):
            continue
        with contextlib.suppress(FileNotFoundError):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
    return removed


def _glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def _temporary_name(final: Path) -> Path:
    return final.with_name(f".{final.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) back in the main thread until the enclosed block is done.

    For work that must not be cut in two: a commit and its record, the start of a worker
    process (a worker half-started when its parent gives up prints a traceback of its
    own). A process-wide signal may be delivered to any thread, so masking it in the main
    thread is not enough: the Python-level handler is swapped for one that only notes the
    signal, and the original handler runs once the block is left (so a Ctrl-C during the
    block still ends the command, right after it). Outside the main thread, or where
    SIGINT is ignored, nothing is changed.

    Examples
    --------
    >>> with interrupts_deferred():
    ...     pass   # a Ctrl-C here is handled on leaving the block
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[tuple[int, object]] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append((signum, frame)))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received and callable(previous):
            previous(*received[0])
        elif received and previous == signal.SIG_DFL:
            signal.raise_signal(signal.SIGINT)


def _fsync_path(path: Path, directory: bool = False) -> None:
    """Flush ``path`` (a file's data, or with ``directory`` a folder's entries) to the disk."""
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    except OSError as exc:  # some file systems cannot sync a folder: the rename is still atomic
        if not directory or exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def _syncfs() -> object:
    """Return libc's ``syncfs`` (Linux), or None where there is none."""
    try:
        return ctypes.CDLL(None, use_errno=True).syncfs
    except (OSError, AttributeError, TypeError):  # no libc to open (Windows), no syncfs (macOS)
        return None


_SYNCFS = _syncfs()


def _flush_files(folder: Path) -> None:
    """Flush the data of every file under a staging ``folder`` to the disk.

    One ``syncfs`` of the folder's file system where the platform has it (Linux): a
    staging folder of 60,000 per-epoch files is flushed in one call instead of 60,000
    ``fsync`` calls (about 5 ms each on a busy disk); elsewhere each file is flushed.
    """
    if _SYNCFS is not None:
        fd = os.open(folder, os.O_RDONLY)
        try:
            if _SYNCFS(fd) == 0:
                return
        finally:
            os.close(fd)
    for entry in sorted(folder.rglob("*")):
        if entry.is_file() and not entry.is_symlink():
            _fsync_path(entry)


def _fsync_tree(path: Path) -> None:
    """Flush a written temporary to the disk: a file, or every file and folder under a folder."""
    if not path.is_dir():
        _fsync_path(path)
        return
    for entry in sorted(path.rglob("*")):
        if not entry.is_symlink():
            _fsync_path(entry, directory=entry.is_dir())
    _fsync_path(path, directory=True)


def is_disk_full(exc: BaseException) -> bool:
    """Tell whether an exception says the disk (or the user's quota) is full."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return isinstance(exc, (OSError, RuntimeError)) and "No space left on device" in str(exc)


def _staged(final: Path) -> bool:
    """Tell whether ``final`` lies in a staging folder of this process's :func:`atomic_directory`."""
    if not _STAGING:
        return False
    name = os.fspath(final)
    return any(name.startswith(os.fspath(folder) + os.sep) for folder in tuple(_STAGING))


def _commit(tmp: Path, final: Path, mode: int | None) -> None:
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt
    if _staged(final):
        # inside a staging folder the folder's own commit flushes every file and records the
        # output; a file here needs only its name (one rename, no fsync, no record)
        if mode is not None and not tmp.is_dir():
            os.chmod(tmp, mode)
        os.replace(tmp, final)
        return
    # durable, not only atomic: the data is on the disk before the name points at it, and the
    # rename is on the disk before the command says "stored" (a power cut leaves old or new)
    _fsync_tree(tmp)
    with interrupts_deferred():
        if mode is not None and not tmp.is_dir():
            os.chmod(tmp, mode)
        os.replace(tmp, final)
        _COMMITTED.append(final)
    _fsync_path(final.parent, directory=True)  # the rename itself, once


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    If the body raises, the temporary file is removed and ``path`` is left exactly
    as it was, so an interrupted or failed command never leaves a half-written
    output behind. A symlinked ``path`` is written through (its target is replaced,
    the link kept); an existing read-only ``path`` is refused before anything is
    written and the mode of a replaced file is kept; a full disk raises one
    :class:`OutputError` ("No space left on device; <path> unchanged"). Temporaries
    of ``path`` left by killed processes are removed first. On success the sequence is
    write → ``fsync`` (temporary) → rename → ``fsync`` (folder): once the block is left,
    the new file is on the disk. A ``path`` inside the staging folder of an open
    :func:`atomic_directory` of this process is only renamed into place: that folder was
    made empty by this process (no stale temporaries to look for) and its commit flushes
    every file, so writing N files there costs N renames, not N folder listings and 3N
    flushes.

    Parameters
    ----------
    path : path-like
        The final destination.

    Yields
    ------
    Path
        A not-yet-existing temporary path in the same directory (same file
        system, so the final rename is atomic).

    Raises
    ------
    OutputError
        ``path`` is read-only, or the disk filled up (``path`` unchanged).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("done")
    >>> target.read_text()
    'done'
    """
    final = Path(os.path.abspath(path))
    staged = _staged(final)  # our own staging folder holds no links: no need to resolve the name
    if not staged:
        final = output_path(path)
    mode = _check_writable(final, path)
    final.parent.mkdir(parents=True, exist_ok=True)
    if not staged:
        remove_stale_temporaries(final)
    tmp = _temporary_name(final)
    try:
        yield tmp
        _commit(tmp, final, mode)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if is_disk_full(exc):
            raise OutputError(f"No space left on device; {path} unchanged") from None
        raise


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary directory; on success move its files into ``path``.

    For commands that write several files: either every file lands in ``path``
    (existing files of the same names are replaced, others are left alone) or, if
    the body raises, none does and ``path`` is untouched.

    Parameters
    ----------
    path : path-like
        The destination directory (created when needed).

    Yields
    ------
    Path
        An empty staging directory on the same file system.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "run"
    >>> with atomic_directory(out) as tmp:
    ...     _ = (tmp / "a.txt").write_text("a")
    >>> sorted(p.name for p in out.iterdir())
    ['a.txt']
    """
    final = output_path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    if not _staged(final):
        remove_stale_temporaries(final)
    staging = _temporary_name(final)
    staging.mkdir()
    _STAGING.add(staging)
    try:
        yield staging
        if _INTERRUPTED.is_set():
            raise KeyboardInterrupt
        final.mkdir(exist_ok=True)
        _flush_files(staging)  # every file's data, before its name moves
        folders = {final}
        with interrupts_deferred():
            for entry in sorted(staging.rglob("*")):
                target = final / entry.relative_to(staging)
                if entry.is_dir():
                    target.mkdir(exist_ok=True)
                else:
                    os.replace(entry, target)
                    folders.add(target.parent)
            _COMMITTED.append(final)
        for folder in sorted(folders, key=lambda f: len(f.parts), reverse=True):
            _fsync_path(folder, directory=True)  # the renames, once per folder
        _fsync_path(final.parent, directory=True)  # a new ``final`` itself
    except BaseException as exc:
        if is_disk_full(exc):
            raise OutputError(f"No space left on device; {path} unchanged") from None
        raise
    finally:
        _STAGING.discard(staging)
        shutil.rmtree(staging, ignore_errors=True)
