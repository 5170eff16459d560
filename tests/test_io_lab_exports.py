"""Exports labs have (issue #26): QTM Type columns, OptiTrack-written C3D, TRC, wide Motive takes, truncation.

Every value is checked against an independent reading written here (csv / struct parses
of the files, not metro's readers). Where no real file of a kind exists in
``../shared/real-data`` (QTM with Type columns, Motive C3D), the test builds one from a
real file by adding exactly the feature the vendor writes, and says how.
"""

from __future__ import annotations

import csv
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from metro import kinematics, metrology
from metro.cli.main import metro
from metro.metrology import IngestError, TruncatedFileError, read_targets

REPO = Path(__file__).resolve().parent.parent


def invoke(*args):
    return CliRunner().invoke(metro, [str(a) for a in args], catch_exceptions=False)


def _rows(table) -> dict:
    data = table.data
    return {(int(f), str(i)): (float(t), float(x), float(y), float(z))
            for f, t, i, x, y, z in zip(data["frame"], data["time_s"], data["target_id"], data["x_mm"],
                                        data["y_mm"], data["z_mm"], strict=True)}


def _compare(table, expected: dict, tol: float = 1e-9) -> None:
    got = _rows(table)
    assert set(got) == set(expected)
    keys = sorted(expected)
    np.testing.assert_allclose(np.array([got[k] for k in keys]), np.array([expected[k] for k in keys]),
                               rtol=1e-12, atol=tol)


# --------------------------------------------------------------------------------------- QTM Type columns
QTM_TYPES = {"measured": 0, "gap-filled": 1, "virtual": 2, "edited": 3}


def _qtm_with_types(source: Path, out: Path, types: dict[str, callable],
                    residual: tuple[str, ...] = ()) -> Path:
    """Copy a QTM 3D TSV, adding a ``<name> Type`` column after the Z of the markers in ``types``.

    This is how QTM lays out a TSV exported with "Include type information": one Type
    column beside each marker's coordinates, one cell per frame naming the trajectory type
    of that sample (QTM manual: Measured, Gap-filled, Virtual, Edited); ``types[name](frame)``
    gives the cell. Markers in ``residual`` also get a ``<name> Residual`` column. A missing
    sample (``0 0 0``) gets an empty Type cell.
    """
    lines = source.read_text(encoding="utf-8").splitlines()
    header_at = next(i for i, line in enumerate(lines) if line.startswith("Frame\t"))
    columns = lines[header_at].rstrip("\t").split("\t")
    names = [c[:-2] for c in columns if c.endswith(" X")]
    out_lines = lines[:header_at]
    new_header = columns[:2]
    for name in names:
        new_header += [f"{name} {a}" for a in "XYZ"]
        if name in types:
            new_header.append(f"{name} Type")
        if name in residual:
            new_header.append(f"{name} Residual")
    out_lines.append("\t".join(new_header) + "\t")
    for line in lines[header_at + 1:]:
        fields = line.rstrip("\t").split("\t")
        row = fields[:2]
        for m, name in enumerate(names):
            xyz = fields[2 + 3 * m:5 + 3 * m]
            row += xyz
            missing = all(float(v) == 0.0 for v in xyz)
            if name in types:
                row.append("" if missing else types[name](int(fields[0])))
            if name in residual:
                row.append("" if missing else "0.512")
        out_lines.append("\t".join(row))
    out.write_text("\n".join(out_lines) + "\n", encoding="utf-8")
    return out


