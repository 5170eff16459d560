"""Qualisys Track Manager's real-time stream through ``qtm-rt`` (Qualisys' own Python SDK).

:class:`QtmClient` has the interface of :class:`NatNetClient` (``connect``, ``receive``,
``describe``), so a recording does not care which system streams. ``qtm-rt`` is asyncio
based: its event loop runs in a background thread and hands each data packet over as a
:class:`NatNetFrame`-shaped record (lengths converted from QTM's mm to m, so that the spool
holds one unit; 6DOF rotation matrices, which QTM sends column by column, as quaternions).
3D markers are QTM's labelled trajectories in the order of its 3D parameters (a marker not
seen in a frame comes as NaN and is left out); 6DOF bodies are those of its 6D parameters
(not tracked: NaN position).
"""

from __future__ import annotations

import asyncio
import queue
import threading
import time
import urllib.parse
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._exceptions import MetrologyError
from ._natnet import ModelDefinitions, NatNetFrame, RigidBodyDescription

DEFAULT_PORT = 22223  # QTM's little-endian RT port
RT_VERSION = "1.25"


@dataclass(frozen=True)
class QtmAddress:
    """``qtm://HOST[:PORT]``."""

    host: str
    port: int = DEFAULT_PORT

    @classmethod
    def from_url(cls, url: str) -> QtmAddress:
        """Parse ``qtm://HOST[:PORT]`` (default port 22223, QTM's little-endian RT port)."""
        parts = urllib.parse.urlsplit(url)
        if parts.scheme != "qtm" or not parts.hostname:
            raise MetrologyError(f"{url}: not a QTM source (qtm://HOST[:PORT])")
        try:
            port = parts.port or DEFAULT_PORT
        except ValueError:
            raise MetrologyError(f"{url}: the port is not a number from 1 to 65535") from None
        if parts.query:
            raise MetrologyError(f"{url}: a QTM source takes no parameters")
        return cls(parts.hostname, port)

    @property
    def url(self) -> str:
        return f"qtm://{self.host}:{self.port}"


