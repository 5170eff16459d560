"""Qualisys TSV, Vicon CSV, per-epoch files and C3D: round trips, vendor variants, detection, real files."""

from pathlib import Path

import numpy as np
import pytest

from metro.metrology import (
    IngestError,
    TargetTable,
    detect_format,
    read_c3d,
    read_points_per_epoch,
    read_qualisys_tsv,
    read_targets,
    read_vicon_csv,
    write_c3d,
    write_points_per_epoch,
    write_qualisys_tsv,
    write_vicon_csv,
)

DATA = Path(__file__).resolve().parent / "data" / "io"
IDS = ["B1", "B2", "B3", "B4", "P1", "P2", "P3", "P4"]


@pytest.fixture
def table_and_truth(rng):
    n_frames = 30
    xyz = rng.normal(size=(n_frames, len(IDS), 3)) * 400.0 + np.array([0.0, 0.0, 3000.0])
    sigma = np.abs(rng.normal(size=xyz.shape)) * 0.01
    visible = rng.random((n_frames, len(IDS))) < 0.85
    visible[0] = True
    time_s = np.arange(n_frames) / 100.0
    table = TargetTable.from_arrays(np.arange(n_frames), time_s, IDS, xyz, sigma, visible)
    return table, np.where(visible[:, :, None], xyz, np.nan), np.where(visible[:, :, None], sigma, np.nan)


def _check(back, expected, tolerance_mm=1e-9):
    arrays = back.as_arrays(IDS)
    assert np.array_equal(np.isnan(arrays.xyz_mm), np.isnan(expected))
    assert np.nanmax(np.abs(arrays.xyz_mm - expected)) < tolerance_mm
    np.testing.assert_array_equal(arrays.frame, np.arange(len(expected)))
    np.testing.assert_allclose(arrays.time_s, np.arange(len(expected)) / 100.0, atol=1e-12)
    return arrays


@pytest.mark.parametrize("missing", ["zeros", "empty"])
def test_qualisys_round_trip(tmp_path, table_and_truth, missing):
    table, expected, _ = table_and_truth
    path = write_qualisys_tsv(table, tmp_path / "run.tsv", ids=IDS, missing=missing)
    assert detect_format(path) == "qualisys-tsv"
    back = read_targets(path)
    assert back.format == "qualisys-tsv"
    _check(back, expected)
    assert back.target_ids[:4] == IDS[:4]


def test_qualisys_old_export_without_column_header():
    table = read_qualisys_tsv(DATA / "qualisys_old_no_header.tsv")
    arrays = table.as_arrays(["P1", "P2", "P3"])
    np.testing.assert_allclose(arrays.time_s, [0.0, 0.02, 0.04])
    assert np.isnan(arrays.xyz_mm[1, 1]).all()  # an all-zero triple is a gap, not a point at the origin
    assert arrays.xyz_mm[2, 2, 0] == pytest.approx(-198.0)
    assert any("P2 absent in 1" in w for w in table.warnings)


def test_vicon_round_trip_with_subject_prefix(tmp_path, table_and_truth):
    table, expected, _ = table_and_truth
    path = write_vicon_csv(table, tmp_path / "run.csv", ids=IDS, subject="hexapod")
    assert detect_format(path) == "vicon-csv"
    kept = read_targets(path)
    assert kept.target_ids[0] == "hexapod:B1"
    back = read_targets(path, strip_prefix=True)
    _check(back, expected)


def test_vicon_with_devices_block_metres_and_gaps():
    path = DATA / "vicon_devices_then_trajectories_m.csv"
    assert detect_format(path) == "vicon-csv"
    table = read_vicon_csv(path, strip_prefix=True)
    arrays = table.as_arrays(["P1", "P2", "P3"])
    np.testing.assert_array_equal(arrays.frame, [100, 101, 102])
    np.testing.assert_allclose(arrays.time_s, [1.0, 1.01, 1.02])
    np.testing.assert_allclose(arrays.xyz_mm[0, 1], [17.4, 199.2, 600.0])
    assert np.isnan(arrays.xyz_mm[1, 1]).all()
    with pytest.raises(IngestError, match="the unit row says 'm' but units='mm'"):
        read_vicon_csv(path, units="mm")


def test_points_per_epoch_round_trip_directory_and_glob(tmp_path, table_and_truth):
    table, expected, sigma = table_and_truth
    files = write_points_per_epoch(table, tmp_path / "epochs")
    assert len(files) == 30
    assert detect_format(tmp_path / "epochs") == "points-per-epoch"
    back = read_targets(tmp_path / "epochs")
    assert back.format == "points-per-epoch"
    arrays = _check(back, expected)
    assert np.nanmax(np.abs(arrays.sigma_mm - sigma)) < 1e-9
    globbed = read_targets(str(tmp_path / "epochs" / "epoch_00000*.txt"))
    assert len(globbed.frames) == 10
    listed = read_targets([files[3], files[1]])
    np.testing.assert_array_equal(listed.frames, [1, 3])


