"""NatNet decoding on the real Motive 2.1 packets, and `metro record` against a loopback replay server.

Every decoded value is compared with an independent reading written here (struct at the
documented offsets, walked separately) and with OptiTrack's own sample client's printout of
the session (SampleClient_output.txt).
"""

from __future__ import annotations

import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from natnet_replay import NATNET, ReplayServer, capture_session, free_udp_port
from scipy.spatial.transform import Rotation

from metro import workflows
from metro.metrology import Campaign, MetrologyError

# private on purpose: NatNet packet decoding against captured bytes; metro record reaches it only over a
# live socket
from metro.metrology._stream import (
    NatNetAddress,
    decode_frame,
    decode_model_definitions,
    decode_server_info,
    split_packet,
    spool_path,
)

SESSION = capture_session()
V3 = (3, 0, 0, 0)


def _payload(name: str) -> bytes:
    data = (NATNET / name).read_bytes()
    message_id, size = struct.unpack_from("<HH", data)
    return data[4 : 4 + size]


# --------------------------------------------------------------------- independent reading
def _read_frame_v3(p: bytes) -> dict:
    """NatNet 3.0 frame of data, read field by field (independent of the decoder)."""
    o = 0

    def take(fmt: str):
        nonlocal o
        values = struct.unpack_from("<" + fmt, p, o)
        o += struct.calcsize("<" + fmt)
        return values

    out: dict = {"frame": take("i")[0], "sets": {}, "other": [], "bodies": [], "labeled": []}
    for _ in range(take("i")[0]):
        end = p.index(b"\0", o)
        name = p[o:end].decode()
        o = end + 1
        out["sets"][name] = [take("3f") for _ in range(take("i")[0])]
    out["other"] = [take("3f") for _ in range(take("i")[0])]
    for _ in range(take("i")[0]):
        body_id, x, y, z, qx, qy, qz, qw, err, params = take("i3f4ffh")
        out["bodies"].append(
            {"id": body_id, "xyz": (x, y, z), "q": (qx, qy, qz, qw), "error": err, "valid": bool(params & 1)}
        )
    assert take("i")[0] == 0  # skeletons
    for _ in range(take("i")[0]):
        label, x, y, z, size, params, residual = take("i3ffhf")
        out["labeled"].append(
            {
                "model": label >> 16,
                "marker": label & 0xFFFF,
                "xyz": (x, y, z),
                "size": size,
                "params": params,
                "residual": residual,
            }
        )
    assert take("i")[0] == 0
    assert take("i")[0] == 0
    out["timecode"] = take("II")
    out["timestamp"] = take("d")[0]
    out["stamps"] = take("QQQ")
    out["params"] = take("h")[0]
    assert take("i")[0] == 0
    assert o == len(p)
    return out


def _compare(frame, ref: dict) -> None:
    assert frame.frame == ref["frame"]
    assert frame.timestamp_s == ref["timestamp"]
    assert (frame.stamp_camera_mid_exposure, frame.stamp_data_received, frame.stamp_transmit) == ref["stamps"]
    assert frame.timecode == ref["timecode"]
    assert frame.params == ref["params"]
    assert list(frame.marker_sets) == list(ref["sets"])
    for name, xyz in ref["sets"].items():
        np.testing.assert_array_equal(frame.marker_sets[name], np.array(xyz, dtype=np.float32).reshape(-1, 3))
    np.testing.assert_array_equal(frame.unlabeled_m, np.array(ref["other"], dtype=np.float32).reshape(-1, 3))
    assert frame.body_id.tolist() == [b["id"] for b in ref["bodies"]]
    np.testing.assert_array_equal(
        frame.body_position_m, np.array([b["xyz"] for b in ref["bodies"]], np.float32)
    )
    np.testing.assert_array_equal(
        frame.body_quaternion_xyzw, np.array([b["q"] for b in ref["bodies"]], np.float32)
    )
    np.testing.assert_array_equal(
        frame.body_error_m, np.array([b["error"] for b in ref["bodies"]], np.float32)
    )
    assert frame.body_valid.tolist() == [b["valid"] for b in ref["bodies"]]
    lab = ref["labeled"]
    assert frame.labeled_id.tolist() == [m["model"] << 16 | m["marker"] for m in lab]
    np.testing.assert_array_equal(
        frame.labeled_m, np.array([m["xyz"] for m in lab], np.float32).reshape(-1, 3)
    )
    np.testing.assert_array_equal(frame.labeled_size_m, np.array([m["size"] for m in lab], np.float32))
    np.testing.assert_array_equal(
        frame.labeled_residual_m, np.array([m["residual"] for m in lab], np.float32)
    )
    assert frame.labeled_params.tolist() == [m["params"] for m in lab]