def _independent_types(path: Path) -> tuple[dict, dict]:
    """Rows and per-row type code of a QTM TSV with Type columns, by csv (QTM frame - 1, as metro stores)."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle, delimiter="\t"))
    header_at = next(i for i, r in enumerate(rows) if r and r[0] == "Frame")
    columns = [c for c in rows[header_at] if c]
    expected, codes = {}, {}
    for row in rows[header_at + 1:]:
        frame, time_s = int(row[0]) - 1, float(row[1])
        for c, label in enumerate(columns):
            if not label.endswith(" X"):
                continue
            name = label[:-2]
            xyz = [float(v) for v in row[c:c + 3]]
            if all(v == 0.0 for v in xyz):
                continue
            expected[(frame, name)] = (time_s, *xyz)
            if f"{name} Type" in columns:
                codes[(frame, name)] = QTM_TYPES[row[columns.index(f"{name} Type")].lower()]
            else:
                codes[(frame, name)] = 255
    return expected, codes


def test_qtm_type_and_residual_columns_of_the_real_export(real_data, tmp_path):
    source = real_data / "qualisys" / "pyeyesweb_QualisysTSVExample.tsv"
    path = _qtm_with_types(source, tmp_path / "typed.tsv", {
        "RWristOut": lambda f: "Gap-filled" if 100 <= f < 150 else "Measured",
        "RElbowOut": lambda f: "Virtual" if 200 <= f < 210 else ("Edited" if f == 300 else "Measured"),
        "Chest": lambda f: "measured",
    }, residual=("RWristOut", "RWristIn"))  # a mix: Type without Residual, both, Residual only, neither
    assert metrology.detect_format(path) == "qualisys-tsv"
    table = read_targets(path)
    expected, codes = _independent_types(path)
    _compare(table, expected)
    got = {(int(f), str(i)): int(c) for f, i, c in zip(table.data["frame"], table.data["target_id"],
                                                         table.data["sample_type"], strict=True)}
    assert got == codes
    counts = np.bincount(table.data["sample_type"].to_numpy(), minlength=256)
    assert counts[1] == 50
    assert counts[2] == 10
    assert counts[3] == 1
    measured, excluded = table.measured_only()
    assert excluded == {"gap-filled": 50, "virtual": 10, "edited": 1, "not stated": int(counts[255])}
    assert len(measured) == int(counts[0])
    # the same coordinates as the export without the Type columns
    _compare(read_targets(source), expected)


def test_qtm_unknown_type_names_line_and_column(real_data, tmp_path):
    source = real_data / "qualisys" / "pyeyesweb_QualisysTSVExample.tsv"
    path = _qtm_with_types(source, tmp_path / "bad.tsv", {"RWristIn": lambda f: "Guessed" if f == 7 else
                                                          "Measured"})
    with pytest.raises(IngestError, match=r"line 18, column 9 \('RWristIn' Type\): 'Guessed' is not a QTM "
                                          r"trajectory type"):
        read_targets(path)


def test_qtm_column_that_is_neither_coordinate_type_nor_residual_is_refused(real_data, tmp_path):
    text = (real_data / "qualisys" / "pyeyesweb_QualisysTSVExample.tsv").read_text(encoding="utf-8")
    path = tmp_path / "odd.tsv"
    path.write_text(text.replace("Chest Z\t", "Chest Z\tChest Colour\t", 1), encoding="utf-8")
    with pytest.raises(IngestError, match="'Chest Colour' are not the coordinates, Type or Residual"):
        read_targets(path)


@pytest.fixture(scope="module")
def typed_sim(tmp_path_factory):
    """A simulated run (100 frames) as a QTM TSV with Type columns: P1 gap-filled in 30 frames, B2 virtual
    in 10."""
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.circle_trajectory("xy", 20.0, 1.0, cycles=1, samples_per_cycle=100, center=robot)
    result = kinematics.simulate(robot, trajectory, seed=5)
    out = tmp_path_factory.mktemp("typed")
    paths = metrology.write_simulated_run(result, out, formats=["qualisys-tsv"])
    typed = _qtm_with_types(paths["qualisys-tsv"], out / "typed.tsv", {
        "P1": lambda f: "Gap-filled" if 30 <= f < 60 else "Measured",
        "B2": lambda f: "Virtual" if 70 <= f < 80 else "Measured",
        **{name: (lambda f: "Measured") for name in ("B1", "B3", "B4", "P2", "P3", "P4")},
    })
    robot_path = out / "robot.toml"
    robot_path.write_text(robot.to_toml(), encoding="utf-8")
    return {"typed": typed, "paths": paths, "robot": robot_path}


def test_pose_measured_only_excludes_and_counts(typed_sim, tmp_path):
    campaign = tmp_path / "c.h5"
    paths = typed_sim["paths"]
    run = invoke("ingest", typed_sim["typed"], "-o", campaign, "--run", "r", "--layout", paths["layout"],
                 "--robot", typed_sim["robot"], "--commands", paths["commands"])
    assert run.exit_code == 0, run.output
    import h5py

    with h5py.File(campaign, "r") as handle:
        stored = handle["runs/r/targets/sample_type"]
        assert stored.attrs["unit"] == "1"
        assert int((stored[...] == 1).sum()) == 30
        assert int((stored[...] == 2).sum()) == 10
    back = metrology.Campaign(campaign).read_run("r").targets
    assert int((back.data["sample_type"] == 0).sum()) == len(back) - 40
    every = invoke("pose", campaign, "--run", "r")
    assert every.exit_code == 0, every.output
    only = invoke("pose", campaign, "--run", "r", "--measured-only", "--replace")
    assert only.exit_code == 0, only.output
    assert "measured samples only: 40 target sample(s) left out (gap-filled 30, virtual 10)" in only.output
    data = metrology.Campaign(campaign).read_run("r")
    params = data.attrs["pose_provenance"]["parameters"]
    assert params["measured_only"] == {"excluded_samples": {"gap-filled": 30, "virtual": 10},
                                       "excluded_total": 40}
    # P1 (platform) gap-filled in frames 29-58 (QTM frames 30-59): 3 platform targets left, an exact fit;
    # B2 (base) virtual in frames 69-78: 3 base targets there
    flags = data.poses.flags
    assert (flags[29:59] & 2048).all()
    assert not (flags[:29] & 2048).any()
    assert not (flags[59:] & 2048).any()
    assert (flags[69:79] & 1024).all()
    assert not (flags[:69] & 1024).any()


def test_pose_measured_only_refused_without_type_columns(typed_sim, tmp_path):
    campaign = tmp_path / "c.h5"
    paths = typed_sim["paths"]
    assert invoke("ingest", paths["qualisys-tsv"], "-o", campaign, "--run", "r", "--layout",
                  paths["layout"]).exit_code == 0
    result = CliRunner().invoke(metro, ["pose", str(campaign), "--run", "r", "--measured-only"])
    assert result.exit_code != 0
    assert "measured-only poses asked for, but" in result.output
    assert "states no sample type" in result.output
    assert "Traceback" not in result.output


# --------------------------------------------------------------------------------------- C3D
def _walk_parameters(data: bytes) -> list[dict]:
    """The parameter records of an Intel C3D (written here from the c3d.org layout, not metro's walker)."""
    records, position = [], (data[0] - 1) * 512 + 4
    while True:
        n_name = struct.unpack("<b", data[position:position + 1])[0]
        if n_name == 0:
            return records
        ident = struct.unpack("<b", data[position + 1:position + 2])[0]
        name = data[position + 2:position + 2 + abs(n_name)].decode("latin-1")
        offset_at = position + 2 + abs(n_name)
        offset = struct.unpack("<H", data[offset_at:offset_at + 2])[0]
        end = offset_at + 2
        if ident > 0:
            size = abs(struct.unpack("<b", data[end:end + 1])[0])
            dims = list(data[end + 2:end + 2 + data[end + 1]])
            end += 2 + len(dims) + size * math.prod(dims)
        end += 1 + data[end]
        records.append({"name": name, "group": ident < 0, "offset_at": offset_at, "offset": offset,
                        "end": end})
        if offset == 0:
            return records
        position = offset_at + offset


def _float_points(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """(F, n, 3) coordinates and (F, n) residual words of an Intel float C3D without analog data."""
    n_points = struct.unpack("<H", data[2:4])[0]
    first, last = struct.unpack("<HH", data[6:10])
    assert struct.unpack("<f", data[12:16])[0] < 0  # float storage
    start = (struct.unpack("<H", data[16:18])[0] - 1) * 512
    block = np.frombuffer(data, dtype="<f4", count=(last - first + 1) * n_points * 4, offset=start)
    block = block.reshape(last - first + 1, n_points, 4)
    return block[:, :, :3].astype(float), block[:, :, 3].astype(float)


def test_motive_c3d_with_a_misplaced_parameter_offset_is_read_with_a_warning(real_data, tmp_path):
    """ezc3d issue 233: Motive's C3D files fail ezc3d's check that every parameter record's
    offset-to-next word lands on the next record (src/Parameters.cpp, "Bad c3d formatting";
    ezc3d PR 240 added ignore_bad_formatting, which reads the records one after another).
    The Motive file of the issue was shared privately, so its exact records are not public:
    this file reproduces the feature on a real C3D by pointing one record's offset 6 bytes
    past the next record, the records themselves left where the standard puts them."""
    import ezc3d

    source = real_data / "c3d" / "kst_kinematics_tennis_serve_nan.c3d"
    data = bytearray(source.read_bytes())
    records = _walk_parameters(bytes(data))
    target = next(r for r in records if not r["group"] and r["name"] == "DESCRIPTIONS" and r["offset"])
    assert target["offset_at"] + target["offset"] == target["end"]  # right in the original
    struct.pack_into("<H", data, target["offset_at"], target["offset"] + 6)
    path = tmp_path / "motive.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(Exception, match="format is not standard|Bad c3d formatting"):  # ezc3d 1.7 | older
        ezc3d.c3d(str(path))
    table = read_targets(path)
    notes = [w for w in table.warnings if "non-standard C3D parameter section" in w]
    assert len(notes) == 1
    assert "DESCRIPTIONS: its offset points 6 byte(s) past the next record" in notes[0]
    assert "OptiTrack Motive" in notes[0]
    xyz, residual = _float_points(bytes(data))
    point = ezc3d.c3d(str(source))["parameters"]["POINT"]  # labels and rate of the untouched file
    ids = [str(label).strip() for label in point["LABELS"]["value"]][:xyz.shape[1]]
    rate = float(point["RATE"]["value"][0])
    expected = {}
    for f in range(xyz.shape[0]):  # header first frame 1: metro's frame 0 (ezc3d's 0-based first frame)
        for m, name in enumerate(ids):
            if np.isfinite(xyz[f, m]).all() and residual[f, m] >= 0:
                expected[(f, name)] = (f / rate, *(1000.0 * xyz[f, m]))  # POINT:UNITS m
    _compare(table, expected, tol=1e-9)


def test_c3d_that_ezc3d_refuses_for_another_cause_stays_refused(real_data, tmp_path):
    data = bytearray((real_data / "c3d" / "Vicon.c3d").read_bytes())
    data[(data[0] - 1) * 512 + 3] = 86  # processor type: SGI/MIPS
    path = tmp_path / "mips.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(IngestError, match="SGI/MIPS machine .big-endian, processor type 86."):
        read_targets(path)


# --------------------------------------------------------------------------------------- TRC
def _independent_trc(path: Path) -> tuple[dict, dict]:
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle, delimiter="\t"))
    settings = dict(zip(rows[1], rows[2], strict=False))
    scale = {"mm": 1.0, "m": 1000.0}[settings["Units"].strip()]
    names = [c for c in rows[3][2:] if c]
    expected = {}
    for row in rows[5:]:
        if not row or not row[0].strip():
            continue
        for m, name in enumerate(names):
            cells = row[2 + 3 * m:5 + 3 * m]
            if len(cells) == 3 and all(c.strip() for c in cells):
                expected[(int(row[0]), name)] = (float(row[1]), *(scale * float(c) for c in cells))
    return expected, settings


