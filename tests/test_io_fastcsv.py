"""The compiled points parser (metrology/_io/_fastcsv.py) reads every file as pandas does.

Each file is read with ``engine="jit"`` and with ``engine="pandas"``: the two tables
(columns, IDs, cached codes, warnings) or the two error messages must be identical.
For the clean files the compiled parse must really be the one that ran (a spy on
``parse_clean``), so that the comparison is not pandas against itself; for the others
it must have declined.  Numbers are checked against Python's correctly rounded
``float()``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from io_corpus import CASES as BAD_INPUTS
from io_corpus import assert_same_outcome

from metrology import IngestError, read_targets
from metrology._engine import available
from metrology._io import _fastcsv, detect_format

pytestmark = pytest.mark.skipif(not available(), reason="numba not installed (or METRO_JIT=0)")

REPO = Path(__file__).resolve().parent.parent
HEADER = "Frame,Time [s],Point ID,X [mm],Y [mm],Z [mm],SX [mm],SY [mm],SZ [mm]\n"
WS_HEADER = "Frame Time[s] PointID X[mm] Y[mm] Z[mm] SX[mm] SY[mm] SZ[mm]\n"
IDS = ["B1", "B2", "B3", "B4", "P1", "P2", "P3", "P4"]


def _rows(n_frames: int = 12, ids=IDS, delimiter: str = ",", decimal: str = ".") -> list[str]:
    rows = []
    for f in range(n_frames):
        for i, name in enumerate(ids):
            values = [f"{f * 0.01:.2f}", name, f"{100 + i * 50 + f * 0.1:.4f}", f"{-200 - i * 30.25:.3f}",
                      f"{300 + i * 7:.1f}", "0.0200", "0.0200", "0.0300"]
            if decimal == ",":
                values = [v.replace(".", ",") for v in values]
            rows.append(delimiter.join([str(f), *values]) + "\n")
    return rows


ROWS = _rows()
BODY = "".join(ROWS)


def _spaced(row: str) -> str:
    return row.replace(",", " ")


def _first_fields(n: int) -> str:
    return "".join(",".join(line.split(",")[:n]) + "\n" for line in (HEADER + BODY).splitlines())


def _swap(index: int, text: str) -> str:
    return HEADER + "".join(text if i == index else row for i, row in enumerate(ROWS))


#: name -> (text, whether the compiled parse takes it)
CASES = {
    "clean": (HEADER + BODY, True),
    "crlf": ((HEADER + BODY).replace("\n", "\r\n"), True),
    "no_final_newline": (HEADER + BODY.rstrip("\n"), True),
    "no_final_newline_crlf": ((HEADER + BODY).replace("\n", "\r\n").rstrip("\r\n"), True),
    "blank_lines": (HEADER + "".join(ROWS[:9]) + "\n\n" + "".join(ROWS[9:40]) + "\r\n" + "".join(ROWS[40:]),
                    True),
    "semicolon_decimal_comma": (HEADER.replace(",", ";") + "".join(_rows(delimiter=";", decimal=",")), True),
    "tab": (HEADER.replace(",", "\t") + "".join(_rows(delimiter="\t")), True),
    "metres": (HEADER.replace("[mm]", "[m]") + BODY.replace(",0.0200,0.0200,0.0300", ",0.0001,0.0001,0.0001"),
               True),
    "milliseconds": (HEADER.replace("Time [s]", "Time [ms]") + BODY, True),
    "no_sigma": (_first_fields(6), True),
    "one_sigma_column": (_first_fields(7), True),
    "extra_column": (HEADER.replace("\n", ",Quality\n") + BODY.replace("\n", ",good\n"), True),
    "frames_out_of_order": (HEADER + "".join(ROWS[8:16] + ROWS[:8] + ROWS[16:]), True),
    "ids_in_another_order": (HEADER + "".join(_rows(ids=IDS[::-1])), True),
    "unicode_id": (HEADER + BODY.replace(",P4,", ",Zielmarke-\u00e4,"), True),
    "signs_and_short_forms": (_swap(3, "0,0.00,B4,-0.0,.5,5.,0.02,0.02,0.02\n"), True),
    "missing_target": (HEADER + "".join(ROWS[:5] + ROWS[6:]), True),
    "duplicate_id": (_swap(9, ROWS[8]), True),
    "time_backwards": (HEADER + "".join(ROWS[:16] + [r.replace("2,0.02,", "2,0.005,", 1) for r in ROWS[16:24]]
                                        + ROWS[24:]), True),
    "implausible_magnitude": (_swap(20, "2,0.02,B5,1e9,0,0,0.02,0.02,0.02\n"), False),
    "coordinate_beyond_100_m": (_swap(20, "2,0.02,P5,-200000.5,0,0,0.02,0.02,0.02\n"), True),
    "metres_read_as_mm": (HEADER + "".join(f"{f},{f * 0.01:.2f},{t},0.{i}1,0.2,0.3,0.0,0.0,0.0\n"
                                           for f in range(5) for i, t in enumerate(IDS)), True),
    "negative_sigma": (_swap(20, "2,0.02,P5,1,2,3,0.02,-0.01,0.02\n"), True),
    "absurd_sigma": (_swap(20, "2,0.02,P5,1,2,3,0.02,0.02,150\n"), True),
    "sigma_in_micrometres": (HEADER.replace("SX [mm]", "SX [um]") + BODY, True),
    "whitespace": (WS_HEADER + "".join(_spaced(r) for r in ROWS), True),
    "whitespace_runs_tabs_and_blank_lines": (
        WS_HEADER + "".join(("  " if k % 3 == 0 else "") + r.replace(",", " \t " if k % 2 else "   ")
                            .replace("\n", "\t \n" if k % 5 == 0 else "\n") + ("   \n" if k % 7 == 0 else "")
                            for k, r in enumerate(ROWS)), True),
    "whitespace_crlf": ((WS_HEADER + "".join(_spaced(r) for r in ROWS)).replace("\n", "\r\n"), True),
    "whitespace_decimal_comma": (WS_HEADER + "".join(_spaced(r).replace(".", ",") for r in ROWS), True),
    # declined: pandas decides (and its message stands)
    "whitespace_extra_field": (WS_HEADER + "".join(_spaced(r).replace("\n", " 7\n") if k == 60 else _spaced(r)
                                                   for k, r in enumerate(ROWS)), False),
    "exponent": (_swap(4, "0,0.00,P1,1.5e2,-200,300,0.02,0.02,0.02\n"), False),
    "plus_sign": (_swap(4, "0,0.00,P1,+150,-200,300,0.02,0.02,0.02\n"), False),
    "sixteen_digits": (_swap(4, "0,0.00,P1,150.1234567890123,-200,300,0.02,0.02,0.02\n"), False),
    "space_after_delimiter": (HEADER + BODY.replace(",", ", "), False),
    "space_before_id": (HEADER + BODY.replace(",B3,", ", B3,"), False),
    "quoted_id": (HEADER + BODY.replace(",B3,", ',"B3",'), False),
    "na_id": (HEADER + BODY.replace(",B3,", ",NA,"), False),
    "hash_in_id": (HEADER + BODY.replace(",B2,", ",B#2,"), False),
    "comment_line": (HEADER + "".join(ROWS[:5]) + "# pause\n" + "".join(ROWS[5:]), False),
    "nan_value": (_swap(7, "0,0.00,P4,nan,-200,300,0.02,0.02,0.02\n"), False),
    "empty_cell": (_swap(7, "0,0.00,P4,,-200,300,0.02,0.02,0.02\n"), False),
    "empty_id": (_swap(7, "0,0.00,,150,-200,300,0.02,0.02,0.02\n"), False),
    "too_few_fields": (_swap(30, "3,0.03,P3,150,-200\n"), False),
    "too_many_fields": (_swap(30, "3,0.03,P3,150,-200,300,0.02,0.02,0.02,7\n"), False),
    "frame_with_decimals": (_swap(30, "3.0,0.03,P3,150,-200,300,0.02,0.02,0.02\n"), False),
    "not_a_number": (_swap(30, "3,0.03,P3,abc,-200,300,0.02,0.02,0.02\n"), False),
    "cr_only": ((HEADER + BODY).replace("\n", "\r"), False),
    "spaces_last_line": (HEADER + BODY + "   ", False),
    "many_ids": (HEADER + "".join(f"0,0.00,T{i},{i}.5,1,2,0.02,0.02,0.02\n" for i in range(300)), False),
    "long_id": (HEADER + BODY.replace(",B3,", ",B3-" + "x" * 40 + ","), False),
}


def _outcome(path: Path, engine: str, **options):
    try:
        return read_targets(path, engine=engine, **options)
    except IngestError as exc:
        return str(exc)


@pytest.fixture
def spy(monkeypatch):
    """Record what each compiled parse returned (None: declined)."""
    calls = []
    original = _fastcsv.parse_clean

    def recording(*args, **kwargs):
        calls.append(original(*args, **kwargs))
        return calls[-1]

    monkeypatch.setattr(_fastcsv, "parse_clean", recording)
    return calls


@pytest.mark.parametrize("name", sorted(CASES))
def test_compiled_parse_gives_the_pandas_table_or_message(tmp_path, spy, name):
    text, taken = CASES[name]
    path = tmp_path / f"{name}.csv"
    path.write_bytes(text.encode("utf-8"))
    compiled = _outcome(path, "jit")
    assert len(spy) == 1
    assert (spy[0] is not None) == taken
    assert_same_outcome(compiled, _outcome(path, "pandas"))


def test_clean_cases_read_as_tables():
    """The taken cases include tables and the fatal checks that run after the parse."""
    assert {"duplicate_id", "time_backwards"} <= {name for name, (_, taken) in CASES.items() if taken}


def _is_points(path: Path) -> bool:
    try:
        return detect_format(path) == "points"
    except IngestError:
        return True  # empty or unreadable: read_targets names it, with either engine


@pytest.mark.parametrize("case", [c for c in BAD_INPUTS if c.path.is_file() and c.format in (None, "points")
                                  and _is_points(c.path)], ids=lambda c: c.id)
def test_bad_input_corpus_gives_the_same_message(case):
    options = {"layout": case.layout} if case.layout else {}
    compiled, reference = _outcome(case.path, "jit", **options), _outcome(case.path, "pandas", **options)
    assert_same_outcome(compiled, reference)


EXPORTS = REPO / "sample_data" / "exports"


@pytest.mark.parametrize("path", [EXPORTS / "targets_points.csv", EXPORTS / "targets_uncoded.csv"],
                         ids=lambda p: p.name)
def test_sample_exports_read_the_same(path, spy):
    layout = REPO / "sample_data" / "layouts" / "default.toml"
    compiled = _outcome(path, "jit", layout=layout)
    assert spy
    assert spy[0] is not None
    assert_same_outcome(compiled, _outcome(path, "pandas", layout=layout))


def test_numbers_are_correctly_rounded(tmp_path):
    rng = np.random.default_rng(7)
    texts = []
    for _ in range(20_000):
        digits = int(rng.integers(1, 16))
        mantissa = int(rng.integers(0, 10 ** digits))
        point = int(rng.integers(0, digits + 1))
        text = str(mantissa).rjust(digits, "0")
        text = f"{text[:digits - point]}.{text[digits - point:]}" if point else text  # '.5' too
        texts.append(("-" if rng.random() < 0.5 else "") + text)
    path = tmp_path / "numbers.csv"
    path.write_text(HEADER + "".join(f"{i},{i},B1,{t},{t},1,0,0,0\n" for i, t in enumerate(texts)))
    start = len(HEADER)
    roles = [_fastcsv.FRAME, _fastcsv.TIME, _fastcsv.ID, _fastcsv.X, _fastcsv.Y, _fastcsv.Z, _fastcsv.SX,
             _fastcsv.SY, _fastcsv.SZ]
    parsed = _fastcsv.parse_clean(path, start, roles, ",", ".", "utf-8")
    expected = np.array([float(t) for t in texts])
    np.testing.assert_array_equal(parsed.xyz[:, 0], expected)
    assert np.array_equal(np.signbit(parsed.xyz[:, 0]), np.signbit(expected))


@pytest.mark.parametrize("threads", [2, 3, 5])
def test_threads_split_the_body_and_merge_ids_in_order_of_appearance(tmp_path, threads):
    """Pieces that start with other IDs, hold blank lines or new IDs still give the one-thread result."""
    rows = _rows(40)
    rows[100:100] = ["\n", "\r\n"]
    rows[200:200] = ["40,0.40,X9,1.5,2.5,3.5,0.02,0.02,0.02\n"]
    text = HEADER + "".join(_rows(3, ids=IDS[::-1])) + "".join(rows)
    path = tmp_path / "pieces.csv"
    path.write_text(text)
    roles = [_fastcsv.FRAME, _fastcsv.TIME, _fastcsv.ID, _fastcsv.X, _fastcsv.Y, _fastcsv.Z, _fastcsv.SX,
             _fastcsv.SY, _fastcsv.SZ]
    one = _fastcsv.parse_clean(path, len(HEADER), roles, ",", ".", "utf-8", threads=1)
    many = _fastcsv.parse_clean(path, len(HEADER), roles, ",", ".", "utf-8", threads=threads)
    assert one.id_names == many.id_names == [*IDS[::-1], "X9"]
    for field in ("frame", "time", "id_codes", "xyz", "sigma"):
        np.testing.assert_array_equal(getattr(many, field), getattr(one, field))
    reference = pd.read_csv(path)
    np.testing.assert_array_equal(np.asarray(one.id_names, dtype=object)[one.id_codes],
                                  reference["Point ID"].to_numpy(dtype=object))
    np.testing.assert_array_equal(one.xyz, reference[["X [mm]", "Y [mm]", "Z [mm]"]].to_numpy())
    np.testing.assert_array_equal(many.xyz_range, np.stack([one.xyz.min(axis=0), one.xyz.max(axis=0)]))
    np.testing.assert_array_equal(many.sigma_range, np.stack([one.sigma.min(axis=0), one.sigma.max(axis=0)]))


def test_auto_engine_uses_pandas_for_small_files_in_a_fresh_process(tmp_path, monkeypatch, spy):
    path = tmp_path / "small.csv"
    path.write_text(HEADER + BODY)
    monkeypatch.setattr("metrology._engine.numba_loaded", lambda: False)
    read_targets(path)
    assert spy == []
    monkeypatch.setattr("metrology._engine.numba_loaded", lambda: True)
    monkeypatch.setattr("metrology._io._points.COMPILED_MIN_BYTES_LOADED", 0)
    read_targets(path)
    assert len(spy) == 1
    assert spy[0] is not None


def test_unknown_engine_is_a_named_error(tmp_path):
    path = tmp_path / "clean.csv"
    path.write_text(HEADER + BODY)
    with pytest.raises(IngestError, match="engine: expected auto, pandas or jit"):
        read_targets(path, engine="fast")


def test_warm_up_compiles_and_parses():
    assert _fastcsv.warm_up() is True
