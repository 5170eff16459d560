"""Record a run live from a motion-capture stream (OptiTrack Motive over NatNet) into a campaign.

Frames go into a crash-safe spool beside the campaign as they arrive (chunks of at most
``flush_s``); at the end the spool is committed as one ordinary run — the parts a Motive CSV
ingest of the same take gives: targets (markers, mm) and, with a platform body, the body
poses — and removed. A spool left by a killed recording is committed by the next
:func:`record_run` on that campaign or by :func:`recover_recordings`. Gaps in the frame
numbers are dropped frames: counted, listed in the run's ``dropped_frames`` attribute and
reported, never filled.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from metro.core import file_sha256, utc_timestamp
from metro.metrology import MetrologyError

from ._exceptions import RunExistsError
from ._ingest import (
    BodyOptions,
    RunMeasurement,
    _read_commands,
    _read_text,
    campaign_defaults,
    pose_from_bodies,
    write_measurement,
)
from ._pose import PoseRunResult
from ._provenance import run_provenance

#: seconds without a frame after which the connection counts as lost
LOSS_AFTER_S = 0.5
#: seconds of commanded trajectory ahead over which the live view shows the model's prediction
PREDICTION_WINDOW_S = 1.0


@dataclass(frozen=True)
class RecordOptions:
    """What to record and how to store it (everything but the source).

    Attributes
    ----------
    markers : tuple of str
        Marker names or shell patterns kept as targets (none: all).
    bodies : tuple of str
        Rigid bodies whose markers are kept as targets (none: all).
    platform_body, base_body : str or None
        Bodies whose poses are the run's measured poses (as ``ingest`` with a platform body).
    commands, robot : str or None
        Commanded trajectory CSV and robot description TOML (as for ingest).
    replace : bool
        Replace an existing run of that name.
    start_body : str or None
        Start trigger: the commanded trajectory's time 0 is the first frame in which this
        body has moved more than ``start_threshold_mm`` from where it was first seen.
    start_threshold_mm : float
    start_at_s : float or None
        Explicit start: the commanded time 0 is this recorded time (s from the first frame).
    model : str or None
        Error-model checkpoint: the live view shows its predicted error along the commands
        for the coming second (the prediction, never mixed with the measurement, is not stored).
    """

    markers: tuple[str, ...] = ()
    bodies: tuple[str, ...] = ()
    platform_body: str | None = None
    base_body: str | None = None
    commands: str | None = None
    robot: str | None = None
    replace: bool = False
    start_body: str | None = None
    start_threshold_mm: float = 0.5
    start_at_s: float | None = None
    model: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON form (stored in the spool's session)."""
        return {
            "markers": list(self.markers),
            "bodies": list(self.bodies),
            "platform_body": self.platform_body,
            "base_body": self.base_body,
            "commands": self.commands,
            "robot": self.robot,
            "replace": self.replace,
            "start_body": self.start_body,
            "start_threshold_mm": self.start_threshold_mm,
            "start_at_s": self.start_at_s,
            "model": self.model,
        }

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> RecordOptions:
        """Inverse of :meth:`as_dict`."""
        return cls(
            markers=tuple(values.get("markers") or ()),
            bodies=tuple(values.get("bodies") or ()),
            platform_body=values.get("platform_body"),
            base_body=values.get("base_body"),
            commands=values.get("commands"),
            robot=values.get("robot"),
            replace=bool(values.get("replace", False)),
            start_body=values.get("start_body"),
            start_threshold_mm=float(values.get("start_threshold_mm", 0.5)),
            start_at_s=values.get("start_at_s"),
            model=values.get("model"),
        )