def _sample_client() -> dict[int, dict]:
    """OptiTrack's SampleClient printout, per frame id."""
    text = (NATNET / "SampleClient_output.txt").read_text()
    frames = {}
    for block in text.split("FrameID : ")[1:]:
        number = int(block.split("\n", 1)[0])
        frame = {
            "timestamp": float(re.search(r"Timestamp : ([\d.]+)", block).group(1)),
            "other": [tuple(map(float, m.split())) for m in re.findall(r"Other Marker \d+ : (.*)", block)],
            "bodies": [],
            "labeled": [],
        }
        for head, values in re.findall(r"Rigid Body \[(ID=.*?)\]\n\t.*\n\t(.*)", block):
            fields = dict(re.findall(r"(\w+)=([\d.-]+)", head))
            frame["bodies"].append(
                {
                    "id": int(fields["ID"]),
                    "error": float(fields["Error"]),
                    "valid": fields["Valid"] == "1",
                    "values": tuple(map(float, values.split())),
                }
            )
        for flags, size, pos in re.findall(r"Labeled Marker \[(.*?)\] \[size=(.*?)\] \[pos=(.*?)\]", block):
            fields = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", flags)}
            frame["labeled"].append({**fields, "size": float(size), "pos": tuple(map(float, pos.split(",")))})
        frames[number] = frame
    return frames


# --------------------------------------------------------------------- decoding the real packets
def test_server_info_gives_the_protocol_version():
    p = _payload("serverinfo_packet_v3.bin")
    info = decode_server_info(p)
    assert info.application == p[:256].split(b"\0")[0].decode() == "Motive"
    assert info.application_version == tuple(p[256:260]) == (2, 1, 0, 0)
    assert info.natnet_version == tuple(p[260:264]) == V3
    assert info.protocol == "NatNet 3.0.0.0"
    assert info.clock_frequency_hz == struct.unpack_from("<Q", p, 264)[0]
    assert (
        (info.data_port, info.multicast)
        == (struct.unpack_from("<H", p, 272)[0], bool(p[274]))
        == (1511, True)
    )
    assert info.multicast_address == "239.255.42.99"


def test_model_definitions_of_the_real_session():
    p = _payload("modeldef_packet_v3.bin")
    models = decode_model_definitions(p, V3)
    # independent walk: 3 descriptions; a rigid body (type 1) first, then two marker sets (type 0)
    assert struct.unpack_from("<ii", p) == (3, 1)
    assert p[8:17] == b"RaceQuad\0"
    body_id, parent, ox, oy, oz, n = struct.unpack_from("<ii3fi", p, 17)
    (body,) = models.rigid_bodies
    assert (body.name, body.id, body.parent_id, body.offset_m) == ("RaceQuad", body_id, parent, (ox, oy, oz))
    assert (body_id, parent, n) == (2, -1, 5)
    np.testing.assert_array_equal(
        body.marker_positions_m, np.array(struct.unpack_from("<15f", p, 41), np.float32).reshape(5, 3)
    )
    assert body.marker_labels == struct.unpack_from("<5i", p, 101)
    offset, sets = 121, {}
    for _ in range(2):
        assert struct.unpack_from("<i", p, offset)[0] == 0
        words = p[offset + 4 :].split(b"\0", 1)
        name = words[0].decode()
        count = struct.unpack_from("<i", p, offset + 4 + len(name) + 1)[0]
        offset += 4 + len(name) + 1 + 4
        names = p[offset:].split(b"\0")[:count]
        offset += sum(len(n) + 1 for n in names)
        sets[name] = tuple(n.decode() for n in names)
    assert offset == len(p)
    assert models.marker_sets == sets
    assert sets == {
        "RaceQuad": tuple(f"Marker{i}" for i in range(1, 6)),
        "all": tuple(f"RaceQuad_{i}" for i in range(1, 6)),
    }


@pytest.mark.parametrize("name", ["mocapframe_packet_v3.bin", "mocapframe_packet_occluded_v3.bin"])
def test_frame_packets_against_an_independent_reading(name):
    p = _payload(name)
    frame = decode_frame(p, V3)
    _compare(frame, _read_frame_v3(p))


def test_the_readme_frame_values():
    frame = decode_frame(_payload("mocapframe_packet_v3.bin"), V3)
    assert frame.frame == 162734
    assert frame.body_id.tolist() == [2]
    np.testing.assert_allclose(frame.body_position_m[0], [0.1744466, 1.4471314, -0.7343040], atol=5e-8)
    np.testing.assert_allclose(
        frame.body_quaternion_xyzw[0], [-0.05459423, 0.5099482, 0.04370357, -0.8573577], atol=5e-8
    )


def test_occluded_packet_flags_its_occluded_marker():
    frame = decode_frame(_payload("mocapframe_packet_occluded_v3.bin"), V3)
    # marker 1 of model 7 is absent, marker 2 carries the occluded bit; the body's own
    # tracking-valid flag is set in this packet
    assert frame.labeled_id.tolist() == [7 << 16 | m for m in (2, 3, 4, 5)]
    assert (frame.labeled_params & 1).tolist() == [1, 0, 0, 0]
    assert frame.body_valid.tolist() == [True]


