"""Every file in ../shared/real-data read as it is, against an independent reading written here.

Each independent reading is a few lines of plain ``csv`` / ``str`` parsing (ezc3d directly
for C3D), so a reader bug cannot hide behind a shared helper. Coordinates must agree to
1e-3 mm on the same set of (frame, target) rows, with units and times honoured.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from metro import metrology
from metro.metrology import (
    Campaign,
    detect_format,
    pose_series_from_bodies,
    read_instrument_poses,
    read_optitrack_csv,
    read_targets,
)
from metro.workflows import export_run

TOL_MM = 1e-3


def _rows(table) -> dict[tuple[int, str], tuple[float, float, float, float]]:
    """(frame, target) -> (time, x, y, z) of a TargetTable."""
    d = table.data
    return {(int(f), str(t)): (tm, x, y, z) for f, t, tm, x, y, z in zip(
        d["frame"], d["target_id"], d["time_s"], d["x_mm"], d["y_mm"], d["z_mm"], strict=True)}


def _compare(table, expected: dict, time_tol: float = 1e-9) -> None:
    got = _rows(table)
    assert set(got) == set(expected)
    keys = sorted(expected)
    a = np.array([got[k] for k in keys])
    b = np.array([expected[k] for k in keys])
    assert np.max(np.abs(a[:, 1:] - b[:, 1:])) < TOL_MM
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < time_tol


# ---------------------------------------------------------------------------------------------- Qualisys


def test_qualisys_3d_tsv_as_qtm_writes_it(real_data):
    path = real_data / "qualisys" / "pyeyesweb_QualisysTSVExample.tsv"
    assert detect_format(path) == "qualisys-tsv"
    lines = path.read_text(encoding="utf-8").splitlines()
    names = next(line for line in lines if line.startswith("MARKER_NAMES")).rstrip("\t").split("\t")[1:]
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame\t")) + 1
    expected = {}
    for line in lines[start:]:
        cells = line.rstrip("\t").split("\t")
        frame, time = int(cells[0]) - 1, float(cells[1])
        for m, name in enumerate(names):
            xyz = cells[2 + 3 * m: 5 + 3 * m]
            if all(c.strip() for c in xyz) and any(float(c) != 0.0 for c in xyz):
                expected[(frame, name)] = (time, *map(float, xyz))
    table = read_targets(path)
    _compare(table, expected)
    assert len({f for f, _ in expected}) == 6129
    assert table.metadata["file_version"] == "2.0.0"
    assert table.metadata["time_stamp"].startswith("2024-10-29")


# ---------------------------------------------------------------------------------------------- OptiTrack


def _motive_columns(path):
    rows = list(csv.reader(path.open(encoding="utf-8")))
    settings = dict(zip(rows[0][::2], rows[0][1::2], strict=False))
    axis = next(i for i, r in enumerate(rows) if r and r[0] == "Frame")
    types, names, cats, axes = rows[2], rows[3], rows[axis - 1], rows[axis]
    return settings, types, names, cats, axes, rows[axis + 1:]


def test_optitrack_markers_as_targets(real_data):
    path = real_data / "optitrack" / "hmv-s16_sample_optitrack_take.csv"
    assert detect_format(path) == "optitrack-csv"
    settings, types, names, cats, axes, data = _motive_columns(path)
    assert settings["Length Units"] == "Meters"
    expected = {}
    for row in data:
        for c in range(2, len(axes)):
            if types[c] in ("Marker", "Rigid Body Marker") and cats[c] == "Position" and axes[c] == "X":
                xyz = row[c:c + 3]
                if all(v.strip() for v in xyz):
                    expected[(int(row[0]), names[c])] = (float(row[1]), *(1000.0 * float(v) for v in xyz))
    # unlabelled markers (each short-lived marker of a take has its own columns) are no targets: left out,
    # and said so; read on request (uncoded targets whose IDs are assigned by registration)
    table = read_targets(path)
    labelled = {key: value for key, value in expected.items() if not key[1].startswith("Unlabeled")}
    _compare(table, labelled)
    assert "Rigid Body 1_1" in table.target_ids
    assert "Rigid Body 1:Marker1" in table.target_ids
    assert not any(t.startswith("Unlabeled") for t in table.target_ids)
    assert any("6 unlabelled marker(s)" in w for w in table.warnings), table.warnings
    assert table.metadata["target_types"]["Rigid Body 1_1"] == "Rigid Body Marker"
    everything = read_optitrack_csv(path, include_unlabeled=True)
    _compare(everything, expected)
    assert "Unlabeled:108" in everything.target_ids
    chosen = {"Rigid Body 1:Marker2", "Rigid Body 1_1"}
    only = read_optitrack_csv(path, targets=sorted(chosen))
    _compare(only, {key: value for key, value in expected.items() if key[1] in chosen})


def _quat_to_matrix(x, y, z, w):
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _matrix_of_pose(alpha, beta, gamma):
    """R = Rz(gamma) Ry(beta) Rx(alpha), written out here (degrees)."""
    a, b, g = (math.radians(v) for v in (alpha, beta, gamma))
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(g), -math.sin(g), 0], [math.sin(g), math.cos(g), 0], [0, 0, 1]])
    return rz @ ry @ rx


def test_optitrack_rigid_body_as_poses_through_store_and_export(real_data, tmp_path):
    path = real_data / "optitrack" / "hmv-s16_sample_optitrack_take.csv"
    settings, types, names, cats, axes, data = _motive_columns(path)
    assert settings["Rotation Type"] == "Quaternion"
    rot = next(c for c in range(len(axes)) if types[c] == "Rigid Body" and cats[c] == "Rotation")
    pos = next(c for c in range(len(axes)) if types[c] == "Rigid Body" and cats[c] == "Position")
    assert axes[rot:rot + 4] == ["X", "Y", "Z", "W"]
    assert axes[pos:pos + 3] == ["X", "Y", "Z"]

    bodies = read_instrument_poses(path)
    assert list(bodies) == ["Rigid Body 1"]
    body = bodies["Rigid Body 1"]
    assert body.tracked.all()
    assert len(body) == len(data) == 250
    series = pose_series_from_bodies(body)
    assert series.parameters["pose_kind"] == "platform2instrument"
    store = tmp_path / "c.h5"
    Campaign.create(store)
    Campaign(store).write_run("motive", poses=series)
    out = export_run(store, "motive", "poses", tmp_path / "poses.csv")
    exported = list(csv.DictReader(out.open(encoding="utf-8")))
    assert len(exported) == len(data)
    for row, line in zip(data, exported, strict=True):
        assert int(line["frame"]) == int(row[0])
        assert float(line["time_s"]) == pytest.approx(float(row[1]), abs=1e-9)
        for k, axis in enumerate("xyz"):
            assert float(line[f"{axis}_mm"]) == pytest.approx(1000.0 * float(row[pos + k]), abs=TOL_MM)
        expected = _quat_to_matrix(*(float(v) for v in row[rot:rot + 4]))
        got = _matrix_of_pose(float(line["alpha_deg"]), float(line["beta_deg"]), float(line["gamma_deg"]))
        assert np.max(np.abs(got - expected)) < 1e-9


# ---------------------------------------------------------------------------------------------- tracker


def _tracker_log(path):
    text = path.read_bytes().replace(b"\x00", b"").decode("utf-8")
    rows = list(csv.reader(text.splitlines(), delimiter=";"))
    header = rows[0]
    return header, [[c.replace(",", ".") for c in r] for r in rows[1:] if r]


TRACKER_LOGS = ["ipa_Series_D_measurements_iso_cubes.csv", "ipa_Series_D_calibration_handeye.csv"]


@pytest.mark.parametrize("name", TRACKER_LOGS)
def test_tracker_logs_as_targets_and_poses(real_data, name):
    path = real_data / "tracker" / name
    assert detect_format(path) == "tracker-csv"
    header, rows = _tracker_log(path)
    col = {h: i for i, h in enumerate(header)}
    expected = {(i, "probe"): (float(i), *(float(r[col[f"measurement_{a}"]]) for a in "xyz"))
                for i, r in enumerate(rows)}
    table = read_targets(path, target_id="probe")
    _compare(table, expected)
    sigma = table.data[["sigma_x_mm", "sigma_y_mm", "sigma_z_mm"]].to_numpy()
    np.testing.assert_allclose(sigma, [[float(r[col[f"measurement_std_{a}"]]) for a in "xyz"] for r in rows])
    assert any("no usable time stamps" in w for w in table.warnings)
    if "handeye" in name:
        assert any("end in NUL bytes" in w for w in table.warnings)
    assert "temperature_c" in table.metadata["conditions"]

    body = read_instrument_poses(path, target_id="probe")["probe"]
    angles = np.array([[float(r[col[f"measurement_r{a}"]]) for a in "xyz"] for r in rows])
    for pose, (rx, ry, rz) in zip(body.poses, angles, strict=True):  # moving axes: R = Rx Ry Rz
        expected = (_matrix_of_pose(rx, 0.0, 0.0) @ _matrix_of_pose(0.0, ry, 0.0)
                    @ _matrix_of_pose(0.0, 0.0, rz))
        assert np.max(np.abs(_matrix_of_pose(*pose[3:]) - expected)) < 1e-9
    np.testing.assert_allclose(body.sigma[:, 3:], [[float(r[col[f"measurement_std_r{a}"]]) for a in "xyz"]
                                                   for r in rows])
    np.testing.assert_allclose(body.conditions["temperature_c"],
                               [float(r[col["measurement_temperature"]]) for r in rows])
    if "Goal x" in col:  # the commanded poses: m and rad in the log, mm and deg read
        commands = metrology.read_tracker_commands(path)
        goal = np.array([[float(r[col[f"Goal {k}"]]) for k in ("x", "y", "z", "roll", "pitch", "yaw")]
                         for r in rows])
        np.testing.assert_allclose(commands.poses[:, :3], goal[:, :3] * 1000.0, atol=1e-9)
        np.testing.assert_allclose(commands.poses[:, 3:], np.degrees(goal[:, 3:]), atol=1e-9)
        np.testing.assert_allclose(commands.time_s, np.arange(len(rows)))
    else:
        with pytest.raises(metrology.IngestError, match="no commanded pose columns"):
            metrology.read_tracker_commands(path)


# ---------------------------------------------------------------------------------------------- Vicon, C3D


def test_vicon_trajectories_csv(real_data):
    path = real_data / "vicon" / "pyomeca_markers.csv"
    rows = list(csv.reader(path.open(encoding="utf-8")))
    rate = float(rows[1][0])
    names, axes, units = rows[2], rows[3], rows[4]
    assert set(u for u in units[2:] if u) == {"mm"}
    expected = {}
    for row in rows[5:]:
        if not row or not row[0].strip():
            continue
        frame = int(row[0]) - 1
        for c in range(2, len(axes)):
            if axes[c] == "X" and all(v.strip() for v in row[c:c + 3]):
                expected[(frame, names[c])] = (frame / rate, *map(float, row[c:c + 3]))
    _compare(read_targets(path), expected)


C3D_FILES = ["Optotrak.c3d", "Qualisys.c3d", "Vicon.c3d", "kst_c3dorg_Sample01_Eb015pr.c3d",
             "kst_c3dorg_Sample02_dec_int.c3d", "kst_kinematics_tennis_serve_nan.c3d",
             "kst_duplicate_labels.c3d"]


@pytest.mark.parametrize("name", C3D_FILES)
def test_c3d_against_ezc3d(real_data, name):
    import ezc3d

    path = real_data / "c3d" / name
    c3d = ezc3d.c3d(str(path), extract_forceplat_data=False)
    point = c3d["parameters"]["POINT"]
    labels = [str(s).strip() for s in point["LABELS"]["value"]]
    k = 2
    while f"LABELS{k}" in point:
        labels += [str(s).strip() for s in point[f"LABELS{k}"]["value"]]
        k += 1
    xyz = np.asarray(c3d["data"]["points"])[:3]
    labels = labels[:xyz.shape[1]]
    seen: dict[str, int] = {}
    ids = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        ids.append(label if seen[label] == 1 else f"{label}#{seen[label]}")
    unit = str(point["UNITS"]["value"][0]).strip() if point["UNITS"]["value"] else "mm"
    scale = {"mm": 1.0, "m": 1000.0, "cm": 10.0}[unit]
    rate = float(point["RATE"]["value"][0])
    first = int(c3d["header"]["points"]["first_frame"])
    residual = np.asarray(c3d["data"]["meta_points"]["residuals"])[0]
    expected = {}
    for f in range(xyz.shape[2]):
        for m, label in enumerate(ids):
            v = xyz[:, m, f]
            if np.isfinite(v).all() and residual[m, f] >= 0:
                expected[(first + f, label)] = ((first + f) / rate, *(float(c) * scale for c in v))
    if name == "Optotrak.c3d":
        # a cut real file: its header (bytes 8-9, the last frame) and POINT:FRAMES say 1149 frames, its data
        # block holds 29 (54 points x 16 bytes x 29 = the bytes after DATA_START): refused unless accepted
        assert int.from_bytes(path.read_bytes()[8:10], "little") == 1149
        with pytest.raises(metrology.TruncatedFileError,
                           match="declares 1149 frame.s. but the file holds 29"):
            read_targets(path)
        table = read_targets(path, accept_truncated=True)
        assert table.metadata["truncated"] == [{"path": str(path),
                                                "field": "the header's frame range 1 to 1149",
                                                "declared_frames": 1149, "found_frames": 29}]
    else:
        table = read_targets(path)
    _compare(table, expected)
    if name == "kst_duplicate_labels.c3d":
        assert any("POINT:LABELS repeat" in w for w in table.warnings)
    if name == "Qualisys.c3d":
        assert table.data["frame"].min() == 704


def test_every_real_file_is_covered(real_data):
    covered = {"pyeyesweb_QualisysTSVExample.tsv", "hmv-s16_sample_optitrack_take.csv", "pyomeca_markers.csv",
               "ipa_Series_D_measurements_iso_cubes.csv", "ipa_Series_D_calibration_handeye.csv", *C3D_FILES}
    on_disk = {p.name for p in real_data.rglob("*") if p.is_file() and p.suffix in (".c3d", ".csv", ".tsv")}
    assert on_disk == covered


def test_public_api_names():
    for name in ("InstrumentPoses", "pose_series_from_bodies", "read_instrument_poses", "read_optitrack_csv",
                 "read_qualisys_6d_tsv", "read_tracker_csv", "write_tracker_csv", "POSE_FORMATS"):
        assert hasattr(metrology, name)