def test_real_trc_read_as_is(real_data):
    path = real_data / "trc" / "osim_subject01_walk1.trc"
    assert metrology.detect_format(path) == "trc"
    table = read_targets(path)
    expected, settings = _independent_trc(path)
    _compare(table, expected)
    assert len(table.frames) == 151
    assert table.frames[0] == 1
    assert len(table.target_ids) == 41
    assert table.target_ids[:3] == ["R.ASIS", "L.ASIS", "V.Sacral"]
    assert table.metadata["settings"]["OrigDataStartFrame"] == settings["OrigDataStartFrame"] == "1"
    assert not table.warnings


def test_trc_in_metres_with_missing_markers_and_a_cut(real_data, tmp_path):
    lines = (real_data / "trc" / "osim_subject01_walk1.trc").read_text(encoding="utf-8").splitlines()
    lines[2] = lines[2].replace("\tmm\t", "\tm\t")
    for k in range(6, len(lines)):  # the coordinates written in metres; V.Sacral missing in 5 rows
        fields = lines[k].split("\t")
        fields[2:] = [f"{float(v) / 1000.0:.9f}" if v.strip() else v for v in fields[2:]]
        if 10 <= k < 15:
            fields[8:11] = ["", "", ""]
        lines[k] = "\t".join(fields)
    path = tmp_path / "metres.trc"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    table = read_targets(path)
    expected, _ = _independent_trc(path)
    _compare(table, expected, tol=1e-6)
    original, _ = _independent_trc(real_data / "trc" / "osim_subject01_walk1.trc")
    for key, value in _rows(table).items():
        assert value == pytest.approx(original[key], abs=1e-6)  # m -> mm: the real file's mm values
    assert (5, "V.Sacral") not in _rows(table)
    assert (4, "V.Sacral") in _rows(table)
    cut = tmp_path / "cut.trc"
    cut.write_text("\n".join(lines[:-31]) + "\n", encoding="utf-8")
    with pytest.raises(TruncatedFileError,
                       match="line 3: NumFrames declares 151 frame.s. but the file holds 120"):
        read_targets(cut)
    accepted = read_targets(cut, accept_truncated=True)
    assert len(accepted.frames) == 120
    assert accepted.metadata["truncated"][0]["declared_frames"] == 151