def test_every_captured_frame_against_the_independent_reading_and_the_sample_client():
    printed = _sample_client()
    frames = [decode_frame(split_packet(d)[1], V3) for d in SESSION["frames"]]
    assert len(frames) == 518
    assert [f.frame for f in frames] == list(range(162734, 163252))
    for data, frame in zip(SESSION["frames"], frames, strict=True):
        _compare(frame, _read_frame_v3(split_packet(data)[1]))
    compared = 0
    for frame in frames:
        if frame.frame not in printed:
            continue
        ref = printed[frame.frame]
        compared += 1
        assert frame.timestamp_s == pytest.approx(ref["timestamp"], abs=0.00501)  # printed with 2 decimals
        np.testing.assert_allclose(frame.unlabeled_m, np.array(ref["other"]).reshape(-1, 3), atol=0.0051)
        assert frame.body_id.tolist() == [b["id"] for b in ref["bodies"]]
        for i, body in enumerate(ref["bodies"]):
            assert bool(frame.body_valid[i]) == body["valid"]
            assert frame.body_error_m[i] == pytest.approx(body["error"], abs=0.0051)
            np.testing.assert_allclose(
                np.r_[frame.body_position_m[i], frame.body_quaternion_xyzw[i]], body["values"], atol=0.0051
            )
        assert [(m >> 16, m & 0xFFFF) for m in frame.labeled_id] == [
            (m["ModelID"], m["MarkerID"]) for m in ref["labeled"]
        ]
        for i, marker in enumerate(ref["labeled"]):
            params = int(frame.labeled_params[i])
            assert (params & 1, params >> 1 & 1, params >> 2 & 1) == (
                marker["Occluded"],
                marker["PCSolved"],
                marker["ModelSolved"],
            )
            assert frame.labeled_size_m[i] == pytest.approx(marker["size"], abs=0.0051)
            np.testing.assert_allclose(frame.labeled_m[i], marker["pos"], atol=0.0051)
    assert compared == len(printed) == 251


def _v41_frame() -> bytes:
    """A NatNet 4.1 frame built from the layout: a byte size after each count, assets, precision time."""
    body = struct.pack("<i3f4ffh", 3, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0, 0.0002, 1)
    marker = struct.pack("<i3ffhf", 3 << 16 | 1, 0.11, 0.21, 0.31, 0.014, 2, 0.0001)
    other = struct.pack("<3f", 1.0, 2.0, 3.0)
    asset = struct.pack("<ii", 9, 0) + struct.pack("<i", 0)  # an asset with no bodies, no markers
    parts = [
        struct.pack("<i", 1234),
        struct.pack("<ii", 0, 0),
        struct.pack("<ii", 1, len(other)),
        other,
        struct.pack("<ii", 1, len(body)),
        body,
        struct.pack("<ii", 0, 0),
        struct.pack("<ii", 1, len(asset)),
        asset,
        struct.pack("<ii", 1, len(marker)),
        marker,
        struct.pack("<ii", 0, 0),
        struct.pack("<ii", 0, 0),
        struct.pack("<IIdQQQ", 0, 0, 10.25, 1, 2, 3),
        struct.pack("<II", 77, 88),
        struct.pack("<hi", 2, 0),
    ]
    return b"".join(parts)


def test_natnet_41_layout():
    frame = decode_frame(_v41_frame(), (4, 1, 0, 0))
    assert (frame.frame, frame.timestamp_s, frame.params) == (1234, 10.25, 2)
    assert (frame.stamp_camera_mid_exposure, frame.stamp_data_received, frame.stamp_transmit) == (1, 2, 3)
    assert frame.body_id.tolist() == [3]
    assert frame.body_valid.tolist() == [True]
    np.testing.assert_array_equal(frame.body_position_m[0], np.array([0.1, 0.2, 0.3], np.float32))
    assert frame.labeled_id.tolist() == [3 << 16 | 1]
    np.testing.assert_array_equal(frame.unlabeled_m, np.array([[1.0, 2.0, 3.0]]))


def test_bad_packets_are_refused_in_one_line():
    with pytest.raises(MetrologyError, match="header says"):
        split_packet(struct.pack("<HH", 7, 50) + b"\0" * 10)
    with pytest.raises(MetrologyError, match="truncated"):
        decode_frame(_payload("mocapframe_packet_v3.bin")[:100], V3)
    with pytest.raises(MetrologyError, match="only NatNet 3.0 and later"):
        decode_frame(_payload("mocapframe_packet_v3.bin"), (2, 10, 0, 0))


def test_source_urls():
    default = NatNetAddress.from_url("natnet://192.168.0.106")
    assert (default.command_port, default.data_port, default.multicast) == (1510, 1511, "239.255.42.99")
    unicast = NatNetAddress.from_url("natnet://10.0.0.5:1600?data_port=1700")
    assert (unicast.command_port, unicast.data_port, unicast.multicast) == (1600, 1700, None)
    group = NatNetAddress.from_url("natnet://h?multicast=239.1.2.3&interface=10.0.0.2")
    assert (group.multicast, group.interface, group.data_port) == ("239.1.2.3", "10.0.0.2", 1511)
    for bad, why in [
        ("natnet://h?data_port=x", "data_port"),
        ("natnet://h?multicast=10.0.0.1", "multicast"),
        ("natnet://h?rate=3", "unknown parameter"),
        ("natnet://h?interface=eth0", "not an IPv4 address"),
        ("qtm://h", "not a NatNet source"),
    ]:
        with pytest.raises(MetrologyError, match=why):
            NatNetAddress.from_url(bad)


# --------------------------------------------------------------------- recording from a replay server
def _server(port: int, **kwargs) -> ReplayServer:
    return ReplayServer(
        SESSION["server_info"],
        SESSION["model_definitions"],
        SESSION["frames"],
        port,
        frame_rate_reply=SESSION["frame_rate"],
        **kwargs,
    )


