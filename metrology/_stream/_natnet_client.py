"""A NatNet client: connect to Motive, learn its version and models, receive frames (unicast or multicast).

Plain UDP sockets and ``select`` with timeouts: nothing blocks longer than the caller asks.
"""

from __future__ import annotations

import select
import socket
import struct
import time
import urllib.parse
from dataclasses import dataclass
from typing import Any

from .._exceptions import MetrologyError
from ._natnet import (
    DEFAULT_COMMAND_PORT,
    DEFAULT_DATA_PORT,
    DEFAULT_MULTICAST,
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    NAT_MODELDEF,
    NAT_REQUEST,
    NAT_REQUEST_MODELDEF,
    NAT_RESPONSE,
    NAT_SERVERINFO,
    ModelDefinitions,
    NatNetFrame,
    ServerInfo,
    connect_request,
    decode_frame,
    decode_model_definitions,
    decode_server_info,
    encode_packet,
    split_packet,
)


@dataclass(frozen=True)
class NatNetAddress:
    """Where a Motive server is and how its frames arrive.

    Attributes
    ----------
    host : str
    command_port : int
    data_port : int
        Local port the frames arrive on.
    multicast : str or None
        Multicast group joined; None for unicast (``data_port`` given).
    interface : str
        Local interface address the multicast group is joined on (``0.0.0.0``: the system's
        choice; give the network card on Motive's network on a computer with several).
    """

    host: str
    command_port: int = DEFAULT_COMMAND_PORT
    data_port: int = DEFAULT_DATA_PORT
    multicast: str | None = DEFAULT_MULTICAST
    interface: str = "0.0.0.0"

    @classmethod
    def from_url(cls, url: str) -> NatNetAddress:
        """Parse ``natnet://HOST[:COMMAND_PORT][?data_port=N&multicast=GROUP&interface=IP]``.

        Without ``data_port`` the frames are received from Motive's default multicast
        group (239.255.42.99:1511); with it, on that local port by unicast (unless a
        ``multicast`` group is also given).
        """
        parts = urllib.parse.urlsplit(url)
        if parts.scheme != "natnet" or not parts.hostname:
            raise MetrologyError(
                f"{url}: not a NatNet source (natnet://HOST[:PORT][?data_port=N&multicast=GROUP])"
            )
        try:
            port = parts.port or DEFAULT_COMMAND_PORT
        except ValueError:
            raise MetrologyError(f"{url}: the command port is not a number from 1 to 65535") from None
        query = urllib.parse.parse_qs(parts.query, keep_blank_values=True)
        unknown = sorted(set(query) - {"data_port", "multicast", "interface"})
        if unknown:
            raise MetrologyError(
                f"{url}: unknown parameter(s) {', '.join(unknown)} (data_port, multicast, interface)"
            )
        interface = query.get("interface", ["0.0.0.0"])[-1]
        try:
            socket.inet_aton(interface)
        except OSError:
            raise MetrologyError(f"{url}: interface {interface!r} is not an IPv4 address") from None
        data_port, group = DEFAULT_DATA_PORT, DEFAULT_MULTICAST
        if "data_port" in query:
            text = query["data_port"][-1]
            if not text.isdigit() or not 0 < int(text) < 65536:
                raise MetrologyError(f"{url}: data_port {text!r} is not a port number from 1 to 65535")
            data_port, group = int(text), None
        if "multicast" in query:
            group = query["multicast"][-1]
            try:
                if not 224 <= socket.inet_aton(group)[0] <= 239:
                    raise OSError
            except OSError:
                raise MetrologyError(f"{url}: multicast {group!r} is not a multicast group address") from None
        return cls(parts.hostname, port, data_port, group, interface)

    @property
    def url(self) -> str:
        """The address as a ``natnet://`` URL."""
        query = (
            f"data_port={self.data_port}"
            if self.multicast is None
            else (
                f"multicast={self.multicast}"
                + (f"&data_port={self.data_port}" if self.data_port != DEFAULT_DATA_PORT else "")
                + (f"&interface={self.interface}" if self.interface != "0.0.0.0" else "")
            )
        )
        return f"natnet://{self.host}:{self.command_port}?{query}"


