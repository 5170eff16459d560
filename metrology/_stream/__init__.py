"""Live streams from motion-capture systems: NatNet (Motive) and QTM RT clients, the recording spool."""

from ._natnet import (
    ModelDefinitions,
    NatNetFrame,
    RigidBodyDescription,
    ServerInfo,
    decode_frame,
    decode_model_definitions,
    decode_server_info,
    split_packet,
)
from ._natnet_client import NatNetAddress, NatNetClient
from ._qtm import QtmAddress, QtmClient, parse_parameters
from ._spool import RecordingSpool, SpoolContents, find_spools, spool_path
from ._tables import FrameIndex, index_frames, marker_namer, recorded_bodies, recorded_targets

__all__ = [
    "FrameIndex",
    "ModelDefinitions",
    "NatNetAddress",
    "NatNetClient",
    "NatNetFrame",
    "QtmAddress",
    "QtmClient",
    "RecordingSpool",
    "RigidBodyDescription",
    "ServerInfo",
    "SpoolContents",
    "decode_frame",
    "decode_model_definitions",
    "decode_server_info",
    "find_spools",
    "index_frames",
    "marker_namer",
    "parse_parameters",
    "recorded_bodies",
    "recorded_targets",
    "spool_path",
    "split_packet",
]