def _decoded() -> dict[int, object]:
    return {f.frame: f for f in (decode_frame(split_packet(d)[1], V3) for d in SESSION["frames"])}


def _check_run(campaign: Path, run: str, sent_frames: list[int]) -> None:
    """The stored run equals the sent frames, decoded independently, in mm."""
    decoded = _decoded()
    data = Campaign(campaign).read_run(run)
    expected = [162734 + i for i in sent_frames]
    table = data.targets.data
    origin = decoded[expected[0]].timestamp_s
    rows = []
    for number in expected:
        ref = _read_frame_v3(split_packet(SESSION["frames"][number - 162734])[1])
        for m in ref["labeled"]:
            # occluded markers are missing; unlabelled ones (model 0) are no targets, as in a
            # Motive CSV ingest
            if m["params"] & 1 or m["model"] == 0:
                continue
            name = f"RaceQuad:Marker{m['marker']}"
            rows.append(
                (
                    number,
                    ref["timestamp"] - origin,
                    name,
                    *(1000.0 * np.array(m["xyz"], np.float32).astype(float)),
                )
            )
    got = list(table[["frame", "time_s", "target_id", "x_mm", "y_mm", "z_mm"]].itertuples(index=False))
    assert len(got) == len(rows)
    key = sorted(rows, key=lambda r: (r[0], r[2]))
    got = sorted(got, key=lambda r: (r[0], r[2]))
    assert [(g[0], g[2]) for g in got] == [(r[0], r[2]) for r in key]
    np.testing.assert_allclose([g[1] for g in got], [r[1] for r in key], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array([g[3:] for g in got]), np.array([r[3:] for r in key]), rtol=1e-12)
    poses = data.poses
    assert poses.frame.tolist() == expected
    for i, number in enumerate(expected):
        ref = _read_frame_v3(split_packet(SESSION["frames"][number - 162734])[1])["bodies"][0]
        np.testing.assert_allclose(
            poses.poses[i, :3], 1000.0 * np.array(ref["xyz"], np.float32).astype(float), rtol=1e-12
        )
        euler = Rotation.from_quat(np.array(ref["q"], np.float32)).as_euler("xyz", degrees=True)
        np.testing.assert_allclose(poses.poses[i, 3:], euler, atol=1e-6)
    assert Campaign(campaign).read_run(run, ["targets"]) is not None


def test_record_a_session_as_an_ordinary_run(tmp_path):
    campaign = tmp_path / "lab.h5"
    seen = []
    with _server(free_udp_port(), rate_hz=600) as server:
        result = workflows.record_run(
            campaign,
            "live",
            server.url,
            workflows.RecordOptions(platform_body="RaceQuad"),
            frames=518,
            on_status=seen.append,
            status_every_s=0.2,
        )
    assert (result.n_frames, result.first_frame, result.last_frame, result.n_dropped) == (
        518,
        162734,
        163251,
        0,
    )
    assert result.protocol == "NatNet 3.0.0.0"
    assert result.parts == ["targets", "poses"]
    _check_run(campaign, "live", list(range(518)))
    store = Campaign(campaign)
    attrs = store.read_run("live").attrs
    provenance = attrs["provenance"]
    assert provenance["format"] == "natnet"
    assert provenance["parameters"]["server"]["application"] == "Motive"
    assert provenance["parameters"]["server"]["version"] == "2.1.0.0"
    assert provenance["parameters"]["protocol"] == "NatNet 3.0.0.0"
    assert provenance["parameters"]["frame_rate_hz"] == 120.0
    decoded = _decoded()
    assert provenance["parameters"]["time_origin_instrument_s"] == decoded[162734].timestamp_s
    assert attrs["dropped_frames"]["count"] == 0
    assert not spool_path(campaign, "live").exists()
    assert seen
    assert seen[-1].nominal_hz == 120.0
    assert seen[-1].markers_per_body == {"RaceQuad": 5, "Unlabeled": 1}
    assert np.isfinite(seen[-1].platform_pose).all()


def test_dropped_frames_are_counted_and_stored_never_filled(tmp_path):
    campaign = tmp_path / "lab.h5"
    drop = {20, 21, 22, 300}
    with _server(free_udp_port(), rate_hz=600, drop=drop) as server:
        result = workflows.record_run(
            campaign, "drops", server.url, workflows.RecordOptions(platform_body="RaceQuad"), frames=514
        )
    assert result.n_dropped == 4
    assert result.gaps == [[162754, 3], [163034, 1]]
    attrs = Campaign(campaign).read_run("drops").attrs
    assert attrs["dropped_frames"]["count"] == 4
    assert attrs["dropped_frames"]["gaps"] == [
        [162754, 3],
        [163034, 1],
    ]
    _check_run(campaign, "drops", [i for i in range(518) if i not in drop])
    assert "4 dropped frame(s) in 2 gap(s)" in result.summary()
    # and `metro info` says so for the stored run
    from click.testing import CliRunner

    from metro.cli.main import metro

    shown = CliRunner().invoke(metro, ["info", str(campaign)])
    assert shown.exit_code == 0, shown.output
    assert "recorded live: 4 dropped frame(s) in 2 gap(s) (not interpolated)" in shown.output


