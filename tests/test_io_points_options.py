"""Points parse options: ``skipinitialspace`` only where the file needs it.

The option takes pandas off its fast parser, so the reader passes it only when a byte
scan finds what it acts on (comment lines are blanked before the parse, and every
column is parsed, so that a row with an extra field is refused).  Every case here is
read twice, once as chosen and once with all options forced (the reader's behaviour
before the scan), and both tables must be identical, including the ids, their cached codes and the warnings.
"""

from pathlib import Path

import pytest
from io_corpus import assert_same_outcome

from metro.metrology import IngestError, read_targets

# private on purpose: the points reader's column-option parsing, reached publicly only through whole files
from metro.metrology._io import _points

HEADER = "Frame,Time [s],Point ID,X [mm],Y [mm],Z [mm]\n"
IDS = ["B1", "B2", "B3", "P1"]
ROWS = [f"{f},{f * 0.01:.2f},{t},{100 + i * 50 + f * 0.1:.3f},{200 - i * 30:.3f},{300 + i * 7:.3f}\n"
        for f in range(10) for i, t in enumerate(IDS)]  # 40 rows: more than the sniffer samples
BODY = "".join(ROWS)


def _with_row(index: int, text: str) -> str:
    return "".join(text if i == index else row for i, row in enumerate(ROWS))


# name -> (file text, options the scan must choose)
CASES = {
    "clean": (HEADER + BODY, set()),
    "crlf": ((HEADER + BODY).replace("\n", "\r\n"), set()),
    "cr_only": ((HEADER + BODY).replace("\n", "\r"), set()),
    "hash_only_in_preamble": ("# Units: mm\n# operator: me\n" + HEADER + BODY, set()),
    "hash_in_preamble_cr_only": (("# Units: mm\n" + HEADER + BODY).replace("\n", "\r"), set()),
    "space_inside_id": (HEADER + BODY.replace(",B1,", ",B 1,"), set()),
    "tab_after_delimiter": (HEADER + BODY.replace(",P1,", ",\tP1,"), set()),
    "comment_line_in_data": (HEADER + "".join(ROWS[:5]) + "# pause\n" + "".join(ROWS[5:]), set()),
    "comment_line_cr_only": ((HEADER + "".join(ROWS[:5]) + "# pause\n" + "".join(ROWS[5:]))
                             .replace("\n", "\r"), set()),
    "indented_comment_line": (HEADER + "".join(ROWS[:5]) + "  // pause\n" + "".join(ROWS[5:]),
                              {"skipinitialspace"}),
    "space_after_delimiter": (HEADER + BODY.replace(",", ", "), {"skipinitialspace"}),
    "space_before_one_id": (HEADER + BODY.replace(",B3,", ", B3,"), {"skipinitialspace"}),
    "space_opens_a_line": (HEADER + _with_row(3, " " + ROWS[3]), {"skipinitialspace"}),
    "space_opens_the_data": (HEADER + " " + BODY, {"skipinitialspace"}),
    "blank_spaces_line": (HEADER + "".join(ROWS[:5]) + "   \n" + "".join(ROWS[5:]), {"skipinitialspace"}),
    "extra_column": (HEADER.replace("\n", ",Quality\n") + BODY.replace("\n", ",good\n"), set()),
}


def _options(path: Path) -> dict:
    layout = _points.sniff_points(path)
    return _points._parser_options(path, layout, _points._every_option(layout))


def _read_both(path: Path, monkeypatch) -> tuple:
    """Read as chosen, then with every option forced; returns the two outcomes."""
    def outcome():
        try:
            table = read_targets(path)
        except IngestError as exc:
            return str(exc)
        return table

    chosen = outcome()

    monkeypatch.setattr(_points, "_parser_options", lambda _path, _layout, every_option: every_option)
    return chosen, outcome()


@pytest.mark.parametrize("name", sorted(CASES))
def test_options_chosen_by_the_scan_give_the_same_table(tmp_path, monkeypatch, name):
    text, expected = CASES[name]
    path = tmp_path / f"{name}.csv"
    path.write_bytes(text.encode("utf-8"))
    assert set(_options(path)) == expected
    chosen, forced = _read_both(path, monkeypatch)
    assert not isinstance(chosen, str), chosen
    assert chosen.data["target_id"].dtype == "str"
    assert_same_outcome(chosen, forced)


@pytest.mark.parametrize(("name", "text", "message", "expected"), [
    ("too_few_fields", HEADER + _with_row(30, ROWS[30].rsplit(",", 1)[0] + "\n"),
     "line 32, column 'Z [mm]' (the line has 5 of 6 fields", set()),
    ("empty_id", HEADER + _with_row(25, ROWS[25].replace(",B2,", ",,")), "line 27, column 'Point ID': empty",
     set()),
    ("not_a_number", HEADER + _with_row(29, "7,0.07,B2,abc,1,2\n"), "line 31, column 'X [mm]': 'abc'", set()),
    # only a '#' that starts a line begins a comment: after a value it is data, and not a number
    ("trailing_comment", HEADER + _with_row(6, ROWS[6].rstrip("\n") + " # note\n"),
     "line 8, column 'Z [mm]': '314.000 # note' is not a number", set()),
    ("extra_field_beyond_line_20", HEADER + _with_row(30, ROWS[30].replace(",B3,", ",B3,12.5,")),
     "line 32: 7 field(s), the header (line 1) has 6 (an extra field: nothing read)", set()),
])
def test_bad_rows_give_the_same_message_as_before(tmp_path, monkeypatch, name, text, message, expected):
    path = tmp_path / f"{name}.csv"
    path.write_text(text, encoding="utf-8")
    assert set(_options(path)) == expected
    chosen, forced = _read_both(path, monkeypatch)
    assert isinstance(chosen, str)
    assert message in chosen
    assert chosen == forced


def test_latin1_file_with_hash_in_preamble_takes_the_fast_path(tmp_path, monkeypatch):
    path = tmp_path / "latin1.csv"
    path.write_bytes(("# Operator: J\u00fcrgen\n" + HEADER + BODY).encode("latin-1"))
    assert _points.sniff_points(path).encoding == "latin-1"
    assert _options(path) == {}
    assert_same_outcome(*_read_both(path, monkeypatch))


def test_hash_inside_an_id_is_data(tmp_path, monkeypatch):
    path = tmp_path / "hash.csv"
    path.write_text(HEADER + BODY.replace(",B2,", ",TMC 30-B #5320,"), encoding="utf-8")
    chosen, forced = _read_both(path, monkeypatch)
    assert not isinstance(chosen, str), chosen
    assert "TMC 30-B #5320" in set(chosen.target_ids)
    assert len(chosen.data) == 40
    assert_same_outcome(chosen, forced)


@pytest.mark.parametrize("extra", [",9", ",", ",B3"])
def test_overlong_row_after_the_sniffed_rows_is_refused_never_shifted(tmp_path, extra):
    """Rows beyond the sniffed ones with one field more: an error naming file, line and counts."""
    path = tmp_path / "overlong.csv"
    path.write_text(HEADER + _with_row(30, ROWS[30].rstrip("\n") + extra + "\n") + "# end\n",
                    encoding="utf-8")
    message = r"overlong.csv: line 32: 7 field\(s\), the header \(line 1\) has 6"
    with pytest.raises(IngestError, match=message):
        read_targets(path)