def test_points_per_epoch_time_from_file_name_or_rate(tmp_path):
    folder = tmp_path / "epochs"
    folder.mkdir()
    for k in range(3):
        (folder / f"img_{k + 7:03d}_t{k * 0.5:.2f}s.txt").write_text(
            f"P1 {200 + k} 0 600\nP2 17.4 199.2 600\nP3 -200 0 600\n")
    table = read_points_per_epoch(folder)
    arrays = table.as_arrays(["P1", "P2", "P3"])
    np.testing.assert_array_equal(arrays.frame, [7, 8, 9])
    np.testing.assert_allclose(arrays.time_s, [0.0, 0.5, 1.0])
    plain = tmp_path / "plain"
    plain.mkdir()
    for k in range(2):
        (plain / f"pts{k}.txt").write_text("P1 200 0 600\nP2 17.4 199.2 600\nP3 -200 0 600\n")
    with pytest.raises(IngestError, match="no time"):
        read_points_per_epoch(plain)
    np.testing.assert_allclose(read_points_per_epoch(plain, rate_hz=4.0).as_arrays().time_s, [0.0, 0.25])


def test_c3d_round_trip_keeps_float32_precision(tmp_path, table_and_truth):
    table, expected, _ = table_and_truth
    path = write_c3d(table, tmp_path / "run.c3d", ids=IDS)
    assert detect_format(path) == "c3d"
    back = read_targets(path)
    # C3D stores float32: the round trip is exact to float32 rounding (half an ulp) ...
    arrays = _check(back, expected, tolerance_mm=np.spacing(np.float32(4096.0)))
    assert np.array_equal(arrays.xyz_mm[np.isfinite(arrays.xyz_mm)],
                          expected[np.isfinite(expected)].astype(np.float32).astype(float))
    # ... and exact to 1e-9 mm for coordinates that float32 represents.
    representable = TargetTable.from_arrays(
        np.arange(len(expected)), np.arange(len(expected)) / 100.0, IDS,
        expected.astype(np.float32).astype(float))
    _check(read_c3d(write_c3d(representable, tmp_path / "exact.c3d", ids=IDS)),
           expected.astype(np.float32).astype(float))


def test_c3d_first_frame_and_time_offset(tmp_path, table_and_truth):
    table, expected, _ = table_and_truth
    shifted = TargetTable.from_arrays(np.arange(30) + 704, (np.arange(30) + 704) / 100.0, IDS,
                                      expected)
    back = read_c3d(write_c3d(shifted, tmp_path / "shifted.c3d", ids=IDS))
    np.testing.assert_array_equal(back.frames, np.arange(30) + 704)
    assert back.data["time_s"].iloc[0] == pytest.approx(7.04)


def test_formats_that_store_a_rate_need_uniform_sampling(tmp_path):
    table = TargetTable.from_arrays([0, 1, 2], [0.0, 0.1, 0.35], ["A", "B", "C"], np.ones((3, 3, 3)) * 100)
    for writer in (write_c3d, write_qualisys_tsv, write_vicon_csv):
        with pytest.raises(IngestError, match="not uniformly sampled"):
            writer(table, tmp_path / "x.out")
    assert list(tmp_path.iterdir()) == []


def test_read_targets_rejects_unknown_format_and_misused_options(tmp_path, table_and_truth):
    table, *_ = table_and_truth
    path = write_qualisys_tsv(table, tmp_path / "run.tsv")
    with pytest.raises(IngestError, match="not one of points, points-per-epoch"):
        read_targets(path, format="excel")
    with pytest.raises(IngestError, match="columns= applies to the points formats only"):
        read_targets(path, columns="x=X")
    with pytest.raises(IngestError, match="reads one file"):
        read_targets([path, path], format="qualisys-tsv")
    with pytest.raises(IngestError, match="no such file"):
        read_targets(tmp_path / "absent.csv")


# --------------------------------------------------------------------------- real C3D files
def test_real_optotrak_c3d_nan_points_are_absent(real_data):
    table = read_c3d(real_data / "c3d" / "Optotrak.c3d", accept_truncated=True)  # declares 1149 frames
    assert len(table.frames) == 29
    assert table.frames[0] == 0
    assert np.diff(table.as_arrays().time_s) == pytest.approx(np.full(28, 1 / 30))
    assert len(table) == 54 * 29 - 59  # 177 NaN coordinates = 59 missing points (residual -1)
    assert np.isfinite(table.data[["x_mm", "y_mm", "z_mm"]].to_numpy()).all()
    assert not (table.data[["x_mm", "y_mm", "z_mm"]] == 0).all(axis=1).any()
    assert any("2 declared target(s) never visible" in w for w in table.warnings)