def test_multicast_frames_through_the_loopback_interface(tmp_path):
    campaign = tmp_path / "lab.h5"
    with _server(free_udp_port(), rate_hz=600, multicast="239.255.42.99") as server:
        assert "multicast=239.255.42.99" in server.url
        result = workflows.record_run(
            campaign, "mc", server.url, workflows.RecordOptions(platform_body="RaceQuad"), frames=200
        )
    assert (result.n_frames, result.n_dropped) == (200, 0)
    _check_run(campaign, "mc", list(range(200)))


def test_marker_and_body_selection(tmp_path):
    campaign = tmp_path / "lab.h5"
    with _server(free_udp_port(), rate_hz=600) as server:
        workflows.record_run(
            campaign, "sel", server.url, workflows.RecordOptions(markers=("RaceQuad:Marker[12]",)), frames=50
        )
    data = Campaign(campaign).read_run("sel")
    assert data.targets.target_ids == ["RaceQuad:Marker1", "RaceQuad:Marker2"]
    assert data.poses is None


def test_a_lost_connection_is_reported_within_a_second(tmp_path):
    campaign = tmp_path / "lab.h5"
    events = []
    with _server(free_udp_port(), rate_hz=300, stop_after=100) as server:
        with pytest.raises(workflows.ConnectionLost, match="connection lost") as caught:
            workflows.record_run(
                campaign, "lost", server.url, on_status=lambda s: events.append((time.time(), s))
            )
        last_sent = server.sent_at[-1]
    reported = [t for t, s in events if s.event and "connection lost" in s.event]
    assert reported
    assert reported[0] - last_sent < 1.0
    assert caught.value.result.n_frames == 100  # what came was kept
    assert Campaign(campaign).read_run("lost").targets.frames.shape[0] == 100


def test_reconnect_resumes_with_the_gap_recorded(tmp_path):
    campaign = tmp_path / "lab.h5"
    with _server(free_udp_port(), rate_hz=200, silence=(99, 1.5)) as server:
        result = workflows.record_run(
            campaign, "resumed", server.url, workflows.RecordOptions(), reconnect=True, frames=200
        )
        connects = server.connects
    assert connects >= 2  # the client asked the server again during the silence
    (gap,) = result.gaps
    assert gap[0] == 162734 + 100
    assert gap[1] == result.n_dropped > 0
    kinds = [e["event"] for e in result.events]
    assert kinds[0] == "connection lost"
    assert "resumed" in kinds
    attrs = Campaign(campaign).read_run("resumed").attrs
    assert attrs["dropped_frames"]["gaps"] == result.gaps
    assert [e["event"] for e in attrs["recording_events"]] == kinds


_RECORDER = """
import sys
from metro import workflows
workflows.record_run(sys.argv[1], "killed", sys.argv[2], workflows.RecordOptions(platform_body="RaceQuad"),
                     duration_s=60)
"""


@pytest.mark.slow  # a subprocess importing metro: ~5-11 s on 2 busy cores
def test_a_killed_recording_leaves_every_flushed_frame_and_is_recovered(tmp_path):
    campaign = tmp_path / "lab.h5"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    with _server(free_udp_port(), rate_hz=120, loop=True) as server:
        proc = subprocess.Popen([sys.executable, "-c", _RECORDER, str(campaign), server.url], env=env)
        spool = spool_path(campaign, "killed")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(list(spool.glob("[0-9]*.npz"))) < 4:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    chunks = sorted(spool.glob("[0-9]*.npz"))
    assert len(chunks) >= 4
    assert not campaign.exists()
    flushed = np.concatenate([np.load(c)["frame"] for c in chunks])
    (result,) = workflows.recover_recordings(campaign)
    assert result.stopped == "recovered"
    assert result.n_frames == len(np.unique(flushed))
    data = Campaign(campaign).read_run("killed")
    assert data.poses.frame.tolist() == np.unique(flushed).tolist()
    assert not spool.exists()


@pytest.mark.slow  # a subprocess importing metro
def test_cli_ctrl_c_keeps_what_came_and_exits_130(tmp_path):
    campaign = tmp_path / "lab.h5"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    with _server(free_udp_port(), rate_hz=120, loop=True) as server:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "metro.cli.main",
                "record",
                str(campaign),
                "--run",
                "cc",
                "--source",
                server.url,
                "--platform-body",
                "RaceQuad",
            ],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        spool = spool_path(campaign, "cc")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(list(spool.glob("[0-9]*.npz"))) < 2:
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    lines = [line for line in err.splitlines() if line.startswith("interrupted")]
    assert len(lines) == 1, err
    assert "run 'cc'" in lines[0], err
    assert "frames" in lines[0], err
    assert "Traceback" not in err
    assert Campaign(campaign).read_run("cc").poses.frame.shape[0] > 0


def test_live_view_line_labels_every_number():
    from metro.cli.record import status_line

    status = workflows.RecordStatus(
        elapsed_s=12.04,
        frames=1440,
        rate_hz=119.6,
        nominal_hz=120.0,
        dropped=3,
        markers_per_body={"Platform": 4, "Unlabeled": 1},
        platform_pose=np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]),
    )
    assert status_line(status) == (
        "record: 12.0 s; 1440 frames; 119.6 Hz received (nominal 120.0 Hz); 3 dropped; "
        "markers Platform 4, Unlabeled 1; platform x 1.00 y 2.00 z 3.00 mm, "
        "alpha 0.100 beta 0.200 gamma 0.300 deg"
    )
    lost = workflows.RecordStatus(
        elapsed_s=1.0, frames=0, rate_hz=0.0, nominal_hz=None, dropped=0, platform_pose=np.full(6, np.nan)
    )
    assert status_line(lost).endswith("(nominal not stated); 0 dropped; platform not tracked")