def test_simulate_writes_trc_that_reads_back(typed_sim, tmp_path):
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.circle_trajectory("xy", 10.0, 1.0, cycles=1, samples_per_cycle=50, center=robot)
    result = kinematics.simulate(robot, trajectory, seed=3, occlusions={"P2": np.arange(5, 9)})
    out = tmp_path / "sim"
    assert invoke("simulate", "--robot", REPO / "sample_data" / "robots" / "lab_hexapod.toml", "--trajectory",
                  "circle", "--formats", "trc", "-o", out).exit_code == 0
    assert (out / "targets.trc").is_file()
    assert metrology.detect_format(out / "targets.trc") == "trc"
    paths = metrology.write_simulated_run(result, tmp_path / "direct", formats=["trc"])
    back = read_targets(paths["trc"])
    expected, _ = _independent_trc(paths["trc"])
    _compare(back, expected)
    truth = metrology.table_from_simulation(result)
    assert _rows(back).keys() == _rows(truth).keys()
    for key, value in _rows(truth).items():
        assert _rows(back)[key] == pytest.approx(value, abs=1e-9)


# --------------------------------------------------------------------------------------- truncation
def _cut_lines(source: Path, out: Path, drop: int) -> Path:
    lines = source.read_text(encoding="utf-8").splitlines()
    out.write_text("\n".join(lines[:-drop]) + "\n", encoding="utf-8")
    return out