@dataclass(frozen=True)
class RecordStatus:
    """What the live view shows.

    Attributes
    ----------
    elapsed_s : float
    frames : int
        Frames received so far.
    rate_hz : float
        Frames received per second over the last status interval.
    nominal_hz : float or None
        Motive's frame rate (None when the server does not say).
    dropped : int
        Frames missing from the numbering so far.
    markers_per_body : dict of str to int
        Markers seen (not occluded) per body in the last frame (``Unlabeled`` for the rest).
    platform_pose : numpy.ndarray (6,) or None
        Current platform-body pose in the instrument frame (mm, deg), NaN when not tracked.
    event : str or None
        ``"connection lost"``, ``"resumed"`` ... when this status reports one.
    frame : int or None
        Number of the last frame received (the one the pose and error are of).
    error : numpy.ndarray (6,) or None
        Measured minus commanded pose of the last frame (mm, deg), with ``--commands`` and a
        base body (platform-to-base poses); NaN before the start or outside the commands.
    predicted_max : numpy.ndarray (6,) or None
        With a model: the largest predicted error magnitude per DOF along the commands over
        the coming :data:`PREDICTION_WINDOW_S` (mm, deg); NaN before the start.
    """

    elapsed_s: float
    frames: int
    rate_hz: float
    nominal_hz: float | None
    dropped: int
    markers_per_body: dict[str, int] = field(default_factory=dict)
    platform_pose: np.ndarray | None = None
    event: str | None = None
    frame: int | None = None
    error: np.ndarray | None = None
    predicted_max: np.ndarray | None = None


@dataclass(frozen=True)
class RecordResult:
    """What a recording stored.

    Attributes
    ----------
    campaign : Path
    run : str
    source : str
    protocol : str
        ``"NatNet 3.0.0.0"``.
    n_frames : int
        Frames stored (each frame number once).
    first_frame, last_frame : int
    n_dropped : int
        Frames missing from the numbering between the first and the last.
    gaps : list of [int, int]
        ``[first missing frame, number missing]``.
    n_duplicates : int
        Frames received more than once (kept once).
    n_targets, n_rows : int
        Targets and target rows stored.
    parts : list of str
    stopped : str
        Why the recording ended (``duration``, ``frames``, ``interrupted``, ``connection lost``,
        ``recovered``).
    duration_s : float
        Instrument time from the first to the last frame.
    events : list of dict
    pose : PoseRunResult or None
    start : dict or None
        The start trigger found (:func:`start_trigger`).
    prediction_s : float or None
        Seconds the model took to predict the error along the whole commanded trajectory
        (done once before recording; the live view then looks the coming window up).
    store_latency_s : numpy.ndarray or None
        Seconds from each frame's arrival to its chunk being on disk (None for a recovered spool).
    """

    campaign: Path
    run: str
    source: str
    protocol: str
    n_frames: int
    first_frame: int
    last_frame: int
    n_dropped: int
    gaps: list[list[int]]
    n_duplicates: int
    n_targets: int
    n_rows: int
    parts: list[str]
    stopped: str
    duration_s: float
    events: list[dict] = field(default_factory=list)
    pose: PoseRunResult | None = None
    store_latency_s: np.ndarray | None = None
    start: dict[str, Any] | None = None
    prediction_s: float | None = None

    def summary(self) -> str:
        """One line: what was kept, with units."""
        kept = f"{self.n_frames} frames ({self.first_frame}-{self.last_frame}, {self.duration_s:.3f} s)"
        stored = f"{self.n_targets} targets, {self.n_rows} target rows" if self.n_rows else "no targets"
        return (
            f"{self.campaign}: run {self.run!r}: {kept} from {self.source} ({self.protocol}); "
            f"{self.n_dropped} dropped frame(s) in {len(self.gaps)} gap(s); {stored}; "
            f"stored {', '.join(self.parts)}{self._start_text()}"
        )

    def _start_text(self) -> str:
        if self.start is None:
            return ""
        if self.start.get("time_s") is None:
            return (
                f"; start trigger: body {self.start['body']!r} never moved more than "
                f"{self.start['threshold_mm']:g} mm (commands aligned on the shared clock)"
            )
        what = (
            f"body {self.start['body']!r} moved {self.start['threshold_mm']:g} mm"
            if self.start["kind"] == "body moved"
            else "given"
        )
        return (
            f"; start at frame {self.start['frame']}, {self.start['time_s']:.4f} s ({what}): "
            f"metro pose --align {self.start['align']}"
        )


class RecordInterrupted(MetrologyError):  # noqa: N818 - an outcome, not a fault
    """Ctrl-C ended the recording; :attr:`result` is what was committed."""

    def __init__(self, result: RecordResult) -> None:
        super().__init__(f"recording interrupted: {result.summary()}")
        self.result = result


