"""Crash-safe spool of a live recording: small chunk files written atomically as frames arrive.

The campaign store rewrites its whole file per write, so a recording does not write into
it while it runs: frames go into ``CAMPAIGN.record-RUN/`` beside it, one ``NNNNNN.npz``
chunk per flush (at most ``flush_s`` of data, written to a temporary name, fsynced and
renamed), with ``session.json`` (source, server, models, options) written first. A
``kill -9`` leaves every flushed chunk readable; :meth:`RecordingSpool.load` reads them
back in order and the workflow commits them as one run.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._exceptions import MetrologyError
from ._natnet import NatNetFrame

SESSION = "session.json"


def spool_path(campaign: str | os.PathLike[str], run: str) -> Path:
    """Return the spool folder of run ``run`` of ``campaign``: ``CAMPAIGN.record-RUN`` beside it."""
    campaign = Path(campaign)
    return campaign.with_name(f"{campaign.name}.record-{run}")


def find_spools(campaign: str | os.PathLike[str]) -> list[Path]:
    """Spool folders left beside ``campaign`` (recordings not committed yet)."""
    campaign = Path(campaign)
    return sorted(p for p in campaign.parent.glob(f"{campaign.name}.record-*") if (p / SESSION).is_file())


def _write_atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as handle:
        write(handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


@dataclass
class SpoolContents:
    """Everything a spool holds, concatenated over its chunks (arrays as in the chunk files).

    Attributes
    ----------
    session : dict
    frame, timestamp_s, received_s : numpy.ndarray (F,)
    marker_row, marker_label : numpy.ndarray (R,) int
        Row into the frames; NatNet marker id (``model << 16 | marker``).
    marker_m : numpy.ndarray (R, 3)
    marker_residual_m : numpy.ndarray (R,)
    marker_params : numpy.ndarray (R,) int
    body_row, body_id : numpy.ndarray (K,) int
    body_position_m : numpy.ndarray (K, 3)
    body_quaternion_xyzw : numpy.ndarray (K, 4)
    body_error_m : numpy.ndarray (K,)
    body_valid : numpy.ndarray (K,) bool
    events : list of dict
    n_chunks : int
    """

    session: dict
    frame: np.ndarray
    timestamp_s: np.ndarray
    received_s: np.ndarray
    marker_row: np.ndarray
    marker_label: np.ndarray
    marker_m: np.ndarray
    marker_residual_m: np.ndarray
    marker_params: np.ndarray
    body_row: np.ndarray
    body_id: np.ndarray
    body_position_m: np.ndarray
    body_quaternion_xyzw: np.ndarray
    body_error_m: np.ndarray
    body_valid: np.ndarray
    events: list[dict] = field(default_factory=list)
    n_chunks: int = 0


_ARRAYS = (
    "frame",
    "timestamp_s",
    "received_s",
    "marker_row",
    "marker_label",
    "marker_m",
    "marker_residual_m",
    "marker_params",
    "body_row",
    "body_id",
    "body_position_m",
    "body_quaternion_xyzw",
    "body_error_m",
    "body_valid",
)
_WIDTH = {"marker_m": 3, "body_position_m": 3, "body_quaternion_xyzw": 4}
_DTYPE = {
    "frame": np.int64,
    "marker_row": np.int64,
    "marker_label": np.int64,
    "marker_params": np.int64,
    "body_row": np.int64,
    "body_id": np.int64,
    "body_valid": bool,
}


class RecordingSpool:
    """Chunk files of one recording.

    Parameters
    ----------
    folder : path-like
    flush_s : float
        Most seconds of frames held in memory before a chunk is written.
    """

    def __init__(self, folder: str | os.PathLike[str], flush_s: float = 0.5) -> None:
        self.folder = Path(folder)
        self.flush_s = float(flush_s)
        self._pending: list[tuple[float, NatNetFrame]] = []
        self._events: list[dict] = []
        self._last_flush = time.monotonic()
        self.n_chunks = len(list(self.folder.glob("[0-9]*.npz"))) if self.folder.is_dir() else 0
        self.n_flushed_frames = 0
        self._latencies: list[np.ndarray] = []

    @classmethod
    def create(
        cls, folder: str | os.PathLike[str], session: Mapping[str, Any], flush_s: float = 0.5
    ) -> RecordingSpool:
        """Start a spool: the folder (must not exist) and its ``session.json``."""
        folder = Path(folder)
        try:
            folder.mkdir()
        except FileExistsError:
            raise MetrologyError(
                f"{folder}: a recording spool is already there (commit it with metro record's recovery first)"
            ) from None
        _write_atomic(folder / SESSION, lambda h: h.write(json.dumps(dict(session), indent=1).encode()))
        return cls(folder, flush_s)

    def add(self, frames: Sequence[tuple[float, NatNetFrame]]) -> bool:
        """Queue frames (host arrival time, frame); flush when ``flush_s`` has passed. True if flushed."""
        self._pending.extend(frames)
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()
            return True
        return False

    def event(self, kind: str, **details: Any) -> None:
        """Record an event (connection lost, resumed ...) with the host time; written with the next chunk."""
        self._events.append({"event": kind, "host_time_s": time.time(), **details})

    def flush(self) -> None:
        """Write the queued frames and events as the next chunk (nothing when there are none)."""
        self._last_flush = time.monotonic()
        if not self._pending and not self._events:
            return
        frames, self._pending = self._pending, []
        events, self._events = self._events, []
        arrays = _pack(frames)
        arrays["events_json"] = np.array(json.dumps(events))
        path = self.folder / f"{self.n_chunks:06d}.npz"
        _write_atomic(path, lambda h: np.savez(h, **arrays))
        self._latencies.append(time.time() - arrays["received_s"])
        self.n_chunks += 1
        self.n_flushed_frames += len(frames)

    def latencies_s(self) -> np.ndarray:
        """Seconds from each flushed frame's arrival to its chunk being on disk, shape (F,)."""
        return np.concatenate(self._latencies) if self._latencies else np.empty(0)

    def load(self) -> SpoolContents:
        """Read the session and every chunk back, in order (a chunk that cannot be read is an error)."""
        try:
            session = json.loads((self.folder / SESSION).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise MetrologyError(
                f"{self.folder / SESSION}: cannot read the recording's session ({exc})"
            ) from None
        parts: dict[str, list[np.ndarray]] = {k: [] for k in _ARRAYS}
        events: list[dict] = []
        chunks = sorted(self.folder.glob("[0-9]*.npz"))
        offset = 0
        for path in chunks:
            try:
                with np.load(path, allow_pickle=False) as data:
                    chunk = {k: data[k] for k in (*_ARRAYS, "events_json")}
            except (OSError, ValueError, KeyError) as exc:
                raise MetrologyError(f"{path}: unreadable recording chunk ({exc})") from None
            chunk["marker_row"] = chunk["marker_row"] + offset
            chunk["body_row"] = chunk["body_row"] + offset
            offset += len(chunk["frame"])
            for key in _ARRAYS:
                parts[key].append(chunk[key])
            events += json.loads(str(chunk["events_json"]))
        joined = {
            k: (
                np.concatenate(v)
                if v
                else np.empty((0, _WIDTH[k]) if k in _WIDTH else 0, dtype=_DTYPE.get(k, float))
            )
            for k, v in parts.items()
        }
        return SpoolContents(session=session, events=events, n_chunks=len(chunks), **joined)

    def remove(self) -> None:
        """Delete the spool (after its run was committed)."""
        for path in self.folder.iterdir():
            path.unlink()
        self.folder.rmdir()


def _pack(frames: Sequence[tuple[float, NatNetFrame]]) -> dict[str, np.ndarray]:
    """Frames -> the chunk arrays (long form for markers and bodies)."""
    n_markers = [len(f.labeled_id) for _, f in frames]
    n_bodies = [len(f.body_id) for _, f in frames]
    rows = np.arange(len(frames))

    def cat(name: str, width: int | None = None, dtype: Any = float) -> np.ndarray:
        values = [getattr(f, name) for _, f in frames]
        if not values:
            return np.empty((0, width) if width else 0, dtype=dtype)
        return np.concatenate(values).astype(dtype, copy=False)

    return {
        "frame": np.array([f.frame for _, f in frames], dtype=np.int64),
        "timestamp_s": np.array([f.timestamp_s for _, f in frames], dtype=float),
        "received_s": np.array([t for t, _ in frames], dtype=float),
        "marker_row": np.repeat(rows, n_markers).astype(np.int64),
        "marker_label": cat("labeled_id", dtype=np.int64),
        "marker_m": cat("labeled_m", 3).reshape(-1, 3),
        "marker_residual_m": cat("labeled_residual_m"),
        "marker_params": cat("labeled_params", dtype=np.int64),
        "body_row": np.repeat(rows, n_bodies).astype(np.int64),
        "body_id": cat("body_id", dtype=np.int64),
        "body_position_m": cat("body_position_m", 3).reshape(-1, 3),
        "body_quaternion_xyzw": cat("body_quaternion_xyzw", 4).reshape(-1, 4),
        "body_error_m": cat("body_error_m"),
        "body_valid": cat("body_valid", dtype=bool),
    }