class NatNetClient:
    """A connection to one Motive server.

    Parameters
    ----------
    address : NatNetAddress
    timeout_s : float
        How long :meth:`connect` waits for each reply.
    """

    def __init__(self, address: NatNetAddress, timeout_s: float = 2.0) -> None:
        self.address = address
        self.timeout_s = timeout_s
        self.server: ServerInfo | None = None
        self.models = ModelDefinitions()
        self.frame_rate_hz: float | None = None
        self._server = (address.host, address.command_port)
        self._command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._command.bind(("", 0))
        self._data = self._data_socket()
        self._last_keepalive = 0.0

    def _data_socket(self) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        try:
            sock.bind(("", self.address.data_port))
            if self.address.multicast is not None:
                membership = struct.pack(
                    "4s4s", socket.inet_aton(self.address.multicast), socket.inet_aton(self.address.interface)
                )
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
        except OSError as exc:
            sock.close()
            self._command.close()
            raise MetrologyError(
                f"{self.address.url}: cannot receive frames on port {self.address.data_port}"
                f" ({exc.strerror or exc})"
            ) from None
        return sock

    def close(self) -> None:
        """Close both sockets."""
        self._command.close()
        self._data.close()

    def __enter__(self) -> NatNetClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _ask(self, packet: bytes, answer: int, what: str) -> memoryview:
        deadline = time.monotonic() + self.timeout_s
        self._command.sendto(packet, self._server)
        while (left := deadline - time.monotonic()) > 0:
            ready, _, _ = select.select([self._command], [], [], left)
            if not ready:
                break
            try:
                data = self._command.recv(65536)
            except ConnectionError:  # ICMP port unreachable: nothing listens there
                break
            message_id, payload = split_packet(data)
            if message_id == answer:
                return payload
        raise MetrologyError(
            f"{self.address.url}: no {what} from the server within {self.timeout_s:g} s "
            "(is Motive streaming, and the address and command port right?)"
        )

    def connect(self) -> ServerInfo:
        """Ask for the server info (the NatNet version), the frame rate and the model definitions."""
        self.server = decode_server_info(self._ask(connect_request(), NAT_SERVERINFO, "server info"))
        try:
            reply = self._ask(encode_packet(NAT_REQUEST, b"FrameRate\0"), NAT_RESPONSE, "frame rate")
            self.frame_rate_hz = float(struct.unpack_from("<f", reply)[0]) if len(reply) >= 4 else None
        except MetrologyError:
            self.frame_rate_hz = None  # not stated by this server
        self.models = decode_model_definitions(
            self._ask(encode_packet(NAT_REQUEST_MODELDEF), NAT_MODELDEF, "model definitions"),
            self.server.natnet_version,
        )
        return self.server

    def describe(self) -> dict[str, Any]:
        """Return the session facts a recording stores (protocol, server, rate, models)."""
        server = self.server
        assert server is not None, "connect() first"
        return {
            "protocol": server.protocol,
            "server": {
                "application": server.application,
                "version": ".".join(map(str, server.application_version)),
                "natnet_version": ".".join(map(str, server.natnet_version)),
                "clock_frequency_hz": server.clock_frequency_hz,
                "data_port": server.data_port,
                "multicast": server.multicast,
                "multicast_address": server.multicast_address,
            },
            "frame_rate_hz": self.frame_rate_hz,
            "models": {
                "bodies": {str(k): v for k, v in self.models.body_names().items()},
                "marker_sets": {k: list(v) for k, v in self.models.marker_sets.items()},
            },
            "length_unit": "m",
        }

    def receive(self, timeout_s: float) -> list[tuple[float, NatNetFrame]]:
        """Frames that arrived within ``timeout_s`` (all already waiting, else the first to come).

        Returns
        -------
        list of (float, NatNetFrame)
            Host arrival time (``time.time()``, s) and the frame.
        """
        assert self.server is not None, "connect() first"
        if self.address.multicast is None and time.monotonic() - self._last_keepalive > 1.0:
            self._command.sendto(encode_packet(NAT_KEEPALIVE), self._server)  # unicast subscription
            self._last_keepalive = time.monotonic()
        out: list[tuple[float, NatNetFrame]] = []
        # frames may also come back to the command socket (a server answering unicast clients there)
        sockets = [self._data, self._command]
        ready, _, _ = select.select(sockets, [], [], timeout_s)
        version = self.server.natnet_version
        while ready:
            for sock in ready:
                try:
                    data = sock.recv(65536)
                except ConnectionError:  # ICMP unreachable for an earlier request: the server is away
                    continue
                arrived = time.time()
                message_id, payload = split_packet(data)
                if message_id == NAT_FRAMEOFDATA:
                    out.append((arrived, decode_frame(payload, version)))
            ready, _, _ = select.select(sockets, [], [], 0)
        return out