class ConnectionLost(MetrologyError):  # noqa: N818
    """The stream stopped and no reconnection was asked for; :attr:`result` is what was committed."""

    def __init__(self, result: RecordResult, last_frame: int, silence_s: float) -> None:
        super().__init__(
            f"connection lost: no frame for {silence_s:.1f} s after frame {last_frame}; "
            f"kept {result.summary()}"
        )
        self.result = result


def _session(url: str, client, run: str, options: RecordOptions) -> dict[str, Any]:
    return {
        "run": run,
        "source": url,
        "host": client.address.host,
        **client.describe(),
        "options": options.as_dict(),
        "started_utc": utc_timestamp(),
    }


def _client(source: str, timeout_s: float):
    """Return the stream client of a source URL (natnet:// or qtm://)."""
    from metro.metrology._stream import NatNetAddress, NatNetClient, QtmAddress, QtmClient

    if source.startswith("natnet://"):
        return NatNetClient(NatNetAddress.from_url(source), timeout_s=timeout_s)
    if source.startswith("qtm://"):
        return QtmClient(QtmAddress.from_url(source), timeout_s=timeout_s)
    raise MetrologyError(
        f"{source}: unknown source (natnet://HOST[:PORT][?data_port=N&multicast=GROUP] for "
        "OptiTrack Motive, qtm://HOST[:PORT] for Qualisys QTM)"
    )


