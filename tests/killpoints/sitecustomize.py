"""Kill points for the crash-safety tests (tests/test_crash_safety.py); never imported by metro.

A test puts this folder first on a child's ``PYTHONPATH``; Python then imports this module
at start-up (``site`` imports ``sitecustomize``).  It numbers every file-system event of the
process that touches the watched folder (``METRO_KILL_WATCH``, the campaign's folder):

- the audit events of writes: ``open`` for writing, ``os.rename``, ``os.replace``,
  ``os.remove``, ``os.rmdir``, ``os.mkdir``, ``os.truncate``, ``os.link``, ``os.symlink``,
  ``os.chmod``, ``shutil.copyfile``, ``shutil.rmtree`` and every ``fcntl.flock`` or ``lockf``
  (a lock);
- the h5py calls that write an HDF5 file there (HDF5 does its own I/O in C, which raises no
  audit event): opening a file for writing, creating a group or dataset, writing a dataset
  or attribute, copying or deleting an object, flushing and closing a writable file.

With ``METRO_KILL_LOG`` each event is appended to that file as one line ``pid kind path``.
With ``METRO_KILL_AT=k`` the process's whole group is sent SIGKILL just before the k-th
event happens (after writing that event to the log with the prefix ``killed``): kill -9 of
the command, as the lab's power cut or the OOM killer would do it, at a chosen point.
"""

from __future__ import annotations

import builtins
import os
import signal
import sys

_WATCH = os.environ.get("METRO_KILL_WATCH")
_AT = int(os.environ.get("METRO_KILL_AT", "0") or 0)
_LOG_PATH = os.environ.get("METRO_KILL_LOG")

_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
_PATH_EVENTS = {  # audit event -> positions of its path arguments
    "os.rename": (0, 1), "os.replace": (0, 1), "os.remove": (0,), "os.rmdir": (0,),
    "os.mkdir": (0,), "os.truncate": (0,), "os.link": (0, 1), "os.symlink": (0, 1),
    "os.chmod": (0,), "shutil.copyfile": (0, 1), "shutil.rmtree": (0,),
}
_state = {"count": 0, "busy": False, "log": -1}


def _absolute(path: object) -> str | None:
    if isinstance(path, int):
        try:
            return os.readlink(f"/proc/self/fd/{path}")
        except OSError:
            return None
    if isinstance(path, (str, bytes, os.PathLike)):
        return os.path.abspath(os.fsdecode(path))
    return None


def _watched(paths: list[str | None]) -> list[str]:
    assert _WATCH is not None
    return [p for p in paths if p is not None and (p == _WATCH or p.startswith(_WATCH + os.sep))]


def _event(kind: str, paths: list[str | None]) -> None:
    """Count one event on the watched folder; log it; kill the group at the chosen one."""
    hits = _watched(paths)
    if not hits or _state["busy"]:
        return
    _state["busy"] = True
    try:
        _state["count"] += 1
        shown = " ".join(os.path.relpath(p, _WATCH) for p in hits)
        line = f"{os.getpid()} {kind} {shown}\n"
        kill = _AT and _state["count"] == _AT
        if _state["log"] >= 0:
            os.write(_state["log"], (f"killed {line}" if kill else line).encode())
        if kill:
            os.killpg(os.getpgrp(), signal.SIGKILL)
            os.kill(os.getpid(), signal.SIGKILL)  # not a group leader: at least this process
    finally:
        _state["busy"] = False


def _audit(name: str, args: tuple) -> None:
    if name == "open":
        path, mode, flags = args
        writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
            isinstance(flags, int) and flags & _WRITE_FLAGS)
        if writing:
            _event("open", [_absolute(path)])
    elif name in _PATH_EVENTS:
        _event(name, [_absolute(args[i]) for i in _PATH_EVENTS[name] if i < len(args)])
    elif name in ("fcntl.flock", "fcntl.lockf"):
        _event(name.removeprefix("fcntl."), [_absolute(args[0])])


def _h5_name(obj: object) -> str | None:
    import h5py

    try:
        ident = obj.id if hasattr(obj, "id") else obj._id  # type: ignore[attr-defined]
        return os.path.abspath(h5py.h5f.get_name(ident).decode())
    except Exception:  # noqa: BLE001 - a closed or invalid object is not an event here
        return None


def _wrap(cls: type, method: str, kind: str, writable_only: bool = False) -> None:
    original = getattr(cls, method)

    def wrapper(self, *args, **kwargs):
        if not _state["busy"] and (not writable_only or getattr(self, "mode", "r") != "r"):
            _event(kind, [_h5_name(self)])
        return original(self, *args, **kwargs)

    wrapper.__name__ = original.__name__
    wrapper.__doc__ = original.__doc__
    setattr(cls, method, wrapper)


def _wrap_file_open(cls: type) -> None:
    original = cls.__init__

    def __init__(self, name, mode="r", *args, **kwargs):  # noqa: N807 - replaces File.__init__
        if mode not in ("r", None) and isinstance(name, (str, bytes, os.PathLike)):
            _event(f"h5.File({mode})", [_absolute(name)])
        original(self, name, mode, *args, **kwargs)

    cls.__init__ = __init__


def _patch_h5py() -> bool:
    modules = [sys.modules.get(f"h5py._hl.{m}") for m in ("files", "group", "dataset", "attrs")]
    if any(m is None for m in modules):
        return False
    files, group, dataset, attrs = modules
    try:
        file_cls, group_cls = files.File, group.Group
        dataset_cls, attrs_cls = dataset.Dataset, attrs.AttributeManager
    except AttributeError:  # h5py still importing
        return False
    _wrap_file_open(file_cls)
    _wrap(file_cls, "flush", "h5.flush")
    _wrap(file_cls, "close", "h5.close", writable_only=True)
    for method in ("create_group", "create_dataset", "copy", "__setitem__", "__delitem__"):
        _wrap(group_cls, method, f"h5.Group.{method}")
    for method in ("__setitem__", "resize", "write_direct"):
        _wrap(dataset_cls, method, f"h5.Dataset.{method}")
    for method in ("__setitem__", "create", "modify", "__delitem__"):
        _wrap(attrs_cls, method, f"h5.attrs.{method}")
    return True


def _install() -> None:
    if not _WATCH:
        return
    if _LOG_PATH:
        _state["log"] = os.open(_LOG_PATH, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    sys.addaudithook(_audit)
    original_import = builtins.__import__
    patched = {"h5py": False}

    def importing(name, *args, **kwargs):
        module = original_import(name, *args, **kwargs)
        if not patched["h5py"] and "h5py._hl.attrs" in sys.modules:
            patched["h5py"] = _patch_h5py()
        return module

    builtins.__import__ = importing


_install()