@pytest.mark.parametrize(("kind", "field", "declared", "found"), [
    ("qualisys", "NO_OF_FRAMES", 6129, 6029),
    ("optitrack", "Total Exported Frames", 250, 150),
    ("trc", "NumFrames", 151, 51),
    ("c3d", "the header's frame range 1 to 40", 40, 21),
])
def test_one_truncation_policy_for_every_format(real_data, tmp_path, kind, field, declared, found):
    if kind == "c3d":
        path = REPO / "tests" / "data" / "bad_inputs" / "c3d_cut_short.c3d"
    else:
        source = {"qualisys": real_data / "qualisys" / "pyeyesweb_QualisysTSVExample.tsv",
                  "optitrack": real_data / "optitrack" / "hmv-s16_sample_optitrack_take.csv",
                  "trc": real_data / "trc" / "osim_subject01_walk1.trc"}[kind]
        path = _cut_lines(source, tmp_path / f"cut{source.suffix}", 100)
    with pytest.raises(TruncatedFileError) as info:
        read_targets(path)
    assert (info.value.field, info.value.declared, info.value.found) == (field, declared, found)
    said = f"{field} declares {declared} frame(s) but the file holds {found} (truncated file"
    assert said in str(info.value)
    table = read_targets(path, accept_truncated=True)
    assert len(table.frames) == found
    assert table.metadata["truncated"] == [{"path": str(path), "field": field, "declared_frames": declared,
                                            "found_frames": found}]
    assert any("truncated file accepted" in w for w in table.warnings)
    if kind == "optitrack":
        with pytest.raises(TruncatedFileError):
            metrology.read_instrument_poses(path)
        bodies = metrology.read_instrument_poses(path, accept_truncated=True)
        assert bodies["Rigid Body 1"].metadata["truncated"][0]["found_frames"] == found