def parse_parameters(xml: str) -> tuple[float | None, list[str], list[str]]:
    """Frequency (Hz), 3D labels and 6DOF body names from QTM's parameter XML."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise MetrologyError(f"QTM parameters: not XML ({exc})") from None
    frequency = root.findtext("General/Frequency")
    labels = [label.findtext("Name", "") for label in root.findall("The_3D/Label")]
    six = root.find("The_6D")
    bodies: list[str] = []
    if six is not None:
        bodies = [b.findtext("Name", "") for b in six.findall("Body")] or [
            n.text or "" for n in six.findall("Name")
        ]
    return (float(frequency) if frequency else None), labels, bodies


def frame_from_packet(packet: Any) -> NatNetFrame:
    """Convert a ``qtm_rt.QRTPacket`` with 3D-residual and 6D-residual components as a frame record (m)."""
    from scipy.spatial.transform import Rotation

    markers = packet.get_3d_markers_residual()
    _, points = markers if markers is not None else (None, [])
    xyz = np.array([[p.x, p.y, p.z] for p in points], dtype=float).reshape(-1, 3)
    residual = np.array([p.residual for p in points], dtype=float)
    seen = np.isfinite(xyz).all(axis=1)
    ids = np.nonzero(seen)[0]
    bodies = packet.get_6d_residual()
    _, rows = bodies if bodies is not None else (None, [])
    n = len(rows)
    position = np.array([[r[0].x, r[0].y, r[0].z] for r in rows], dtype=float).reshape(n, 3)
    matrices = np.array([r[1].matrix for r in rows], dtype=float).reshape(n, 3, 3).transpose(0, 2, 1)
    error = np.array([r[2].residual for r in rows], dtype=float)
    valid = np.isfinite(position).all(axis=1) & np.isfinite(matrices).all(axis=(1, 2))
    quat = np.full((n, 4), np.nan)
    if valid.any():
        quat[valid] = Rotation.from_matrix(matrices[valid]).as_quat()
    return NatNetFrame(
        frame=int(packet.framenumber),
        timestamp_s=packet.timestamp * 1e-6,
        timecode=(0, 0),
        stamp_camera_mid_exposure=0,
        stamp_data_received=0,
        stamp_transmit=0,
        marker_sets={},
        unlabeled_m=np.empty((0, 3)),
        body_id=np.arange(n, dtype=np.int64),
        body_position_m=position * 1e-3,
        body_quaternion_xyzw=quat,
        body_error_m=error * 1e-3,
        body_valid=valid,
        labeled_id=ids.astype(np.int64),
        labeled_m=xyz[seen] * 1e-3,
        labeled_size_m=np.full(ids.shape[0], np.nan),
        labeled_residual_m=residual[seen] * 1e-3,
        labeled_params=np.zeros(ids.shape[0], dtype=np.int64),
        params=0,
    )


class QtmClient:
    """A connection to one QTM, streaming 3D markers (with residuals) and 6DOF bodies.

    Parameters
    ----------
    address : QtmAddress
    timeout_s : float
        How long :meth:`connect` waits for each reply.
    """

    def __init__(self, address: QtmAddress, timeout_s: float = 2.0) -> None:
        self.address = address
        self.timeout_s = timeout_s
        self.qtm_version: str | None = None
        self.frame_rate_hz: float | None = None
        self.models = ModelDefinitions()
        self._labels: list[str] = []
        self._frames: queue.Queue = queue.Queue()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._connection = None

    def __enter__(self) -> QtmClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _run(self, ready: queue.Queue) -> None:
        import qtm_rt

        loop = asyncio.new_event_loop()
        self._loop = loop

        async def start() -> None:
            connection = await qtm_rt.connect(
                self.address.host, self.address.port, version=RT_VERSION, timeout=self.timeout_s
            )
            if connection is None:
                raise MetrologyError(
                    f"{self.address.url}: no QTM RT server answered within {self.timeout_s:g} s "
                    "(is QTM running with real-time output on, and the address and port right?)"
                )
            self._connection = connection
            version = await connection.qtm_version()
            xml = await connection.get_parameters(parameters=["general", "3d", "6d"])
            frequency, labels, bodies = parse_parameters(xml.decode("utf-8", "replace"))

            def on_packet(packet) -> None:
                self._frames.put((time.time(), frame_from_packet(packet)))

            await connection.stream_frames(components=["3dres", "6dres"], on_packet=on_packet)
            ready.put((version.decode("utf-8", "replace"), frequency, labels, bodies))

        try:
            loop.run_until_complete(start())
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            ready.put(exc)
            loop.close()
            return
        loop.run_forever()
        loop.close()

    def connect(self) -> dict[str, Any]:
        """Connect (again), read the QTM version and 3D/6D parameters, start streaming."""
        self.close()
        ready: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, args=(ready,), daemon=True)
        self._thread.start()
        try:
            answer = ready.get(timeout=4 * self.timeout_s + 1)
        except queue.Empty:
            raise MetrologyError(
                f"{self.address.url}: QTM did not start streaming within {4 * self.timeout_s + 1:g} s"
            ) from None
        if isinstance(answer, BaseException):
            if isinstance(answer, MetrologyError):
                raise answer
            raise MetrologyError(f"{self.address.url}: QTM RT: {answer}") from None
        self.qtm_version, self.frame_rate_hz, self._labels, bodies = answer
        self.models = ModelDefinitions(
            rigid_bodies=[
                RigidBodyDescription(name, i, -1, (0.0, 0.0, 0.0), np.empty((0, 3)))
                for i, name in enumerate(bodies)
            ]
        )
        return self.describe()

    def describe(self) -> dict[str, Any]:
        """Return the session facts a recording stores (protocol, server, rate, models)."""
        return {
            "protocol": f"QTM RT {RT_VERSION}",
            "server": {"application": "Qualisys Track Manager", "version": self.qtm_version},
            "frame_rate_hz": self.frame_rate_hz,
            "models": {
                "bodies": {str(b.id): b.name for b in self.models.rigid_bodies},
                "marker_labels": list(self._labels),
                "marker_sets": {},
            },
            "length_unit": "mm",
        }

    def receive(self, timeout_s: float) -> list[tuple[float, NatNetFrame]]:
        """Frames that arrived within ``timeout_s`` (all already waiting, else the first to come)."""
        out = []
        try:
            out.append(self._frames.get(timeout=timeout_s))
            while True:
                out.append(self._frames.get_nowait())
        except queue.Empty:
            pass
        return out

    def close(self) -> None:
        """Stop streaming and disconnect."""
        loop, thread, connection = self._loop, self._thread, self._connection
        self._loop = self._thread = self._connection = None
        if loop is not None and thread is not None:
            if connection is not None and connection.has_transport() and loop.is_running():
                loop.call_soon_threadsafe(connection.disconnect)
            if loop.is_running():
                loop.call_soon_threadsafe(loop.stop)
            thread.join(5)
