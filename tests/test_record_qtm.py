"""`metro record qtm://` through qtm-rt against a fake QTM RT server written from the RT protocol.

The server speaks the RT protocol over TCP on 127.0.0.1 (little endian, as on QTM's port
22223): every packet is ``<size u32, including this 8-byte header><type u32><body>``; type 1
commands and replies (NUL-terminated text), 2 XML, 3 data. A data packet is ``<timestamp
i64 µs><frame u32><component count u32>`` then components ``<size u32><type u32>...``:
3D with residuals (type 9: count u32, 2D drop rate u16, out-of-sync rate u16, then x y z
residual f32 per label, NaN when not seen) and 6DOF with residuals (type 11: count i32, two
u16, then x y z f32, the rotation matrix as 9 f32 column by column, residual f32 per body).
"""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from metro import workflows
from metro.metrology import Campaign, MetrologyError

# private on purpose: QTM protocol parsing against captured replies; metro record reaches it only over a
# live socket
from metro.metrology._stream import QtmAddress, parse_parameters

LABELS = ["base1", "base2", "plat1", "plat2"]
BODIES = ["Base", "Platform"]
XML = f"""<QTM_Parameters_Ver_1.25>
<General><Frequency>200</Frequency></General>
<The_3D><AxisUpwards>+Z</AxisUpwards><Labels>{len(LABELS)}</Labels>
{"".join(f"<Label><Name>{n}</Name><RGBColor>255</RGBColor></Label>" for n in LABELS)}</The_3D>
<The_6D><Bodies>{len(BODIES)}</Bodies>
{"".join(f'<Body><Name>{n}</Name><Color R="1" G="2" B="3"/></Body>' for n in BODIES)}</The_6D>
</QTM_Parameters_Ver_1.25>"""


def _frames(n: int) -> list[dict]:
    """Frames numbered from 500: marker plat2 hidden in frames 510-519, Platform lost in 530-534."""
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        markers = np.c_[rng.uniform(-800, 800, (4, 3)), rng.uniform(0.1, 0.9, 4)].astype(np.float32)
        if 10 <= i < 20:
            markers[3] = np.nan
        rotations = Rotation.from_euler("xyz", rng.uniform(-30, 30, (2, 3)), degrees=True).as_matrix()
        bodies = [
            (
                rng.uniform(-500, 500, 3).astype(np.float32),
                rotations[b].astype(np.float32),
                np.float32(rng.uniform(0.2, 0.6)),
            )
            for b in range(2)
        ]
        if 30 <= i < 35:
            bodies[1] = (
                np.full(3, np.nan, np.float32),
                np.full((3, 3), np.nan, np.float32),
                np.float32(np.nan),
            )
        out.append(
            {"frame": 500 + i, "timestamp_us": 1_000_000 + 5000 * i, "markers": markers, "bodies": bodies}
        )
    return out


def _packet(kind: int, body: bytes) -> bytes:
    return struct.pack("<II", 8 + len(body), kind) + body


def _data_packet(frame: dict) -> bytes:
    three = struct.pack("<Ihh", len(frame["markers"]), 0, 0) + frame["markers"].tobytes()
    six = struct.pack("<ihh", len(frame["bodies"]), 0, 0)
    for position, matrix, residual in frame["bodies"]:
        six += (
            struct.pack("<3f", *position)
            + struct.pack("<9f", *matrix.T.reshape(-1))
            + struct.pack("<f", residual)
        )
    components = struct.pack("<II", 8 + len(three), 9) + three + struct.pack("<II", 8 + len(six), 11) + six
    return _packet(3, struct.pack("<qII", frame["timestamp_us"], frame["frame"], 2) + components)


class FakeQtm:
    """One client at a time on 127.0.0.1; ``drop_connection_after``: close after that many frames."""

    def __init__(self, frames: list[dict], rate_hz: float = 400.0, drop_connection_after: int | None = None):
        self.frames, self.rate_hz, self.drop_after = frames, rate_hz, drop_connection_after
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(2)
        self.listener.settimeout(0.1)
        self.port = self.listener.getsockname()[1]
        self.commands: list[str] = []
        self.sent: list[int] = []
        self.sent_at: list[float] = []
        self.next_frame = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    @property
    def url(self) -> str:
        return f"qtm://127.0.0.1:{self.port}"

    def __enter__(self) -> FakeQtm:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)
        self.listener.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.listener.accept()
            except (TimeoutError, OSError):
                continue
            with conn:
                self._session(conn)

    def _session(self, conn: socket.socket) -> None:
        conn.settimeout(0.01)
        conn.sendall(_packet(1, b"QTM RT Interface connected\0"))
        buffer, streaming, period, start, sent_here = b"", False, 1.0 / self.rate_hz, 0.0, 0
        while not self._stop.is_set():
            try:
                chunk = conn.recv(65536)
                if not chunk:
                    return
                buffer += chunk
            except TimeoutError:
                pass
            except OSError:
                return
            while len(buffer) >= 8 and len(buffer) >= struct.unpack_from("<I", buffer)[0]:
                size, kind = struct.unpack_from("<II", buffer)
                text = buffer[8:size].rstrip(b"\0").decode().lower()
                buffer = buffer[size:]
                self.commands.append(text)
                if text.startswith("version "):
                    conn.sendall(_packet(1, f"Version set to {text.split()[1]}\0".encode()))
                elif text == "qtmversion":
                    conn.sendall(_packet(1, b"QTM Version is 2023.3 (build 10000)\0"))
                elif text.startswith("getparameters"):
                    conn.sendall(_packet(2, XML.encode() + b"\0"))
                elif text.startswith("streamframes allframes"):
                    streaming, start = True, time.perf_counter()
                elif text == "streamframes stop":
                    streaming = False
                else:
                    conn.sendall(_packet(0, b"Parse error\0"))
            while (
                streaming
                and self.next_frame < len(self.frames)
                and time.perf_counter() >= start + sent_here * period
            ):
                if self.drop_after is not None and len(self.sent) >= self.drop_after:
                    self.drop_after = None
                    return  # the connection breaks
                self.sent_at.append(time.time())
                conn.sendall(_data_packet(self.frames[self.next_frame]))
                self.sent.append(self.next_frame)
                self.next_frame += 1
                sent_here += 1