def test_cli_record_prints_what_it_kept_and_plain_status_lines(tmp_path):
    from click.testing import CliRunner

    from metro.cli.main import metro

    campaign = tmp_path / "lab.h5"
    with _server(free_udp_port(), rate_hz=400, drop={7}) as server:
        result = CliRunner().invoke(
            metro,
            [
                "record",
                str(campaign),
                "--run",
                "r1",
                "--source",
                server.url,
                "--platform-body",
                "RaceQuad",
                "--frames",
                "300",
            ],
        )
    assert result.exit_code == 0, result.output
    assert "run 'r1': 300 frames (162734-163034" in result.output
    assert (
        "1 dropped frame(s) in 1 gap(s); 5 targets, 1500 target rows; stored targets, poses" in result.output
    )
    again = CliRunner().invoke(
        metro, ["record", str(campaign), "--run", "r1", "--source", server.url, "--frames", "10"]
    )
    assert again.exit_code == 1
    assert "--replace" in again.output


def _motive_csv(path: Path, numbers: list[int]) -> None:
    """A Motive CSV export (format 1.21, metres, quaternions) of the given captured frames."""
    decoded = {n: _read_frame_v3(split_packet(SESSION["frames"][n - 162734])[1]) for n in numbers}
    names = [
        "RaceQuad:Marker1",
        "RaceQuad:Marker2",
        "RaceQuad:Marker3",
        "RaceQuad:Marker4",
        "RaceQuad:Marker5",
        "Unlabeled:50007",
    ]
    types = ["Rigid Body"] * 8 + ["Marker"] * 3 * len(names)
    heads = ["RaceQuad"] * 8 + [n for n in names for _ in range(3)]
    kinds = ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"] + ["Position"] * 3 * len(names)
    axes = ["X", "Y", "Z", "W", "X", "Y", "Z", ""] + ["X", "Y", "Z"] * len(names)
    lines = [
        f"Format Version,1.21,Take Name,replay,Capture Frame Rate,120.000000,Export Frame Rate,120.000000,"
        f"Total Frames in Take,{len(numbers)},Rotation Type,Quaternion,Length Units,Meters,"
        "Coordinate Space,Global",
        "",
        ",," + ",".join(types),
        ",," + ",".join(heads),
        ",," + ",".join(["1"] * len(heads)),
        ",," + ",".join(kinds),
        "Frame,Time," + ",".join(axes),
    ]
    origin = decoded[numbers[0]]["timestamp"]
    for n in numbers:
        ref = decoded[n]
        (body,) = ref["bodies"]
        cells = [*body["q"], *body["xyz"], body["error"]]
        seen = {}
        for m in ref["labeled"]:
            if not m["params"] & 1:
                seen["Unlabeled:50007" if m["model"] == 0 else f"RaceQuad:Marker{m['marker']}"] = m["xyz"]
        row = [f"{v:.9g}" for v in cells]
        for name in names:
            row += [f"{v:.9g}" for v in seen[name]] if name in seen else ["", "", ""]
        lines.append(f"{n},{ref['timestamp'] - origin:.9f}," + ",".join(row))
    path.write_text("\n".join(lines) + "\n")


def test_a_recorded_run_has_the_parts_and_values_of_the_motive_csv_ingest(tmp_path):
    campaign = tmp_path / "lab.h5"
    with _server(free_udp_port(), rate_hz=600) as server:
        workflows.record_run(
            campaign, "recorded", server.url, workflows.RecordOptions(platform_body="RaceQuad"), frames=120
        )
    csv = tmp_path / "take.csv"
    _motive_csv(csv, list(range(162734, 162734 + 120)))
    markers = workflows.ingest_run(campaign, csv, "csv_markers")
    body = workflows.ingest_run(campaign, csv, "csv_body", bodies=workflows.BodyOptions("RaceQuad"))
    assert markers.parts == ["targets"]
    assert body.parts == ["poses"]
    store = Campaign(campaign)
    recorded, from_csv, body_run = (store.read_run(r) for r in ("recorded", "csv_markers", "csv_body"))
    assert recorded.targets.target_ids == from_csv.targets.target_ids
    a = recorded.targets.data.sort_values(["frame", "target_id"]).reset_index(drop=True)
    b = from_csv.targets.data.sort_values(["frame", "target_id"]).reset_index(drop=True)
    assert a["frame"].tolist() == b["frame"].tolist()
    assert a["target_id"].astype(str).tolist() == b["target_id"].astype(str).tolist()
    np.testing.assert_allclose(a["time_s"], b["time_s"], atol=1e-9)
    np.testing.assert_allclose(a[["x_mm", "y_mm", "z_mm"]], b[["x_mm", "y_mm", "z_mm"]], rtol=1e-8)
    assert recorded.poses.frame.tolist() == body_run.poses.frame.tolist()
    np.testing.assert_allclose(recorded.poses.poses, body_run.poses.poses, rtol=1e-7, atol=1e-6)
    assert recorded.poses.parameters["pose_kind"] == body_run.poses.parameters["pose_kind"]