class _Live:
    """Running counts for the live view (frames, drops, rate, last frame)."""

    def __init__(
        self, session: Mapping[str, Any], platform_body: str | None, options: RecordOptions | None = None
    ) -> None:
        self.start = time.monotonic()
        self.frames = self.dropped = 0
        self.last_number: int | None = None
        self.last_arrival = self.start
        self.last_frame = None
        self._mark = (self.start, 0)
        self.bodies = {int(k): v for k, v in session["models"]["bodies"].items()}
        self.platform_id = next((k for k, v in self.bodies.items() if v == platform_body), None)
        self.nominal = session.get("frame_rate_hz")
        self.qtm_labels = session["models"].get("marker_labels")
        options = options or RecordOptions()
        self.trigger_id = next((k for k, v in self.bodies.items() if v == options.start_body), None)
        self.trigger_mm = options.start_threshold_mm
        self._trigger_origin: np.ndarray | None = None
        self.base_id = next((k for k, v in self.bodies.items() if v == options.base_body), None)
        self.commands = _read_commands(options.commands, None) if options.commands is not None else None
        self.first_timestamp: float | None = None
        # commanded time 0 in recorded time (s from the first frame): known at once, or at the trigger
        self.start_s: float | None = options.start_at_s if options.start_body is None else None
        if options.start_body is None and options.start_at_s is None:
            self.start_s = 0.0
        self.predicted: np.ndarray | None = None
        self.prediction_s: float | None = None
        if options.model is not None and self.commands is not None:
            from metro.models import load_predictor

            predictor = load_predictor(options.model)
            began = time.perf_counter()
            self.predicted = predictor.predict(self.commands.time_s, self.commands.poses)
            self.prediction_s = time.perf_counter() - began
        self.events: list[str] = []  # start trigger seen, for the live view

    def add(self, frames) -> None:
        for _arrived, frame in frames:
            if self.last_number is not None and frame.frame > self.last_number + 1:
                self.dropped += frame.frame - self.last_number - 1
            if self.last_number is None or frame.frame > self.last_number:
                self.last_number = frame.frame
            self.frames += 1
            self.last_frame = frame
            if self.first_timestamp is None:
                self.first_timestamp = frame.timestamp_s
            if self.trigger_id is not None:
                self._watch_trigger(frame)
        if frames:
            self.last_arrival = time.monotonic()

    def _watch_trigger(self, frame) -> None:
        hit = np.nonzero((frame.body_id == self.trigger_id) & frame.body_valid)[0]
        if not hit.size:
            return
        position_mm = frame.body_position_m[hit[0]] * 1000.0
        if self._trigger_origin is None:
            self._trigger_origin = position_mm
        elif np.linalg.norm(position_mm - self._trigger_origin) > self.trigger_mm:
            self.events.append(
                f"start: {self.bodies[self.trigger_id]!r} moved more than {self.trigger_mm:g} mm "
                f"at frame {frame.frame}"
            )
            self.start_s = frame.timestamp_s - self._first(frame)
            self.trigger_id = None

    def status(self, event: str | None = None) -> RecordStatus:
        now = time.monotonic()
        span = now - self._mark[0]
        rate = (self.frames - self._mark[1]) / span if span > 0 else 0.0
        self._mark = (now, self.frames)
        visible: dict[str, int] = {}
        pose = None
        frame = self.last_frame
        if frame is not None:
            seen = frame.labeled_id[(frame.labeled_params & 1) == 0] >> 16
            if self.qtm_labels is not None:  # QTM: labelled trajectories, not per body
                seen = np.empty(0, dtype=np.int64)
                visible[f"labelled (of {len(self.qtm_labels)})"] = int(frame.labeled_id.shape[0])
            for model, count in zip(*np.unique(seen, return_counts=True), strict=True):
                name = "Unlabeled" if model == 0 else self.bodies.get(int(model), f"Model {int(model)}")
                visible[name] = int(count)
            if self.platform_id is not None:
                pose = np.full(6, np.nan)
                hit = np.nonzero((frame.body_id == self.platform_id) & frame.body_valid)[0]
                if hit.size:
                    from scipy.spatial.transform import Rotation

                    pose[:3] = frame.body_position_m[hit[0]] * 1000.0
                    pose[3:] = Rotation.from_quat(frame.body_quaternion_xyzw[hit[0]]).as_euler(
                        "xyz", degrees=True
                    )
        return RecordStatus(
            frame=None if frame is None else int(frame.frame),
            error=None if frame is None else self._error(frame),
            predicted_max=None if frame is None else self._predicted(frame),
            elapsed_s=now - self.start,
            frames=self.frames,
            rate_hz=rate,
            nominal_hz=self.nominal,
            dropped=self.dropped,
            markers_per_body=visible,
            platform_pose=pose,
            event=event,
        )

    def _first(self, frame) -> float:
        """Timestamp of the first frame (``frame``'s own before any was added)."""
        return frame.timestamp_s if self.first_timestamp is None else self.first_timestamp

    def _predicted(self, frame) -> np.ndarray | None:
        """Largest predicted error magnitude per DOF over the coming window (mm, deg)."""
        if self.predicted is None or self.commands is None:
            return None
        if self.start_s is None:
            return np.full(6, np.nan)
        t = frame.timestamp_s - self._first(frame) - self.start_s
        ahead = (self.commands.time_s >= t) & (self.commands.time_s <= t + PREDICTION_WINDOW_S)
        if not ahead.any():
            return np.full(6, np.nan)
        return np.abs(self.predicted[ahead]).max(axis=0)

    def _error(self, frame) -> np.ndarray | None:
        """Measured platform-to-base minus commanded pose of ``frame`` (mm, deg); None without both."""
        if self.commands is None or self.base_id is None or self.platform_id is None:
            return None
        from scipy.spatial.transform import Rotation

        from metro.metrology import commanded_at

        error = np.full(6, np.nan)
        rows = [
            np.nonzero((frame.body_id == i) & frame.body_valid)[0] for i in (self.base_id, self.platform_id)
        ]
        if self.start_s is None or not all(r.size for r in rows):
            return error
        b, p = rows[0][0], rows[1][0]
        base = Rotation.from_quat(frame.body_quaternion_xyzw[b])
        rotation = base.inv() * Rotation.from_quat(frame.body_quaternion_xyzw[p])
        xyz = base.inv().apply(frame.body_position_m[p] - frame.body_position_m[b]) * 1000.0
        measured = np.r_[xyz, rotation.as_euler("xyz", degrees=True)]
        t = frame.timestamp_s - self._first(frame) - self.start_s
        error = measured - commanded_at(self.commands, np.array([t]))[0]
        error[3:] = (error[3:] + 180.0) % 360.0 - 180.0
        return error


