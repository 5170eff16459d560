"""A loopback NatNet server for the tests and the benchmark: answers like Motive, sends given frames.

It answers the connect request with a server-info packet, ``FrameRate`` with a response,
the model-definition request with a model-definition packet (the real packets of a Motive
2.1 session in the tests), and sends frame packets by unicast to 127.0.0.1:DATA_PORT at a
chosen rate, optionally leaving some out (dropped frames) or going silent for a while
(a lost connection). Written from the NatNet packet layout; only 127.0.0.1.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Sequence
from pathlib import Path

NATNET = Path("/work/shared/real-data/natnet")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def read_pcapng_udp(path: Path) -> list[tuple[int, str, int, str, int, bytes]]:
    """UDP datagrams of a pcapng capture (Ethernet, IPv4): (time µs, src, sport, dst, dport, payload).

    A small reader of the pcapng block structure (section header, interface description,
    enhanced packet blocks), little-endian as this capture is.
    """
    data = path.read_bytes()
    out, offset = [], 0
    while offset < len(data):
        block_type, length = struct.unpack_from("<II", data, offset)
        if block_type == 6:  # enhanced packet block
            _, high, low, captured, _ = struct.unpack_from("<IIIII", data, offset + 8)
            packet = data[offset + 28 : offset + 28 + captured]
            if struct.unpack_from("!H", packet, 12)[0] == 0x0800 and packet[23] == 17:
                ihl = (packet[14] & 15) * 4
                sport, dport, ulen = struct.unpack_from("!HHH", packet, 14 + ihl)
                src = ".".join(map(str, packet[26:30]))
                dst = ".".join(map(str, packet[30:34]))
                out.append(
                    (
                        (high << 32) | low,
                        src,
                        sport,
                        dst,
                        dport,
                        bytes(packet[14 + ihl + 8 : 14 + ihl + ulen]),
                    )
                )
        offset += length
    return out


class ReplayServer:
    """Motive stand-in on 127.0.0.1.

    Parameters
    ----------
    server_info, model_definitions : bytes
        Whole datagrams (header included) sent as replies.
    frames : sequence of bytes
        Frame datagrams sent in order after the model definitions were asked for.
    data_port : int
        Where the frames go (127.0.0.1).
    rate_hz : float
    frame_rate_reply : bytes or None
        Reply to ``FrameRate`` (None: answered as unrecognised).
    drop : set of int
        Indices into ``frames`` not sent.
    multicast : str or None
        Send the frames to this multicast group (through 127.0.0.1) instead of unicast.
    silence : (int, float) or None
        After sending frame index i, send nothing for s seconds (frames due then are not sent).
    stop_after : int or None
        Stop sending after that many frames (the connection is lost for good).
    """

    def __init__(
        self,
        server_info: bytes,
        model_definitions: bytes,
        frames: Sequence[bytes],
        data_port: int,
        *,
        rate_hz: float = 500.0,
        frame_rate_reply: bytes | None = None,
        drop: set[int] = frozenset(),
        silence: tuple[int, float] | None = None,
        stop_after: int | None = None,
        loop: bool = False,
        multicast: str | None = None,
    ) -> None:
        self.server_info, self.model_definitions = server_info, model_definitions
        self.frames, self.data_port, self.rate_hz = list(frames), data_port, rate_hz
        self.frame_rate_reply, self.drop, self.silence = frame_rate_reply, set(drop), silence
        self.stop_after, self.loop = stop_after, loop
        self.multicast = multicast  # send the frames to this group through the loopback interface
        self.command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.command.bind(("127.0.0.1", 0))
        self.command.settimeout(0.05)
        self.port = self.command.getsockname()[1]
        self.sent: list[int] = []  # indices of the frames sent
        self.sent_at: list[float] = []  # time.time() just before each send
        self.connects = 0
        self._go = threading.Event()
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._answer, daemon=True),
            threading.Thread(target=self._stream, daemon=True),
        ]

    @property
    def url(self) -> str:
        if self.multicast is not None:
            return (
                f"natnet://127.0.0.1:{self.port}?multicast={self.multicast}&data_port={self.data_port}"
                "&interface=127.0.0.1"
            )
        return f"natnet://127.0.0.1:{self.port}?data_port={self.data_port}"

    def __enter__(self) -> ReplayServer:
        for thread in self._threads:
            thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(5)
        self.command.close()

    def _answer(self) -> None:
        while not self._stop.is_set():
            try:
                data, peer = self.command.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            message_id = struct.unpack_from("<H", data)[0]
            if message_id == 0:
                self.connects += 1
                self.command.sendto(self.server_info, peer)
            elif message_id == 2:
                text = data[4:].split(b"\0", 1)[0]
                if text == b"FrameRate" and self.frame_rate_reply is not None:
                    self.command.sendto(self.frame_rate_reply, peer)
                else:
                    self.command.sendto(struct.pack("<HH", 100, 0), peer)
            elif message_id == 4:
                self.command.sendto(self.model_definitions, peer)
                self._go.set()

    def _stream(self) -> None:
        if not self._go.wait(10):
            return
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            if self.multicast is not None:
                out.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
                out.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            target = (self.multicast or "127.0.0.1", self.data_port)
            period, start, i = 1.0 / self.rate_hz, time.perf_counter(), 0
            while not self._stop.is_set() and (i < len(self.frames) or self.loop):
                due = start + i * period
                wait = due - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                k = i % len(self.frames)
                quiet = (
                    self.silence is not None
                    and self.silence[0] < i
                    and due < start + (self.silence[0] + 1) * period + self.silence[1]
                )
                if self.stop_after is not None and len(self.sent) >= self.stop_after:
                    quiet = True
                if k not in self.drop and not quiet:
                    self.sent_at.append(time.time())
                    out.sendto(self.frames[k], target)
                    self.sent.append(i)
                i += 1


def capture_session() -> dict[str, object]:
    """The real session of ``traffic.pcapng``: server info, frame-rate reply, model definitions, frames."""
    found: dict[str, object] = {"frames": []}
    for _, _src, _sport, _, _dport, payload in read_pcapng_udp(NATNET / "traffic.pcapng"):
        message_id = struct.unpack_from("<H", payload)[0]
        if message_id == 1 and "server_info" not in found:
            found["server_info"] = payload
        elif message_id == 3 and len(payload) == 8 and "frame_rate" not in found:
            found["frame_rate"] = payload  # the reply to FrameRate (float32 120.0)
        elif message_id == 5:
            found["model_definitions"] = payload
        elif message_id == 7:
            found["frames"].append(payload)
    return found


def _packet(message_id: int, payload: bytes) -> bytes:
    return struct.pack("<HH", message_id, len(payload)) + payload


def synthetic_session(
    n_frames: int, rate_hz: float, bodies: int = 2, markers_per_body: int = 4
) -> dict[str, object]:
    """A NatNet 3.0 session built from the packet layout: ``bodies`` rigid bodies moving slowly.

    Bodies ``Body1``, ``Body2`` ... (ids 1, 2 ...), each with ``markers_per_body`` labelled
    markers, still for 0.1 s and then moving at 10 mm/s along x; frames numbered from 1000,
    Motive timestamps ``i / rate_hz``.
    """
    info = b"Motive".ljust(256, b"\0") + bytes((3, 0, 0, 0)) + bytes((3, 0, 0, 0))
    info += struct.pack("<QHB4s", 10_000_000, 1511, 1, bytes((239, 255, 42, 99)))
    models = [struct.pack("<i", 2 * bodies)]
    for b in range(1, bodies + 1):
        offsets = [(0.05 * k, 0.02 * b, -0.01 * k) for k in range(markers_per_body)]
        models.append(
            struct.pack("<i", 1)
            + f"Body{b}".encode()
            + b"\0"
            + struct.pack("<ii3fi", b, -1, 0.0, 0.0, 0.0, markers_per_body)
            + b"".join(struct.pack("<3f", *o) for o in offsets)
            + struct.pack(f"<{markers_per_body}i", *([0] * markers_per_body))
        )
        models.append(
            struct.pack("<i", 0)
            + f"Body{b}".encode()
            + b"\0"
            + struct.pack("<i", markers_per_body)
            + b"".join(f"Marker{k}".encode() + b"\0" for k in range(1, markers_per_body + 1))
        )
    frames = []
    for i in range(n_frames):
        t = i / rate_hz
        parts = [struct.pack("<iii", 1000 + i, 0, 0), struct.pack("<i", bodies)]
        labeled = []
        for b in range(1, bodies + 1):
            x, y, z = 0.1 * b + 0.01 * max(t - 0.1, 0.0), 1.0, -0.5  # still for 0.1 s, then 10 mm/s in x
            parts.append(struct.pack("<i3f4ffh", b, x, y, z, 0.0, 0.0, 0.0, 1.0, 0.0003, 1))
            labeled += [
                struct.pack("<i3ffhf", b << 16 | k, x + 0.05 * k, y, z, 0.014, 10, 0.0002)
                for k in range(1, markers_per_body + 1)
            ]
        parts += [
            struct.pack("<i", 0),
            struct.pack("<i", len(labeled)),
            *labeled,
            struct.pack("<ii", 0, 0),
            struct.pack("<IIdQQQ", 0, 0, t, i, i, i),
            struct.pack("<hi", 0, 0),
        ]
        frames.append(_packet(7, b"".join(parts)))
    return {
        "server_info": _packet(1, info),
        "model_definitions": _packet(5, b"".join(models)),
        "frame_rate": _packet(3, struct.pack("<f", rate_hz)),
        "frames": frames,
    }
