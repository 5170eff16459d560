"""NatNet 3.x / 4.x packet decoding (OptiTrack Motive's streaming protocol), written from its packet layout.

Every NatNet UDP payload is ``<message id u16><payload size u16><payload>``, little-endian.
The layout of a payload depends on the NatNet version the server announces in its
server-info reply (:func:`decode_server_info`); :func:`decode_model_definitions` and
:func:`decode_frame` take that version. Lengths are SI as Motive streams them (metres);
conversion to the project's mm happens where a frame is stored. NatNet 4.1 added a byte
size after each count; it is read and checked. Versions before 3.0 are refused.

The PyPI clients were measured before writing this (see ``docs/record.md``): ``natnet``
0.3.0 decodes the real 3.0 packets but reads ``uint64`` with the native ``"L"`` code (4
bytes on Windows) and takes ~0.36 ms per frame; ``natnetsdk`` is OptiTrack's sample
client re-uploaded by a third party and prints every frame.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

from .._exceptions import MetrologyError

#: message ids of the NatNet protocol
NAT_CONNECT, NAT_SERVERINFO, NAT_REQUEST, NAT_RESPONSE = 0, 1, 2, 3
NAT_REQUEST_MODELDEF, NAT_MODELDEF, NAT_REQUEST_FRAMEOFDATA, NAT_FRAMEOFDATA = 4, 5, 6, 7
NAT_MESSAGESTRING, NAT_DISCONNECT, NAT_KEEPALIVE = 8, 9, 10
NAT_ECHOREQUEST, NAT_ECHORESPONSE, NAT_DISCOVERY, NAT_UNRECOGNIZED_REQUEST = 12, 13, 14, 100

#: Motive's default ports and multicast group
DEFAULT_COMMAND_PORT, DEFAULT_DATA_PORT, DEFAULT_MULTICAST = 1510, 1511, "239.255.42.99"

_HEADER = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_COUNT_SIZE = struct.Struct("<ii")
_U16 = struct.Struct("<H")
_RIGID = struct.Struct("<i3f4ffh")  # id, x y z, qx qy qz qw, mean error, params
_SUFFIX = struct.Struct("<IIdQQQ")  # timecode, subframe, timestamp, 3 hi-res stamps
_SUFFIX_41 = struct.Struct("<II")  # precision timestamp s, fraction (4.1+)
_LABELED = np.dtype(
    [("id", "<i4"), ("xyz", "<f4", (3,)), ("size", "<f4"), ("params", "<i2"), ("residual", "<f4")]
)  # 26 bytes, packed
_XYZ = np.dtype(("<f4", (3,)))


def split_packet(data: bytes) -> tuple[int, memoryview]:
    """Return the message id and the payload of one NatNet datagram.

    Raises
    ------
    MetrologyError
        When the datagram is shorter than its header says.
    """
    if len(data) < 4:
        raise MetrologyError(f"NatNet packet of {len(data)} byte(s): shorter than its 4-byte header")
    message_id, size = _HEADER.unpack_from(data)
    if len(data) < 4 + size:
        raise MetrologyError(
            f"NatNet packet (message {message_id}): {len(data) - 4} payload byte(s), header says {size}"
        )
    return message_id, memoryview(data)[4 : 4 + size]


def encode_packet(message_id: int, payload: bytes = b"") -> bytes:
    """Return one NatNet datagram (header + payload)."""
    return _HEADER.pack(message_id, len(payload)) + payload


def connect_request(client: str = "metro", version: tuple[int, int, int, int] = (4, 1, 0, 0)) -> bytes:
    """Return the connect request (message 0): client name (256 bytes), client and NatNet version."""
    name = client.encode("utf-8")[:255].ljust(256, b"\0")
    return encode_packet(NAT_CONNECT, name + bytes(version) + bytes(version))


@dataclass(frozen=True)
class ServerInfo:
    """The server-info reply (message 1).

    Attributes
    ----------
    application : str
        ``"Motive"``.
    application_version, natnet_version : tuple of int
        Four numbers each; the NatNet version decides the packet layout.
    clock_frequency_hz : int or None
        Frequency of the server's high-resolution clock (the unit of the frame stamps).
    data_port : int or None
    multicast : bool or None
    multicast_address : str or None
    """

    application: str
    application_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_frequency_hz: int | None = None
    data_port: int | None = None
    multicast: bool | None = None
    multicast_address: str | None = None

    @property
    def protocol(self) -> str:
        """``"NatNet 3.0.0.0"``."""
        return "NatNet " + ".".join(map(str, self.natnet_version))


def _cstring(buf: memoryview, offset: int, where: str) -> tuple[str, int]:
    raw = bytes(buf[offset : offset + 4096]) if len(buf) - offset > 4096 else bytes(buf[offset:])
    end = raw.find(b"\0")
    if end < 0:
        raise MetrologyError(f"{where}: unterminated string at byte {offset}")
    return raw[:end].decode("utf-8", "replace"), offset + end + 1


def decode_server_info(payload: bytes | memoryview) -> ServerInfo:
    """Decode a server-info payload: name[256], app version[4], NatNet version[4], clock, connection.

    Returns
    -------
    ServerInfo
    """
    buf = memoryview(payload)
    if len(buf) < 264:
        raise MetrologyError(f"NatNet server info: {len(buf)} byte(s), expected at least 264")
    name = bytes(buf[:256]).split(b"\0", 1)[0].decode("utf-8", "replace")
    app, natnet = tuple(buf[256:260]), tuple(buf[260:264])
    clock = port = multicast = group = None
    if len(buf) >= 279:  # NatNet 3+: hi-res clock frequency and the connection info
        clock = struct.unpack_from("<Q", buf, 264)[0]
        port, flag = struct.unpack_from("<HB", buf, 272)
        multicast, group = bool(flag), ".".join(str(b) for b in buf[275:279])
    return ServerInfo(name, app, natnet, clock, port, multicast, group)


def _check_version(version: tuple[int, ...]) -> tuple[int, int]:
    major_minor = (int(version[0]), int(version[1]))
    if major_minor < (3, 0):
        raise MetrologyError(
            f"NatNet {'.'.join(map(str, version))}: only NatNet 3.0 and later are decoded "
            "(Motive 2.0 and later stream it)"
        )
    return major_minor


@dataclass(frozen=True)
class RigidBodyDescription:
    """A rigid body of the model definitions (lengths in m)."""

    name: str
    id: int
    parent_id: int
    offset_m: tuple[float, float, float]
    marker_positions_m: np.ndarray  # (n, 3)
    marker_labels: tuple[int, ...] = ()
    marker_names: tuple[str, ...] = ()


@dataclass(frozen=True)
class ModelDefinitions:
    """The model definitions (message 5): marker sets, rigid bodies, skeletons.

    Attributes
    ----------
    marker_sets : dict of str to tuple of str
        Marker set name -> marker names.
    rigid_bodies : list of RigidBodyDescription
        Those of skeletons included (bones), after the stand-alone ones.
    skeletons : dict of str to list of int
        Skeleton name -> its bones' rigid body ids.
    other : list of int
        Description types not used by metro (force plates, devices, cameras, assets).
    """

    marker_sets: dict[str, tuple[str, ...]] = field(default_factory=dict)
    rigid_bodies: list[RigidBodyDescription] = field(default_factory=list)
    skeletons: dict[str, list[int]] = field(default_factory=dict)
    other: list[int] = field(default_factory=list)

    def body_names(self) -> dict[int, str]:
        """Rigid body id -> name."""
        return {b.id: b.name for b in self.rigid_bodies}


def _rigid_description(
    buf: memoryview, off: int, version: tuple[int, int], where: str
) -> tuple[RigidBodyDescription, int]:
    name, off = _cstring(buf, off, where)
    body_id, parent = struct.unpack_from("<ii", buf, off)
    offset = struct.unpack_from("<3f", buf, off + 8)
    off += 20
    if version >= (4, 2):  # rotation offset
        off += 16
    n = _I32.unpack_from(buf, off)[0]
    off += 4
    positions = np.frombuffer(buf, _XYZ, n, off).astype(float).reshape(n, 3)
    off += 12 * n
    labels = struct.unpack_from(f"<{n}i", buf, off)
    off += 4 * n
    names: list[str] = []
    if version >= (4, 0):
        for _ in range(n):
            text, off = _cstring(buf, off, where)
            names.append(text)
    return RigidBodyDescription(name, body_id, parent, offset, positions, labels, tuple(names)), off


def _skip_description(kind: int, buf: memoryview, off: int, where: str) -> int:
    """Walk over a force plate (3), device (4) or camera (5) description of NatNet < 4.1."""
    if kind == 5:
        _, off = _cstring(buf, off, where)
        return off + 28
    off += 4  # id
    _, off = _cstring(buf, off, where)  # serial
    if kind == 3:
        off += 8 + 12 + 12 * 12 * 4 + 4 * 3 * 4 + 4 + 4  # size, origin, calibration, corners, types
    else:
        _, off = _cstring(buf, off, where)  # name
        off += 8  # device type, channel data type
    n = _I32.unpack_from(buf, off)[0]
    off += 4
    for _ in range(n):
        _, off = _cstring(buf, off, where)
    return off


def decode_model_definitions(
    payload: bytes | memoryview, natnet_version: tuple[int, ...]
) -> ModelDefinitions:
    """Decode a model-definition payload (message 5) of the given NatNet version."""
    version = _check_version(natnet_version)
    where = "NatNet model definitions"
    buf = memoryview(payload)
    out = ModelDefinitions()
    try:
        count = _I32.unpack_from(buf, 0)[0]
        off = 4
        for _ in range(count):
            kind = _I32.unpack_from(buf, off)[0]
            off += 4
            end = None
            if version >= (4, 1):
                end = off + 4 + _I32.unpack_from(buf, off)[0]
                off += 4
            if kind == 0:
                name, off = _cstring(buf, off, where)
                n = _I32.unpack_from(buf, off)[0]
                off += 4
                names = []
                for _ in range(n):
                    text, off = _cstring(buf, off, where)
                    names.append(text)
                out.marker_sets[name] = tuple(names)
            elif kind == 1:
                body, off = _rigid_description(buf, off, version, where)
                out.rigid_bodies.append(body)
            elif kind == 2:
                name, off = _cstring(buf, off, where)
                off += 4  # skeleton id
                n = _I32.unpack_from(buf, off)[0]
                off += 4
                ids = []
                for _ in range(n):
                    body, off = _rigid_description(buf, off, version, where)
                    out.rigid_bodies.append(body)
                    ids.append(body.id)
                out.skeletons[name] = ids
            elif end is not None:
                out.other.append(kind)
            elif kind in (3, 4, 5):
                off = _skip_description(kind, buf, off, where)
                out.other.append(kind)
            else:
                raise MetrologyError(
                    f"{where}: description type {kind} is unknown to NatNet "
                    f"{'.'.join(map(str, natnet_version))}"
                )
            if end is not None:
                if kind in (0, 1, 2) and off != end:
                    raise MetrologyError(
                        f"{where}: description of type {kind} is {off - end + end - off} "
                        f"byte(s) off its stated size"
                    )
                off = end
    except struct.error as exc:
        raise MetrologyError(f"{where}: truncated ({exc})") from None
    return out


@dataclass(frozen=True, eq=False)
class NatNetFrame:
    """One frame of data (message 7), lengths in metres as streamed.

    Attributes
    ----------
    frame : int
        Motive's frame number.
    timestamp_s : float
        Motive's timestamp of the frame (s since its clock started).
    timecode : tuple of int
        SMPTE timecode and subframe as packed by Motive.
    stamp_camera_mid_exposure, stamp_data_received, stamp_transmit : int
        High-resolution clock ticks (``ServerInfo.clock_frequency_hz``).
    marker_sets : dict of str to numpy.ndarray (n, 3)
    unlabeled_m : numpy.ndarray (n, 3)
        The "other markers" list (legacy, unlabelled point cloud).
    body_id : numpy.ndarray (B,), int
    body_position_m : numpy.ndarray (B, 3)
    body_quaternion_xyzw : numpy.ndarray (B, 4)
    body_error_m : numpy.ndarray (B,)
        Mean marker error.
    body_valid : numpy.ndarray (B,), bool
        Tracking-valid flag (params bit 0).
    labeled_id : numpy.ndarray (L,), int
        ``model id << 16 | marker id``.
    labeled_m : numpy.ndarray (L, 3)
    labeled_size_m, labeled_residual_m : numpy.ndarray (L,)
    labeled_params : numpy.ndarray (L,), int
        Bit 0 occluded, 1 point-cloud solved, 2 model solved, 3 has model, 4 unlabelled, 5 active.
    params : int
        Bit 0 recording, bit 1 tracked models changed.
    """

    frame: int
    timestamp_s: float
    timecode: tuple[int, int]
    stamp_camera_mid_exposure: int
    stamp_data_received: int
    stamp_transmit: int
    marker_sets: dict[str, np.ndarray]
    unlabeled_m: np.ndarray
    body_id: np.ndarray
    body_position_m: np.ndarray
    body_quaternion_xyzw: np.ndarray
    body_error_m: np.ndarray
    body_valid: np.ndarray
    labeled_id: np.ndarray
    labeled_m: np.ndarray
    labeled_size_m: np.ndarray
    labeled_residual_m: np.ndarray
    labeled_params: np.ndarray
    params: int


def _count(buf: memoryview, off: int, sized: bool) -> tuple[int, int]:
    if sized:
        return _COUNT_SIZE.unpack_from(buf, off)[0], off + 8
    return _I32.unpack_from(buf, off)[0], off + 4


def _rigid_bodies(buf: memoryview, off: int, n: int) -> tuple[list[tuple], int]:
    rows = []
    for _ in range(n):
        rows.append(_RIGID.unpack_from(buf, off))
        off += _RIGID.size
    return rows, off


def _channels(buf: memoryview, off: int, sized: bool) -> int:
    """Walk over the force plates or devices section (id, channels of float frames)."""
    n, off = _count(buf, off, sized)
    for _ in range(n):
        channels = _I32.unpack_from(buf, off + 4)[0]
        off += 8
        for _ in range(channels):
            off += 4 + 4 * _I32.unpack_from(buf, off)[0]
    return off


def decode_frame(payload: bytes | memoryview, natnet_version: tuple[int, ...]) -> NatNetFrame:
    """Decode a frame-of-data payload (message 7) of the given NatNet version.

    Raises
    ------
    MetrologyError
        On a truncated or inconsistent packet.
    """
    version = _check_version(natnet_version)
    sized = version >= (4, 1)
    buf = memoryview(payload)
    try:
        frame = _I32.unpack_from(buf, 0)[0]
        n, off = _count(buf, 4, sized)
        sets: dict[str, np.ndarray] = {}
        for _ in range(n):
            name, off = _cstring(buf, off, f"NatNet frame {frame}")
            m = _I32.unpack_from(buf, off)[0]
            sets[name] = np.frombuffer(buf, _XYZ, m, off + 4).astype(float).reshape(m, 3)
            off += 4 + 12 * m
        n, off = _count(buf, off, sized)
        unlabeled = np.frombuffer(buf, _XYZ, n, off).astype(float).reshape(n, 3)
        off += 12 * n
        n, off = _count(buf, off, sized)
        rows, off = _rigid_bodies(buf, off, n)
        n, off = _count(buf, off, sized)  # skeletons: bones are rigid bodies
        for _ in range(n):
            bones = _I32.unpack_from(buf, off + 4)[0]
            more, off = _rigid_bodies(buf, off + 8, bones)
            rows += more
        if sized:  # assets (4.1+): walked over via their stated size
            n, size = _COUNT_SIZE.unpack_from(buf, off)
            off += 8 + size
        n, off = _count(buf, off, sized)
        labeled = np.frombuffer(buf, _LABELED, n, off)
        off += _LABELED.itemsize * n
        off = _channels(buf, off, sized)  # force plates
        off = _channels(buf, off, sized)  # devices
        timecode, sub, timestamp, exposure, received, transmit = _SUFFIX.unpack_from(buf, off)
        off += _SUFFIX.size
        if sized and len(buf) - off >= _SUFFIX_41.size + 2:
            off += _SUFFIX_41.size  # precision timestamp (PTP); Motive's timestamp is kept
        params = _U16.unpack_from(buf, off)[0]
    except (struct.error, ValueError) as exc:
        raise MetrologyError(f"NatNet frame of {len(buf)} byte(s) is truncated ({exc})") from None
    body = np.array(rows, dtype=float).reshape(-1, 10)
    return NatNetFrame(
        frame=frame,
        timestamp_s=timestamp,
        timecode=(timecode, sub),
        stamp_camera_mid_exposure=exposure,
        stamp_data_received=received,
        stamp_transmit=transmit,
        marker_sets=sets,
        unlabeled_m=unlabeled,
        body_id=body[:, 0].astype(np.int64),
        body_position_m=body[:, 1:4],
        body_quaternion_xyzw=body[:, 4:8],
        body_error_m=body[:, 8],
        body_valid=(body[:, 9].astype(np.int64) & 1).astype(bool),
        labeled_id=labeled["id"].astype(np.int64),
        labeled_m=labeled["xyz"].astype(float),
        labeled_size_m=labeled["size"].astype(float),
        labeled_residual_m=labeled["residual"].astype(float),
        labeled_params=labeled["params"].astype(np.int64),
        params=params,
    )