def _check_options(options: RecordOptions) -> None:
    from metro.kinematics import StewartPlatform

    if options.base_body is not None and options.platform_body is None:
        raise MetrologyError("a base body applies with a platform body only")
    if options.robot is not None:
        StewartPlatform.from_toml(options.robot)  # refuse a bad robot before recording
    if options.commands is not None:
        _read_commands(options.commands, None)
    if options.model is not None:
        from metro.models import load_predictor

        if options.commands is None:
            raise MetrologyError("a model's live prediction needs the commanded trajectory")
        load_predictor(options.model)  # refuse a bad checkpoint before recording


def record_run(
    campaign: str | os.PathLike[str],
    run: str,
    source: str,
    options: RecordOptions = RecordOptions(),
    *,
    duration_s: float | None = None,
    frames: int | None = None,
    reconnect: bool = False,
    status_every_s: float = 2.0,
    on_status: Callable[[RecordStatus], None] | None = None,
    on_recovered: Callable[[RecordResult], None] | None = None,
    flush_s: float = 0.25,
    connect_timeout_s: float = 2.0,
    stop: threading.Event | None = None,
) -> RecordResult:
    """Record run ``run`` from ``source`` (``natnet://``, ``qtm://``) into ``campaign`` until a limit.

    Parameters
    ----------
    campaign : path-like
        Campaign HDF5 file (created when missing).
    run : str
    source : str
        ``natnet://HOST[:COMMAND_PORT][?data_port=N&multicast=GROUP]`` (OptiTrack Motive) or
        ``qtm://HOST[:PORT]`` (Qualisys QTM, through ``qtm-rt``).
    options : RecordOptions
    duration_s : float, optional
        Stop after this many seconds of recording.
    frames : int, optional
        Stop after this many frames.
    reconnect : bool
        On a lost connection, keep asking the server to connect again and resume (the gap
        is recorded as dropped frames); else commit what was kept and raise :class:`ConnectionLost`.
    status_every_s : float
        Seconds between live statuses passed to ``on_status``.
    on_status : callable, optional
        Called with a :class:`RecordStatus` every ``status_every_s`` and at once on an event.
    on_recovered : callable, optional
        Called with the result of each spool left by an earlier recording, committed first.
    flush_s : float
        Most seconds of frames held in memory (the data at risk on a crash).
    connect_timeout_s : float
        Seconds to wait for each server reply.
    stop : threading.Event, optional
        Set by the caller (a SIGINT handler) to stop as Ctrl-C does; KeyboardInterrupt works too.

    Returns
    -------
    RecordResult

    Raises
    ------
    RecordInterrupted
        On Ctrl-C, after committing what was received.
    ConnectionLost
        When the stream stops without ``reconnect``, after committing what was received.
    """
    from metro.metrology import Campaign
    from metro.metrology._campaign import _check_run_name
    from metro.metrology._stream import RecordingSpool, spool_path

    run = _check_run_name(run)
    for result in recover_recordings(campaign):
        if on_recovered is not None:
            on_recovered(result)
    store = Campaign(campaign)
    if store.exists() and not options.replace and run in store.run_names():
        raise RunExistsError(str(store.path), run)
    _check_options(options)
    with _client(source, connect_timeout_s) as client:
        client.connect()
        session = _session(source, client, run, options)
        spool = RecordingSpool.create(spool_path(campaign, run), session, flush_s=flush_s)
        live = _Live(session, options.platform_body, options)
        stopped = _receive(
            client, spool, live, duration_s, frames, reconnect, status_every_s, on_status, stop
        )
    result = commit_recording(
        campaign, spool.folder, stopped=stopped if isinstance(stopped, str) else "interrupted"
    )
    result = dataclasses.replace(result, store_latency_s=spool.latencies_s(), prediction_s=live.prediction_s)
    if stopped is KeyboardInterrupt:
        raise RecordInterrupted(result)
    if stopped == "connection lost":
        raise ConnectionLost(result, live.last_number or 0, time.monotonic() - live.last_arrival)
    return result