def test_more_rows_than_declared_is_always_refused(real_data, tmp_path):
    text = (real_data / "trc" / "osim_subject01_walk1.trc").read_text(encoding="utf-8")
    path = tmp_path / "long.trc"
    path.write_text(text.replace("       151\t41", "       150\t41", 1), encoding="utf-8")
    with pytest.raises(IngestError,
                       match="NumFrames declares 150 frame.s. but the file holds 151: the header "
                             "contradicts"):
        read_targets(path, accept_truncated=True)


def test_cli_refuses_a_cut_file_and_records_an_accepted_one(real_data, tmp_path):
    cut = _cut_lines(real_data / "trc" / "osim_subject01_walk1.trc", tmp_path / "cut.trc", 31)
    campaign = tmp_path / "c.h5"
    refused = CliRunner().invoke(metro, ["ingest", str(cut), "-o", str(campaign), "--run", "r"])
    assert refused.exit_code != 0
    assert "Traceback" not in refused.output
    assert "NumFrames declares 151 frame(s) but the file holds 120" in refused.output
    assert "use --accept-truncated" in refused.output
    assert not campaign.exists()
    accepted = invoke("ingest", cut, "-o", campaign, "--run", "r", "--accept-truncated")
    assert accepted.exit_code == 0, accepted.output
    assert "truncated file accepted" in accepted.output
    provenance = metrology.Campaign(campaign).read_run("r").attrs["provenance"]
    assert provenance["truncated"] == [{"path": str(cut), "field": "NumFrames", "declared_frames": 151,
                                        "found_frames": 120}]
    assert provenance["parameters"]["read_options"]["accept_truncated"] is True
    shown = invoke("info", campaign)
    said = f"TRUNCATED input accepted: {cut}: NumFrames declares 151 frames, the file holds 120"
    assert said in shown.output


def test_certificate_names_an_accepted_truncated_input():
    # private on purpose: the note's wording for a truncated input, checked without building a whole report
    from metro.reports._sec_certificate import _truncation_note

    class Run:
        name = "r"
        attrs = {"provenance": {"truncated": [{"path": "/lab/cut.trc", "field": "NumFrames",
                                               "declared_frames": 151, "found_frames": 120}]}}

    class Inputs:
        runs = (Run(),)

    class Ctx:
        inputs = Inputs()

    (note,) = _truncation_note(Ctx())
    assert note.text == ("Truncated input accepted (run r: cut.trc holds 120 of the 151 frames its header "
                         "declares).")


