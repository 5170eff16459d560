"""Issue #13 leftovers in the readers (docs/reliability.md §6): mixed decimal marks, absurd and
padded target IDs, the encoding of the whole file, a long comment before the header, several
C3D files in one ingest, and the points-per-epoch reader under the point-list rules.

Every file is written by the test; the readers are called through their public names or the
real CLI."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from metro import metrology
from metro.cli.main import metro
from metro.metrology import IngestError


def invoke(*args):
    return CliRunner().invoke(metro, [str(a) for a in args], catch_exceptions=False)


def one_error_line(result) -> str:
    """The CLI failed with exactly one ``Error: ...`` line and no traceback."""
    assert result.exit_code != 0
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert lines[0].startswith("Error: ")
    assert "Traceback" not in result.output
    return lines[0]


def point_rows(n_frames: int = 30, decimal: str = ".", sep: str = ",", ids=("P0", "P1", "P2", "P3")):
    """Rows ``frame, time, id, x, y, z`` of a point list, every value with a decimal mark."""
    rows = []
    for f in range(n_frames):
        for k, name in enumerate(ids):
            values = [f"{f * 0.1:.1f}", f"{100.5 + 10 * k + 0.01 * f:.3f}", f"{200.5 + k:.3f}",
                      f"{300.25 + 3 * k:.3f}"]
            if decimal == ",":
                values = [v.replace(".", ",") for v in values]
            rows.append(sep.join([str(f), values[0], name, *values[1:]]))
    return rows


def write_points(path: Path, rows, sep: str = ",", header: str | None = None, before: str = "",
                 encoding: str = "utf-8") -> Path:
    header = header or sep.join(["Frame", "Time", "Point ID", "X", "Y", "Z"])
    path.write_bytes((before + header + "\n" + "\n".join(rows) + "\n").encode(encoding))
    return path


# --------------------------------------------------------------------------- 1. mixed decimal marks


def _points_comma_file_with_a_point_row(tmp_path):
    rows = point_rows(decimal=",", sep=";")
    rows[40] = rows[40].replace(",", ".")
    return metrology.read_points, write_points(tmp_path / "comma.csv", rows, sep=";"), 42, "Time"


def _points_point_file_with_a_comma_field(tmp_path):
    rows = point_rows(decimal=".", sep=";")
    fields = rows[70].split(";")
    fields[4] = "12,5"
    rows[70] = ";".join(fields)
    return metrology.read_points, write_points(tmp_path / "point.csv", rows, sep=";"), 72, "Y"


def _points_tab_comma_file(tmp_path):
    rows = point_rows(decimal=",", sep="\t")
    fields = rows[90].split("\t")
    fields[5] = "300.25"
    rows[90] = "\t".join(fields)
    return metrology.read_points, write_points(tmp_path / "tab.txt", rows, sep="\t"), 92, "Z"


def _points_whitespace_file(tmp_path):
    rows = point_rows(decimal=".", sep=" ")
    fields = rows[33].split(" ")
    fields[3] = "100,5"
    rows[33] = " ".join(fields)
    return metrology.read_points, write_points(tmp_path / "ws.txt", rows, sep=" ",
                                               header="Frame Time PointID X Y Z"), 35, "X"


def _epochs_comma_files(tmp_path):
    folder = tmp_path / "epochs"
    folder.mkdir()
    for epoch in range(3):
        rows = [f"P{k};{100 + 10 * k},5;{200 + k},25;{300 + k},75" for k in range(4)]
        if epoch == 1:
            rows[2] = "P2;120.5;202,25;302,75"
        (folder / f"epoch_{epoch}.txt").write_text(f"# Epoch: {epoch}\n# Time [s]: {epoch}\nName;X;Y;Z\n"
                                                   + "\n".join(rows) + "\n")
    return metrology.read_points_per_epoch, folder, 6, "X"


def _tracker_comma_log(tmp_path):
    rows = [f"{100 + k},5;{200 + 2 * k},25;{300 + 3 * k},75" for k in range(12)]
    rows[7] = "107.5;214,25;321,75"
    path = tmp_path / "probe_log.csv"
    path.write_text("measurement_x;measurement_y;measurement_z\n" + "\n".join(rows) + "\n")
    return metrology.read_tracker_csv, path, 9, "measurement_x"


def _qualisys_comma_field(tmp_path):
    frame = np.arange(20)
    xyz = 100.0 + np.arange(20 * 3 * 3, dtype=float).reshape(20, 3, 3) + 0.5
    table = metrology.TargetTable.from_arrays(frame, frame / 100.0, ["B1", "B2", "B3"], xyz)
    path = metrology.write_qualisys_tsv(table, tmp_path / "take.tsv", digits=3)
    lines = path.read_text().splitlines()
    number = next(i for i, line in enumerate(lines) if line.startswith("11\t")) + 1  # frame 11's row
    fields = lines[number - 1].split("\t")
    fields[4] = fields[4].replace(".", ",")
    lines[number - 1] = "\t".join(fields)
    path.write_text("\n".join(lines) + "\n")
    return metrology.read_qualisys_tsv, path, number, "column 5"


@pytest.mark.parametrize("case", [
    _points_comma_file_with_a_point_row, _points_point_file_with_a_comma_field, _points_tab_comma_file,
    _points_whitespace_file, _epochs_comma_files, _tracker_comma_log, _qualisys_comma_field,
], ids=lambda case: case.__name__.strip("_"))
def test_mixed_decimal_marks_are_refused_naming_file_line_and_field(tmp_path, case):
    reader, path, line, field = case(tmp_path)
    with pytest.raises(IngestError) as caught:
        reader(path)
    message = str(caught.value)
    assert "\n" not in message
    assert f"line {line}" in message, message
    assert field in message, message
    assert "mixed decimal marks" in message, message
    assert str(path) in message or path.name in message


def _first_data_row_with_a_decimal_comma(path: Path, first_row: str) -> int:
    """Write the first data row (the line starting with ``first_row``) with decimal commas; its number."""
    lines = path.read_text().splitlines()
    index = next(i for i, line in enumerate(lines) if line.startswith(first_row))
    lines[index] = lines[index].replace(".", ",")
    path.write_text("\n".join(lines) + "\n")
    return index + 1


@pytest.mark.parametrize("fmt", ["vicon", "optitrack"])
def test_a_decimal_comma_in_the_first_row_of_a_comma_export_is_refused_not_read_shifted(tmp_path, fmt):
    frame = np.arange(20)
    xyz = 100.0 + np.arange(20 * 3 * 3, dtype=float).reshape(20, 3, 3) + 0.5
    table = metrology.TargetTable.from_arrays(frame, frame / 100.0, ["B1", "B2", "B3"], xyz)
    if fmt == "vicon":
        path = metrology.write_vicon_csv(table, tmp_path / "take.csv", digits=3)
        line, read = _first_data_row_with_a_decimal_comma(path, "1,0,"), metrology.read_vicon_csv
    else:
        path = metrology.write_optitrack_csv(tmp_path / "take.csv", table=table, length_units="Millimeters",
                                             digits=3)
        line, read = _first_data_row_with_a_decimal_comma(path, "0,"), metrology.read_optitrack_csv
    expected = rf"take\.csv: line {line}: \d+ fields, expected \d+ \(a decimal comma"
    with pytest.raises(IngestError, match=expected):
        read(path)


def test_mixed_decimal_marks_through_the_cli_change_nothing(tmp_path):
    _, path, line, _ = _points_comma_file_with_a_point_row(tmp_path)
    campaign = tmp_path / "C.h5"
    message = one_error_line(invoke("ingest", path, "-o", campaign, "--run", "R"))
    assert f"line {line}, column 'Time'" in message
    assert "decimal point" in message
    assert not campaign.exists()


# --------------------------------------------------------------------------- 2. absurd target IDs


def test_a_million_character_target_id_is_refused_naming_line_and_length(tmp_path):
    rows = point_rows(n_frames=40)
    fields = rows[57].split(",")
    fields[2] = "A" * 1_000_000
    rows[57] = ",".join(fields)
    path = write_points(tmp_path / "runaway.csv", rows)
    campaign = tmp_path / "C.h5"
    message = one_error_line(invoke("ingest", path, "-o", campaign, "--run", "R"))
    assert "line 59" in message
    assert "1000000 characters" in message
    assert "at most 256" in message
    assert len(message) < 400  # the ID itself is not echoed
    assert not campaign.exists()


def test_a_256_character_id_is_still_an_id(tmp_path):
    long_id = "T" * 256
    path = write_points(tmp_path / "long.csv", point_rows(ids=("P0", "P1", "P2", long_id)))
    assert long_id in metrology.read_points(path).target_ids
    path = write_points(tmp_path / "longer.csv", point_rows(ids=("P0", "P1", "P2", long_id + "T")))
    with pytest.raises(IngestError, match=r"line 5, column 'Point ID': target ID 'T+\.\.\.' has 257 "
                                          r"characters"):
        metrology.read_points(path)


def test_a_long_marker_name_in_a_header_is_refused_without_echoing_it(tmp_path):
    frame = np.arange(10)
    xyz = 100.0 + np.arange(10 * 3 * 3, dtype=float).reshape(10, 3, 3)
    table = metrology.TargetTable.from_arrays(frame, frame / 100.0, ["B1", "B2", "B" * 5000], xyz)
    path = metrology.write_vicon_csv(table, tmp_path / "take.csv")
    with pytest.raises(IngestError) as caught:
        metrology.read_vicon_csv(path)
    message = str(caught.value)
    assert "5000 characters" in message
    assert len(message) < 400
    assert "line " in message


# --------------------------------------------------------------------------- 3. spaces around IDs


def _points_padded(tmp_path):
    rows = [";".join(f if k != 2 else f"  {f}   " for k, f in enumerate(r.split(";")))
            for r in point_rows(sep=";")]
    return metrology.read_points(write_points(tmp_path / "padded.csv", rows, sep=";"))


def _epochs_padded(tmp_path):
    folder = tmp_path / "epochs"
    folder.mkdir()
    for epoch in range(2):
        rows = [f" P{k}  ;{100 + 10 * k};{200 + k};{300 + k}" for k in range(4)]
        (folder / f"e{epoch}.txt").write_text(f"# Epoch: {epoch}\n# Time [s]: {epoch}\nName;X;Y;Z\n"
                                              + "\n".join(rows) + "\n")
    return metrology.read_points_per_epoch(folder)


def _tracker_padded(tmp_path):
    header = "X  [mm],Y  [mm],Z  [mm],U(95)  [mm],Target,"
    rows = [f"{100 + k}.5,{200 + 2 * k}.5,{300 + 3 * k}.5,0.01,  P{k % 4}   ," for k in range(8)]
    path = tmp_path / "tracker.csv"
    path.write_text(header + "\n" + "\n".join(rows) + "\n", encoding="latin-1")
    return metrology.read_tracker_csv(path)


def _dense(ids):
    frame = np.arange(12)
    xyz = 100.0 + np.arange(12 * len(ids) * 3, dtype=float).reshape(12, len(ids), 3)
    return metrology.TargetTable.from_arrays(frame, frame / 100.0, list(ids), xyz)


def _vicon_padded(tmp_path):
    path = metrology.write_vicon_csv(_dense(["P0", "P1", "P2", "P3"]), tmp_path / "take.csv")
    text = path.read_text().replace("P1,", "P1   ,").replace(",P2", ",  P2")
    assert "P1   ," in text
    assert ",  P2" in text
    path.write_text(text)
    return metrology.read_vicon_csv(path)


def _qualisys_padded(tmp_path):
    path = metrology.write_qualisys_tsv(_dense(["P0", "P1", "P2", "P3"]), tmp_path / "take.tsv")
    lines = path.read_text().splitlines()
    lines = [line.replace("\tP1", "\tP1  ").replace("\tP2", "\t P2") for line in lines]
    assert any("\tP1  \t" in line for line in lines)
    assert any("\t P2 X" in line for line in lines)
    path.write_text("\n".join(lines) + "\n")
    return metrology.read_qualisys_tsv(path)


def _optitrack_padded(tmp_path):
    path = metrology.write_optitrack_csv(tmp_path / "take.csv", table=_dense(["P0", "P1", "P2", "P3"]),
                                         length_units="Millimeters")
    text = path.read_text().replace(",P1,P1,P1,", ",P1  ,P1  ,P1  ,").replace(",P2,P2,P2,", ", P2, P2, P2,")
    assert ",P1  ,P1  ,P1  ," in text
    assert ", P2, P2, P2," in text
    path.write_text(text)
    return metrology.read_optitrack_csv(path)


def _c3d_padded(tmp_path):
    return metrology.read_c3d(metrology.write_c3d(_dense(["P0", "P1   ", " P2", "P3"]), tmp_path / "t.c3d"))


@pytest.mark.parametrize("read", [_points_padded, _epochs_padded, _tracker_padded, _vicon_padded,
                                  _qualisys_padded, _optitrack_padded, _c3d_padded],
                         ids=lambda f: f.__name__.strip("_"))
def test_ids_are_stripped_at_both_ends_by_every_reader_family(tmp_path, read):
    table = read(tmp_path)
    assert sorted(table.target_ids) == ["P0", "P1", "P2", "P3"]
    assert set(table.data["target_id"]) == {"P0", "P1", "P2", "P3"}
    assert len(table.as_arrays(["P1"]).frame) == len(table.frames)


def test_ids_that_differ_only_in_padding_are_one_id(tmp_path):
    rows = point_rows(sep=";")
    rows = [r.replace(";P3;", ";P3  ;") if k % 8 == 3 else r for k, r in enumerate(rows)]  # every other frame
    table = metrology.read_points(write_points(tmp_path / "mixed_padding.csv", rows, sep=";"))
    assert table.target_ids == ["P0", "P1", "P2", "P3"]
    assert np.isfinite(table.as_arrays(["P3"]).xyz_mm).all()


# --------------------------------------------------------------------------- 4. the whole file's encoding


def test_a_latin1_byte_after_the_first_megabyte_is_read_not_a_codec_error(tmp_path):
    rows = point_rows(n_frames=8000)
    late = len(rows) - 7
    rows[late] = rows[late].replace(",P1,", ",P°1,")
    path = write_points(tmp_path / "late_latin1.csv", rows, encoding="latin-1")
    assert path.stat().st_size > 1 << 20
    assert path.read_bytes().index(b"\xb0") > 1 << 20
    table = metrology.read_points(path)
    assert "P°1" in table.target_ids
    assert len(table) == 4 * 8000

    comment = write_points(tmp_path / "late_comment.csv", point_rows(n_frames=8000), encoding="latin-1")
    comment.write_bytes(comment.read_bytes() + "# room at 20.5 °C\n".encode("latin-1"))
    campaign = tmp_path / "C.h5"
    result = invoke("ingest", comment, "-o", campaign, "--run", "R")
    assert result.exit_code == 0, result.output
    assert "32000 target rows" in result.output


# --------------------------------------------------------------------------- 5. long comment line


def test_a_100_kB_comment_line_before_the_header_reads_fine(tmp_path):
    path = write_points(tmp_path / "commented.csv", point_rows(), before="# " + "x" * 100_000 + "\n")
    table = metrology.read_points(path)
    assert len(table) == 4 * 30
    assert table.target_ids == ["P0", "P1", "P2", "P3"]
    np.testing.assert_allclose(table.data["x_mm"].iloc[:4], [100.5, 110.5, 120.5, 130.5])
    result = invoke("ingest", path, "-o", tmp_path / "C.h5", "--run", "R")
    assert result.exit_code == 0, result.output


# --------------------------------------------------------------------------- 6. several C3D files


def _c3d_part(path: Path, first: int, n: int, rate: float = 100.0, ids=("B1", "B2", "B3", "P1")) -> Path:
    frame = np.arange(first, first + n)
    xyz = np.stack([np.stack([100.0 + 10 * k + 0.01 * frame, 200.0 + k + 0 * frame,
                              300.0 + 3 * k + 0 * frame], axis=-1) for k in range(len(ids))], axis=1)
    return metrology.write_c3d(metrology.TargetTable.from_arrays(frame, frame / rate, list(ids), xyz), path)


def test_several_c3d_parts_of_one_capture_are_one_run_in_time_order(tmp_path):
    first = _c3d_part(tmp_path / "take_part1.c3d", 1, 100)
    second = _c3d_part(tmp_path / "take_part2.c3d", 101, 60)
    campaign = tmp_path / "C.h5"
    result = invoke("ingest", second, first, "-o", campaign, "--run", "R")  # given out of order
    assert result.exit_code == 0, result.output
    assert "640 target rows, 160 frames, 4 targets (c3d)" in result.output
    run = metrology.Campaign(campaign).read_run("R")
    assert np.array_equal(run.targets.frames, np.arange(1, 161))
    assert np.all(np.diff(run.targets.data["time_s"].to_numpy()[::4]) > 0)
    with h5py.File(campaign) as handle:
        provenance = json.loads(handle["runs/R"].attrs["provenance"])
    assert [(Path(s["path"]).name, s["sha256"]) for s in provenance["sources"]] == [
        (p.name, hashlib.sha256(p.read_bytes()).hexdigest()) for p in (first, second)]


@pytest.mark.parametrize(("other", "words"), [
    (lambda d: _c3d_part(d / "take2.c3d", 1, 100), "overlap"),
    (lambda d: _c3d_part(d / "take2.c3d", 101, 50, rate=50.0), "rate 50 Hz"),
    (lambda d: _c3d_part(d / "take2.c3d", 101, 50, ids=("B1", "B2", "B3", "P9")), "other point labels"),
], ids=["separate-takes", "other-rate", "other-labels"])
def test_c3d_files_that_are_not_parts_of_one_capture_are_refused_in_one_line(tmp_path, other, words):
    first = _c3d_part(tmp_path / "take1.c3d", 1, 100)
    campaign = tmp_path / "C.h5"
    message = one_error_line(invoke("ingest", first, other(tmp_path), "-o", campaign, "--run", "R"))
    assert words in message
    assert "take2.c3d" in message
    assert "its own run" in message
    assert not campaign.exists()


def test_a_c3d_file_among_text_exports_is_refused_naming_the_formats(tmp_path):
    part = _c3d_part(tmp_path / "take1.c3d", 1, 100)
    points = write_points(tmp_path / "points.csv", point_rows())
    message = one_error_line(invoke("ingest", part, points, "-o", tmp_path / "C.h5", "--run", "R"))
    assert "take1.c3d is c3d, points.csv is points" in message


# --------------------------------------------------------------------------- 7. points-per-epoch rules


def _epoch_folder(tmp_path, rows_of, header="Name;X;Y;Z") -> Path:
    folder = tmp_path / "epochs"
    folder.mkdir()
    for epoch in range(3):
        text = f"# Epoch: {epoch}\n# Time [s]: {epoch * 0.5}\n{header}\n" + "\n".join(rows_of(epoch)) + "\n"
        (folder / f"epoch_{epoch:03d}.txt").write_bytes(text.encode())
    return folder


def test_points_per_epoch_a_hash_inside_a_field_is_data_and_only_leading_ones_comment(tmp_path):
    folder = _epoch_folder(tmp_path, lambda e: [
        "  # a comment line, indented", "// another comment",
        *(f"TMC 30-B #{5320 + k};{100 + 10 * k}.5;{200 + k};{300 + k}" for k in range(4))])
    table = metrology.read_points_per_epoch(folder)
    assert table.target_ids == [f"TMC 30-B #{5320 + k}" for k in range(4)]
    assert len(table) == 12


def test_points_per_epoch_a_surplus_field_is_refused_never_cut(tmp_path):
    def rows(epoch):
        out = [f"P{k} {100 + 10 * k}.5 {200 + k} {300 + k}" for k in range(4)]
        if epoch == 2:
            out[0] += " 2787.48"  # the first row of a later file: no header of its own checks it
        return out

    folder = _epoch_folder(tmp_path, rows, header="Name X Y Z")
    expected = (r"epoch_002\.txt: line 4: 5 field\(s\), the header \(epoch_000\.txt line 3\) has 4 "
                r"\(an extra field: nothing read\)")
    with pytest.raises(IngestError, match=expected):
        metrology.read_points_per_epoch(folder)


def test_points_per_epoch_line_end_nuls_are_removed_with_a_warning(tmp_path):
    folder = _epoch_folder(tmp_path, lambda e: [f"P{k} {100 + 10 * k}.5 {200 + k} {300 + k}\x00\x00"
                                                for k in range(4)], header="Name X Y Z")
    table = metrology.read_points_per_epoch(folder)
    assert len(table) == 12
    assert sum("end in NUL bytes" in w for w in table.warnings) == 3