def _receive(
    client,
    spool,
    live: _Live,
    duration_s: float | None,
    frames: int | None,
    reconnect: bool,
    status_every_s: float,
    on_status,
    stop: threading.Event | None,
) -> str | type:
    """Receive until a limit; return why it stopped (KeyboardInterrupt for Ctrl-C); flush the spool."""
    next_status = time.monotonic() + status_every_s
    lost = False
    next_try = 0.0

    def report(event: str | None = None) -> None:
        if on_status is not None:
            on_status(live.status(event))

    try:
        while True:
            now = time.monotonic()
            if stop is not None and stop.is_set():
                return KeyboardInterrupt
            if duration_s is not None and now - live.start >= duration_s:
                return "duration"
            if frames is not None and live.frames >= frames:
                return "frames"
            got = client.receive(0.05)
            if frames is not None and live.frames + len(got) > frames:
                got = got[: frames - live.frames]
            live.add(got)
            while live.events:
                report(live.events.pop(0))
            spool.add(got)
            now = time.monotonic()
            if got and lost:
                lost = False
                spool.event("resumed", frame=int(got[0][1].frame))
                report(f"resumed at frame {got[0][1].frame}")
            elif not got and not lost and now - live.last_arrival > LOSS_AFTER_S:
                lost = True
                spool.event("connection lost", after_frame=live.last_number)
                spool.flush()
                report(
                    f"connection lost after frame {live.last_number} ({now - live.last_arrival:.1f} s "
                    "without a frame)"
                )
                if not reconnect:
                    return "connection lost"
            if lost and reconnect and now >= next_try:
                next_try = now + 1.0
                try:
                    client.connect()
                except MetrologyError:
                    pass
                else:
                    spool.event("reconnected")
            if now >= next_status:
                next_status = now + status_every_s
                report()
    except KeyboardInterrupt:
        return KeyboardInterrupt
    finally:
        spool.flush()


def start_trigger(contents, index, options: RecordOptions) -> dict[str, Any] | None:
    """Find the recording's start: explicit, or the first frame the trigger body has moved.

    Returns
    -------
    dict or None
        ``kind``, ``frame``, ``time_s`` (s from the first frame; None when the body never
        moved), ``align`` (the ``metro pose --align`` value that puts the commanded time 0
        there) and the trigger's parameters; None without a trigger.
    """
    from metro.metrology._stream import recorded_bodies

    if options.start_at_s is not None:
        at = float(options.start_at_s)
        after = np.nonzero(index.time_s >= at)[0]
        frame = int(index.frame[after[0]]) if after.size else None
        return {"kind": "explicit", "time_s": at, "frame": frame, "align": f"offset={-at:.9g}"}
    if options.start_body is None:
        return None
    body = recorded_bodies(contents, index, [options.start_body])[options.start_body]
    tracked = np.nonzero(body.tracked)[0]
    out: dict[str, Any] = {
        "kind": "body moved",
        "body": options.start_body,
        "threshold_mm": options.start_threshold_mm,
        "frame": None,
        "time_s": None,
        "align": None,
    }
    if tracked.size:
        moved = np.linalg.norm(body.poses[tracked, :3] - body.poses[tracked[0], :3], axis=1)
        beyond = np.nonzero(moved > options.start_threshold_mm)[0]
        if beyond.size:
            i = tracked[beyond[0]]
            out.update(
                frame=int(index.frame[i]),
                time_s=float(index.time_s[i]),
                align=f"offset={-float(index.time_s[i]):.9g}",
            )
    return out


def recover_recordings(campaign: str | os.PathLike[str]) -> list[RecordResult]:
    """Commit every spool a killed recording left beside ``campaign`` (each as its run); return results."""
    from metro.metrology._stream import find_spools

    return [commit_recording(campaign, folder, stopped="recovered") for folder in find_spools(campaign)]