# --------------------------------------------------------------------------------------- wide Motive takes
def _wide_take(real_data: Path, out: Path, extra: int) -> Path:
    """The real Motive take with ``extra`` more unlabelled markers appended (empty but in 3 rows each)."""
    source = real_data / "optitrack" / "hmv-s16_sample_optitrack_take.csv"
    with open(source, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    pad = {2: ["Marker"] * 3, 3: None, 4: ["ID"] * 3, 5: ["Position"] * 3, 6: ["X", "Y", "Z"]}
    for k in range(extra):
        rows[2] += pad[2]
        rows[3] += [f"Unlabeled:{5000 + k}"] * 3
        rows[4] += pad[4]
        rows[5] += pad[5]
        rows[6] += pad[6]
        for r in range(7, len(rows)):
            rows[r] += ["0.5", "0.25", "1.5"] if (r - 7) // 3 == k % 80 else ["", "", ""]
    with open(out, "w", newline="", encoding="utf-8") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    return out


def test_wide_motive_take_reads_only_the_labelled_columns(real_data, tmp_path):
    path = _wide_take(real_data, tmp_path / "wide.csv", 300)
    narrow = read_targets(real_data / "optitrack" / "hmv-s16_sample_optitrack_take.csv")
    wide = read_targets(path)
    assert wide.target_ids == narrow.target_ids
    assert _rows(wide) == _rows(narrow)
    assert any("306 unlabelled marker(s)" in w for w in wide.warnings)
    bodies = metrology.read_instrument_poses(path)
    same = metrology.read_instrument_poses(real_data / "optitrack" / "hmv-s16_sample_optitrack_take.csv")
    np.testing.assert_array_equal(bodies["Rigid Body 1"].poses, same["Rigid Body 1"].poses)


def test_wide_motive_take_refuses_a_row_with_a_stray_field(real_data, tmp_path):
    path = _wide_take(real_data, tmp_path / "wide.csv", 300)
    lines = path.read_text(encoding="utf-8").splitlines()
    lines[20] = lines[20].replace(",", ",,", 1)  # a field too many in the labelled part of line 21
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(IngestError, match=r"line 21: 950 fields, expected 949 \(a decimal comma"):
        read_targets(path)


def test_wide_motive_take_cut_inside_its_last_row_is_refused(real_data, tmp_path):
    path = _wide_take(real_data, tmp_path / "wide.csv", 300)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) - 1500])  # the file ends inside its last row, without a line end
    with pytest.raises(IngestError, match=r"line 256: \d+ fields, expected 949 \(truncated line\?\)"):
        read_targets(path)


def test_cli_records_an_accepted_truncated_body_pose_export(real_data, tmp_path):
    cut = _cut_lines(real_data / "optitrack" / "hmv-s16_sample_optitrack_take.csv", tmp_path / "cut.csv", 50)
    campaign = tmp_path / "c.h5"
    refused = CliRunner().invoke(metro, ["ingest", str(cut), "-o", str(campaign), "--run", "r",
                                         "--platform-body", "Rigid Body 1"])
    assert refused.exit_code != 0
    assert "Total Exported Frames declares 250 frame(s) but the file holds 200" in refused.output
    accepted = invoke("ingest", cut, "-o", campaign, "--run", "r", "--platform-body", "Rigid Body 1",
                      "--accept-truncated")
    assert accepted.exit_code == 0, accepted.output
    provenance = metrology.Campaign(campaign).read_run("r").attrs["provenance"]
    assert provenance["truncated"] == [{"path": str(cut), "field": "Total Exported Frames",
                                        "declared_frames": 250, "found_frames": 200}]