def test_parameters_and_urls():
    frequency, labels, bodies = parse_parameters(XML)
    assert (frequency, labels, bodies) == (200.0, LABELS, BODIES)
    assert QtmAddress.from_url("qtm://10.0.0.9") == QtmAddress("10.0.0.9", 22223)
    with pytest.raises(MetrologyError, match="takes no parameters"):
        QtmAddress.from_url("qtm://h?x=1")


def _check(campaign, run: str, frames: list[dict], sent: list[int]) -> None:
    data = Campaign(campaign).read_run(run)
    expected = [frames[i] for i in sent]
    rows = []
    for f in expected:
        for k, name in enumerate(LABELS):
            if np.isfinite(f["markers"][k, 0]):
                rows.append(
                    (
                        f["frame"],
                        (f["timestamp_us"] - expected[0]["timestamp_us"]) * 1e-6,
                        name,
                        *f["markers"][k, :3].astype(float),
                    )
                )
    table = data.targets.data.sort_values(["frame", "target_id"])
    rows.sort(key=lambda r: (r[0], r[2]))
    assert list(zip(table["frame"], table["target_id"], strict=True)) == [(r[0], r[2]) for r in rows]
    np.testing.assert_allclose(table["time_s"], [r[1] for r in rows], atol=1e-9)
    np.testing.assert_allclose(table[["x_mm", "y_mm", "z_mm"]].to_numpy(), [r[3:] for r in rows], rtol=1e-12)
    poses = data.poses  # Platform relative to Base
    assert poses.frame.tolist() == [f["frame"] for f in expected]
    for i, f in enumerate(expected):
        (pb, rb, _), (pp, rp, _) = f["bodies"]
        if not np.isfinite(pp).all():
            assert np.isnan(poses.poses[i]).all()
            assert poses.flags[i] != 0
            continue
        base2inst = np.eye(4)
        base2inst[:3, :3], base2inst[:3, 3] = rb.astype(float), pb.astype(float)
        plat2inst = np.eye(4)
        plat2inst[:3, :3], plat2inst[:3, 3] = rp.astype(float), pp.astype(float)
        plat2base = np.linalg.inv(base2inst) @ plat2inst
        np.testing.assert_allclose(poses.poses[i, :3], plat2base[:3, 3], atol=1e-4)
        # float32 matrices are orthonormal to ~1e-7; the pose maths re-orthonormalise
        np.testing.assert_allclose(
            poses.poses[i, 3:],
            Rotation.from_matrix(plat2base[:3, :3]).as_euler("xyz", degrees=True),
            atol=1e-4,
        )


def test_record_from_qtm_through_qtm_rt(tmp_path):
    campaign = tmp_path / "lab.h5"
    frames = _frames(120)
    with FakeQtm(frames) as server:
        result = workflows.record_run(
            campaign,
            "qtm",
            server.url,
            workflows.RecordOptions(platform_body="Platform", base_body="Base"),
            frames=120,
        )
        commands = list(server.commands)
    assert commands[0] == "version 1.25"
    assert "streamframes allframes 3dres 6dres" in commands
    assert (result.n_frames, result.first_frame, result.last_frame, result.n_dropped) == (120, 500, 619, 0)
    assert result.protocol == "QTM RT 1.25"
    assert result.parts == ["targets", "poses"]
    _check(campaign, "qtm", frames, list(range(120)))
    attrs = Campaign(campaign).read_run("qtm").attrs
    assert attrs["provenance"]["format"] == "qtm-rt"
    assert attrs["provenance"]["parameters"]["server"]["version"] == "QTM Version is 2023.3 (build 10000)"
    assert attrs["provenance"]["parameters"]["frame_rate_hz"] == 200.0


def test_qtm_lost_connection_and_reconnect(tmp_path):
    campaign = tmp_path / "lab.h5"
    frames = _frames(200)
    with FakeQtm(frames, rate_hz=300, drop_connection_after=60) as server:
        result = workflows.record_run(
            campaign,
            "qtm",
            server.url,
            workflows.RecordOptions(platform_body="Platform", base_body="Base"),
            reconnect=True,
            frames=150,
        )
        sent = list(server.sent)
    kinds = [e["event"] for e in result.events]
    assert kinds[0] == "connection lost"
    assert "reconnected" in kinds
    assert "resumed" in kinds
    assert result.n_frames == 150
    assert sent[:150] == list(range(150))
    _check(campaign, "qtm", frames, sent[:150])