def commit_recording(
    campaign: str | os.PathLike[str], folder: str | os.PathLike[str], *, stopped: str = "recovered"
) -> RecordResult:
    """Store a recording's spool as one run of ``campaign`` and remove the spool.

    Parameters
    ----------
    campaign : path-like
    folder : path-like
        The spool (``CAMPAIGN.record-RUN``).
    stopped : str
        Why the recording ended (recorded in the provenance).

    Returns
    -------
    RecordResult
    """
    from metro.metrology import Campaign
    from metro.metrology._stream import RecordingSpool, index_frames, recorded_bodies, recorded_targets

    spool = RecordingSpool(folder)
    contents = spool.load()
    session = contents.session
    run = session["run"]
    if contents.frame.shape[0] == 0:
        spool.remove()
        raise MetrologyError(f"{session['source']}: recording {run!r}: no frame was received; nothing stored")
    options = RecordOptions.from_dict(session.get("options", {}))
    index = index_frames(contents)
    table = recorded_targets(contents, index, markers=options.markers, bodies=options.bodies)
    commands = _read_commands(options.commands, None) if options.commands is not None else None
    posed, attrs = None, {}
    trigger = start_trigger(contents, index, options)
    align: str | float = (
        "shared-clock" if trigger is None or trigger.get("time_s") is None else -trigger["time_s"]
    )
    if trigger is not None:
        attrs["start_trigger"] = trigger
    if options.platform_body is not None:
        names = [options.platform_body] + ([options.base_body] if options.base_body else [])
        found = recorded_bodies(contents, index, names)
        posed, attrs["pose_provenance"], _, _, _ = pose_from_bodies(
            found,
            session["source"],
            run,
            BodyOptions(options.platform_body, options.base_body, align),
            commands,
        )
    if table is None and posed is None:
        raise MetrologyError(
            f"{session['source']}: recording {run!r}: no marker of the selection and no platform "
            f"body in {len(index.frame)} frame(s): nothing to store (spool kept in {spool.folder})"
        )
    robot_text = _read_text(options.robot, "robot description") if options.robot is not None else None
    if robot_text is not None:
        attrs["robot_toml"] = robot_text
    attrs["dropped_frames"] = {
        "count": index.n_dropped,
        "gaps": index.gaps,
        "duplicates": index.n_duplicates,
        "note": "frames missing from Motive's numbering; not interpolated",
    }
    attrs["recording_events"] = contents.events
    sources = [{"path": session["source"], "sha256": None, "role": "stream"}]
    sources += [
        {"path": str(path), "sha256": file_sha256(path), "role": label}
        for label, path in (("commands", options.commands), ("robot", options.robot))
        if path is not None
    ]
    parameters = {
        **options.as_dict(),
        "source": session["source"],
        "host": session.get("host"),
        "protocol": session["protocol"],
        "server": session["server"],
        "frame_rate_hz": session.get("frame_rate_hz"),
        "first_frame": int(index.frame[0]),
        "last_frame": int(index.frame[-1]),
        "time_origin_instrument_s": index.time_origin_s,
        "time_note": "time_s = Motive frame timestamp - time_origin_instrument_s",
        "started_utc": session.get("started_utc"),
        "stopped": stopped,
        "chunks": contents.n_chunks,
    }
    if posed is not None:
        parameters["pose_kind"] = posed.poses.parameters["pose_kind"]
    fmt = "qtm-rt" if str(session["source"]).startswith("qtm://") else "natnet"
    measurement = RunMeasurement(
        run=run,
        targets=table,
        commands=commands,
        pose=posed,
        provenance=run_provenance(sources, fmt, parameters),
        attrs=attrs,
    )
    store = Campaign(campaign)
    campaign_meta, defaults = campaign_defaults(store, None, robot_text, None, None)
    write_measurement(store, measurement, campaign_meta, defaults, replace=options.replace)
    spool.remove()
    return RecordResult(
        campaign=store.path,
        run=run,
        source=session["source"],
        protocol=session["protocol"],
        n_frames=int(index.frame.shape[0]),
        first_frame=int(index.frame[0]),
        last_frame=int(index.frame[-1]),
        n_dropped=index.n_dropped,
        gaps=index.gaps,
        n_duplicates=index.n_duplicates,
        n_targets=0 if table is None else len(table.target_ids),
        n_rows=0 if table is None else len(table),
        parts=measurement.parts,
        stopped=stopped,
        duration_s=float(index.time_s[-1]),
        events=contents.events,
        pose=posed,
        start=trigger,
    )