def _synthetic_server(port: int, n: int, rate_hz: float) -> tuple[ReplayServer, dict]:
    from natnet_replay import synthetic_session

    session = synthetic_session(n, rate_hz)
    server = ReplayServer(
        session["server_info"],
        session["model_definitions"],
        session["frames"],
        port,
        rate_hz=600,
        frame_rate_reply=session["frame_rate"],
    )
    return server, session


def test_start_trigger_when_a_body_moves_aligns_the_errors(tmp_path):
    rate = 200.0
    server, session = _synthetic_server(free_udp_port(), 200, rate)
    # independent: Body1's position in the packets (after the header, frame number, two empty
    # counts, the body count and its id; float32 m); the first frame 0.5 mm away from the first
    xyz = np.array([struct.unpack_from("<3f", f, 24) for f in session["frames"]], dtype=np.float32).astype(
        float
    )
    moved = np.nonzero(np.linalg.norm(xyz - xyz[0], axis=1) * 1000.0 > 0.5)[0][0]
    commands = tmp_path / "commands.csv"
    t = np.arange(0, 1.0, 0.005)
    commands.write_text(
        "time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg\n"
        + "".join(f"{v:.6f},100,1000,-500,0,0,0\n" for v in t)
    )
    campaign = tmp_path / "lab.h5"
    seen = []
    with server:
        result = workflows.record_run(
            campaign,
            "trig",
            server.url,
            workflows.RecordOptions(platform_body="Body1", commands=str(commands), start_body="Body1"),
            frames=200,
            on_status=seen.append,
        )
    live = [s.event for s in seen if s.event and s.event.startswith("start:")]
    assert live == [f"start: 'Body1' moved more than 0.5 mm at frame {1000 + moved}"]  # shown live too
    start = result.start
    assert moved > 20  # the body stands still for 0.1 s
    assert start["frame"] == 1000 + moved
    assert start["time_s"] == pytest.approx(moved / rate, abs=1e-9)
    assert start["align"] == f"offset={-moved / rate:.9g}"
    assert f"start at frame {1000 + moved}" in result.summary()
    assert "metro pose --align offset=" in result.summary()
    data = Campaign(campaign).read_run("trig")
    assert data.attrs["start_trigger"]["frame"] == 1000 + moved
    assert data.errors.offset_s == pytest.approx(-moved / rate, abs=1e-9)


def test_explicit_start_and_a_body_that_never_moves(tmp_path):
    campaign = tmp_path / "lab.h5"
    with _server(free_udp_port(), rate_hz=600) as server:
        result = workflows.record_run(
            campaign,
            "still",
            server.url,
            workflows.RecordOptions(start_body="RaceQuad", start_threshold_mm=50.0),
            frames=60,
        )
    assert result.start["time_s"] is None
    assert "never moved more than 50 mm" in result.summary()
    with _server(free_udp_port(), rate_hz=600) as server:
        result = workflows.record_run(
            campaign, "given", server.url, workflows.RecordOptions(start_at_s=0.1), frames=60
        )
    assert result.start["kind"] == "explicit"
    assert result.start["align"] == "offset=-0.1"


def test_cli_recover_commits_a_spool_left_behind(tmp_path):
    from click.testing import CliRunner

    from metro.cli.main import metro

    # private on purpose: the spool's crash-safe append, which metro record reaches only while recording
    from metro.metrology._stream import RecordingSpool

    campaign = tmp_path / "lab.h5"
    session = {
        "run": "left",
        "source": "natnet://127.0.0.1:1510?data_port=1511",
        "host": "127.0.0.1",
        "protocol": "NatNet 3.0.0.0",
        "server": {"application": "Motive", "version": "2.1.0.0"},
        "frame_rate_hz": 120.0,
        "models": {
            "bodies": {"2": "RaceQuad"},
            "marker_sets": {"RaceQuad": [f"Marker{i}" for i in range(1, 6)]},
        },
        "options": workflows.RecordOptions(platform_body="RaceQuad").as_dict(),
    }
    spool = RecordingSpool.create(spool_path(campaign, "left"), session)
    frames = [(time.time(), decode_frame(split_packet(d)[1], V3)) for d in SESSION["frames"][:50]]
    spool.add(frames[:30])
    spool.flush()
    spool.add(frames[35:])  # frames 30-34 never arrived
    spool.flush()
    result = CliRunner().invoke(metro, ["record", str(campaign), "--recover"])
    assert result.exit_code == 0, result.output
    assert "recovered a recording left by a crash" in result.output
    assert "45 frames (162734-162783" in result.output
    assert "5 dropped frame(s) in 1 gap(s)" in result.output
    assert not spool.folder.exists()
    assert Campaign(campaign).read_run("left").poses.frame.shape[0] == 45
    again = CliRunner().invoke(metro, ["record", str(campaign), "--recover"])
    assert "no recording left to recover" in again.output