def test_real_qualisys_c3d_first_frame_704(real_data):
    table = read_c3d(real_data / "c3d" / "Qualisys.c3d")
    arrays = table.as_arrays()
    assert arrays.frame[0] == 704
    assert arrays.frame[-1] == 1043
    assert len(arrays.frame) == 340
    assert arrays.time_s[0] == pytest.approx(704 / 200.0)
    assert np.diff(arrays.time_s) == pytest.approx(np.full(339, 1 / 200.0))
    assert len(table.target_ids) == 55
    assert table.target_ids[0] == "L_IAS"


def test_real_vicon_c3d_labels_kept_or_stripped(real_data):
    path = real_data / "c3d" / "Vicon.c3d"
    table = read_c3d(path)
    assert len(table.frames) == 580
    assert table.as_arrays().time_s[1] == pytest.approx(0.01)
    assert "boite:gauche_ext" in table.target_ids
    assert len(table.target_ids) == 51
    assert len(table) == 51 * 580 - 305
    stripped = read_targets(path, strip_prefix=True)
    assert "gauche_ext" in stripped.target_ids
    np.testing.assert_array_equal(stripped.as_arrays(["gauche_ext"]).xyz_mm,
                                  table.as_arrays(["boite:gauche_ext"]).xyz_mm)


def test_real_c3d_rewritten_and_read_back(tmp_path, real_data):
    table = read_c3d(real_data / "c3d" / "Qualisys.c3d")
    back = read_c3d(write_c3d(table, tmp_path / "copy.c3d"))
    assert back.target_ids == table.target_ids
    np.testing.assert_array_equal(back.frames, table.frames)
    np.testing.assert_array_equal(back.as_arrays().xyz_mm, table.as_arrays().xyz_mm)  # float32 both ways


def test_sample_exports_agree_across_formats(repo):
    from metro.kinematics import TargetLayout

    folder = repo / "sample_data" / "exports"
    layout = TargetLayout.from_toml(folder / "layout.toml")
    reference = read_targets(folder / "targets_points.csv").as_arrays(layout.target_ids)
    names = {"targets_points.csv": "points", "targets_epochs": "points-per-epoch",
             "targets_qualisys.tsv": "qualisys-tsv", "targets_vicon.csv": "vicon-csv", "targets.c3d": "c3d",
             "targets_uncoded.csv": "points"}
    tolerances = {"targets.c3d": np.spacing(np.float32(4096.0)), "targets_uncoded.csv": 5e-5 + 1e-9}
    for name, fmt in names.items():
        table = read_targets(folder / name, layout=layout)
        assert table.format == fmt
        arrays = table.as_arrays(layout.target_ids)
        assert np.array_equal(np.isnan(arrays.xyz_mm), np.isnan(reference.xyz_mm)), name
        assert np.nanmax(np.abs(arrays.xyz_mm - reference.xyz_mm)) <= tolerances.get(name, 1e-9), name
        assert any("P3 absent in 3" in w for w in table.warnings), name


def test_detection_by_content_not_by_name(tmp_path, table_and_truth):
    table, *_ = table_and_truth
    c3d = write_c3d(table, tmp_path / "run.c3d")
    renamed = tmp_path / "run.dat"
    renamed.write_bytes(c3d.read_bytes())
    assert detect_format(renamed) == "c3d"
    tsv = write_qualisys_tsv(table, tmp_path / "qtm.txt")
    assert detect_format(tsv) == "qualisys-tsv"
    vicon = write_vicon_csv(table, tmp_path / "vicon.txt")
    assert detect_format(vicon) == "vicon-csv"
    assert detect_format(str(tmp_path / "*.txt")) == "points-per-epoch"
    assert len(read_targets(renamed).frames) == 30


def test_c3d_in_metres_and_residual_minus_one(tmp_path):
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [50.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ("P1", "P2", "P3")
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["m"]
    points = np.ones((4, 3, 4))
    points[:3] = np.array([[0.25], [0.5], [2.0]])[:, :, None] * np.arange(1, 4)[None, :, None]
    residuals = np.zeros((1, 3, 4))
    residuals[0, 1, 2] = -1.0  # invalid although its coordinates are finite
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"] = {"residuals": residuals}
    c3d.write(str(tmp_path / "metres.c3d"))
    table = read_c3d(tmp_path / "metres.c3d")
    arrays = table.as_arrays(["P1", "P2", "P3"])
    np.testing.assert_allclose(arrays.xyz_mm[0, 2], [750.0, 1500.0, 6000.0])
    assert np.isnan(arrays.xyz_mm[2, 1]).all()
    assert len(table) == 11
    np.testing.assert_allclose(arrays.time_s, [0.0, 0.02, 0.04, 0.06])
    with pytest.raises(IngestError, match="POINT:UNITS is 'm' but units='mm'"):
        read_c3d(tmp_path / "metres.c3d", units="mm")
