"""The campaign write lock: an OS file lock on a sidecar file beside the campaign.

Every commit of a campaign (the index update of :class:`metrology.Campaign`: the run
files are written before, without it) holds this lock across read, modify and rename,
so two processes writing one campaign take turns instead of one silently dropping the
other's run. The lock is
an ``fcntl.flock`` on ``.<campaign name>.lock`` in the campaign's folder (a sidecar,
because the campaign itself is replaced by a rename; the sidecar is never removed,
which would let two writers lock two different files). The kernel releases the lock
when its holder exits, however it exits (kill -9 included): a lock file left behind by
a killed process holds no lock, so it never blocks the next command; the pid and host
it names only tell a waiting writer who holds the lock. Readers take no lock: they open
either the old or the new index, never a half-written one.

A second writer waits; when the wait passes :data:`QUIET_WAIT_S` (longer than any
index commit: another process holds the lock for a whole operation, such as
``metro campaign pack``), it tells :func:`set_wait_policy`'s ``on_wait`` callback once
(default: a :class:`CampaignBusyWarning`). With ``wait=False`` it fails at once with
:class:`CampaignBusyError`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

from ._exceptions import CampaignError


class CampaignBusyError(CampaignError):
    """Another process is writing the campaign and waiting was not allowed."""


class CampaignBusyWarning(UserWarning):
    """A writer waits for another process writing the same campaign."""


_policy: dict[str, object] = {"wait": True, "on_wait": None}
_held: dict[tuple[str, int], int] = {}  # (lock file, thread) -> depth: re-entrant per thread
_guard = threading.Lock()


def set_wait_policy(wait: bool = True, on_wait: Callable[[str], None] | None = None) -> None:
    """Choose what a writer does when another process is writing the same campaign.

    Parameters
    ----------
    wait : bool
        Wait for the other writer (default) or raise :class:`CampaignBusyError`.
    on_wait : callable, optional
        Receives one message (str) when a wait begins; default: a
        :class:`CampaignBusyWarning`.
    """
    _policy["wait"] = bool(wait)
    _policy["on_wait"] = on_wait


def lock_file(campaign: str | os.PathLike[str]) -> Path:
    """Return the sidecar lock file of a campaign (beside the link's target for a link)."""
    real = Path(os.path.realpath(os.fspath(campaign)))
    return real.with_name(f".{real.name}.lock")


#: a commit holds the lock for milliseconds: a writer waits this long before it says it waits
QUIET_WAIT_S = 2.0


def _acquired_soon(handle, wait: bool) -> bool:
    """Take the lock at once, or (when waiting is allowed) within :data:`QUIET_WAIT_S`."""
    import fcntl
    import time

    deadline = time.monotonic() + (QUIET_WAIT_S if wait else 0.0)
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)


def _holder(handle) -> str:
    with contextlib.suppress(OSError, ValueError):
        handle.seek(0)
        pid, _, host = handle.read().strip().partition("@")
        if pid.isdigit():
            return f" (pid {pid}{f' on {host}' if host and host != socket.gethostname() else ''})"
    return ""


@contextlib.contextmanager
def campaign_write_lock(campaign: str | os.PathLike[str], wait: bool | None = None) -> Iterator[None]:
    """Hold the write lock of ``campaign`` for the body (re-entrant in one thread).

    Parameters
    ----------
    campaign : path-like
        The campaign file (it need not exist yet).
    wait : bool, optional
        Wait for another holder (default: the policy of :func:`set_wait_policy`).

    Raises
    ------
    CampaignBusyError
        Another process holds the lock and the wait policy says not to wait.
    """
    path = lock_file(campaign)
    key = (str(path), threading.get_ident())
    with _guard:
        depth = _held.get(key, 0)
        if depth:
            _held[key] = depth + 1
    if depth:
        try:
            yield
        finally:
            with _guard:
                _held[key] -= 1
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as handle:
        if not _acquired_soon(handle, _policy["wait"] if wait is None else wait):
            who = _holder(handle)
            if not (_policy["wait"] if wait is None else wait):
                raise CampaignBusyError(f"{campaign}: another metro process{who} is writing this "
                                        f"campaign; nothing was changed (try again when it is done)"
                                        ) from None
            message = f"{campaign}: another metro process{who} is writing this campaign; waiting for it"
            notify = _policy["on_wait"]
            if callable(notify):
                notify(message)
            else:
                warnings.warn(message, CampaignBusyWarning, stacklevel=3)
            fcntl.flock(handle, fcntl.LOCK_EX)
        with contextlib.suppress(OSError):
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.getpid()}@{socket.gethostname()}")
            handle.flush()
        with _guard:
            _held[key] = 1
        try:
            yield
        finally:
            with _guard:
                _held.pop(key, None)
            fcntl.flock(handle, fcntl.LOCK_UN)