def test_live_error_against_the_commands(tmp_path):
    server, session = _synthetic_server(free_udp_port(), 300, 200.0)
    commands = tmp_path / "commands.csv"
    commands.write_text(
        "time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg\n"
        + "".join(f"{t:.3f},-90,0,0,0,0,0\n" for t in np.arange(0, 2.0, 0.1))
    )
    seen = []
    with server:
        workflows.record_run(
            tmp_path / "lab.h5",
            "live",
            server.url,
            workflows.RecordOptions(platform_body="Body1", base_body="Body2", commands=str(commands)),
            frames=300,
            on_status=seen.append,
            status_every_s=0.05,
        )
    checked = 0
    for status in seen:
        if status.frame is None:
            continue
        packet = session["frames"][status.frame - 1000]
        # independent: the two bodies' positions (identity rotations in this stream), m
        platform = np.array(struct.unpack_from("<3f", packet, 24), dtype=np.float32).astype(float)
        base = np.array(struct.unpack_from("<3f", packet, 24 + 38), dtype=np.float32).astype(float)
        expected = np.r_[(platform - base) * 1000.0 - [-90.0, 0.0, 0.0], 0.0, 0.0, 0.0]
        np.testing.assert_allclose(status.error, expected, atol=1e-9)
        checked += 1
    assert checked >= 3
    from metro.cli.record import status_line

    assert "error vs commands x " in status_line(seen[-1])


def test_live_prediction_of_a_model_for_the_coming_second(tmp_path):
    from metro import models
    from metro.models import ModelConfig, RunSeries, load_predictor, save_predictor

    time_s = np.arange(200) / 100.0
    commanded = np.zeros((200, 6))
    commanded[:, 0] = -90.0 + 20.0 * np.sin(2 * np.pi * 0.5 * time_s)
    error = np.zeros_like(commanded)
    error[:, 0] = 0.3 + 0.01 * commanded[:, 0]
    runs = [
        RunSeries(
            name=f"r{k}",
            time_s=time_s,
            commanded=commanded * (1 + 0.1 * k),
            error=error,
            valid=np.ones(200, bool),
        )
        for k in range(3)
    ]
    model = tmp_path / "model.pt"
    save_predictor(models.train(runs, ModelConfig.for_kind("linear", epochs=6, lr_decay_epoch=4)), model)
    commands = tmp_path / "commands.csv"
    commands.write_text(
        "time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg\n"
        + "".join(f"{t:.2f},{c[0]:.6f},0,0,0,0,0\n" for t, c in zip(time_s, commanded, strict=True))
    )
    server, _ = _synthetic_server(free_udp_port(), 300, 200.0)
    seen = []
    with server:
        result = workflows.record_run(
            tmp_path / "lab.h5",
            "pred",
            server.url,
            workflows.RecordOptions(
                platform_body="Body1", base_body="Body2", commands=str(commands), model=str(model)
            ),
            frames=300,
            on_status=seen.append,
            status_every_s=0.05,
        )
    assert result.prediction_s is not None
    assert result.prediction_s > 0
    predicted = load_predictor(model).predict(time_s, commanded)  # along the commands as stored (6 decimals)
    checked = 0
    for status in seen:
        if status.frame is None:
            continue
        t = (status.frame - 1000) / 200.0  # the synthetic stream's timestamps, from its first frame
        ahead = (time_s >= t - 1e-9) & (time_s <= t + 1.0 + 1e-9)
        np.testing.assert_allclose(status.predicted_max, np.abs(predicted[ahead]).max(axis=0), atol=1e-6)
        checked += 1
    assert checked >= 3
    from metro.cli.record import status_line

    assert "predicted by the model for the next 1 s: max |x| " in status_line(seen[-1])
    assert "error vs commands" in status_line(seen[-1])  # measured and predicted shown apart


# ------------------------------------------------------------------ the client's own packets
def test_the_requests_metro_sends_are_the_real_clients_bytes():
    # the real NatNet client's connect (message 0: 256-byte name, then its two 4-byte
    # versions) and model-definition request (message 4, no payload), as captured
    # private on purpose: the client side of the NatNet handshake, to play a server in the test
    from metro.metrology._stream._natnet import (
        NAT_CONNECT,
        NAT_REQUEST_MODELDEF,
        connect_request,
        encode_packet,
    )

    real = (NATNET / "connect_packet_v3.bin").read_bytes()
    message_id, size = struct.unpack_from("<HH", real)
    assert (message_id, size, len(real)) == (NAT_CONNECT, 264, 268)
    name = real[4:260].split(b"\0", 1)[0].decode()
    versions = real[260:268]
    assert (name, versions) == ("NatNetLib", bytes([3, 0, 0, 0, 3, 0, 0, 0]))
    assert connect_request(name, (3, 0, 0, 0)) == real
    assert encode_packet(NAT_REQUEST_MODELDEF) == (NATNET / "requestmodeldef_packet_v3.bin").read_bytes()


@pytest.mark.parametrize(("name", "expected_id"), [("discovery_packet_v3.bin", 14),
                                                   ("echorequest_packet_v3.bin", 12),
                                                   ("echoresponse_packet_v3.bin", 13)])
def test_the_other_client_messages_split_into_their_header_and_payload(name, expected_id):
    # metro sends neither discovery nor echo messages; their framing is read like any packet
    real = (NATNET / name).read_bytes()
    message_id, size = struct.unpack_from("<HH", real)
    assert message_id == expected_id
    assert len(real) == 4 + size
    got_id, payload = split_packet(real)
    assert got_id == expected_id
    assert bytes(payload) == real[4:]
