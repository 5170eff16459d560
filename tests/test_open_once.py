"""Each input is opened once per command (issue #21, point 4).

Every command runs in its own interpreter with an audit hook (``sys.addaudithook``, event
``open``) that counts the opens for reading of each file, so the hook never reaches another
test. The export is sniffed (format, encoding), hashed and parsed from one open; the
commands CSV, the robot, layout and error TOML and the trajectory CSV from one open each.
(A C3D file is also read by ezc3d, in C++, which no Python hook sees: its header, sniff and
hash come from the one Python open.)
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import REPO, SAMPLE

ROBOT = SAMPLE / "robots" / "lab_hexapod.toml"
EXPORTS = SAMPLE / "exports"
LAYOUT = EXPORTS / "layout.toml"
COMMANDS = EXPORTS / "commands.csv"

_COUNTING = r"""
import collections, json, os, sys
counts = collections.Counter()
def hook(event, args):
    if event != "open" or isinstance(args[0], int) or args[0] is None:
        return
    path, mode = os.fsdecode(args[0]), args[1]
    flags = args[2] if len(args) > 2 and isinstance(args[2], int) else 0
    if isinstance(mode, str) and any(c in mode for c in "wax+"):
        return
    if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) or not os.path.isfile(path):
        return
    counts[os.path.realpath(path)] += 1
sys.addaudithook(hook)
from metro.cli.main import metro
from metro.core import _inputs
found = []
for args in json.loads(sys.argv[2]):
    _inputs._cache.clear()  # each command as in a fresh process (the cache is keyed by path and stat)
    counts.clear()
    metro.main(args, prog_name="metro", standalone_mode=False)
    found.append(dict(counts))
with open(sys.argv[1], "w") as out:
    json.dump(found, out)
"""


def opens(tmp_path: Path, *commands: list) -> list[dict[str, int]]:
    """Run ``metro ARGS`` for each command in one fresh interpreter; return the read-opens per file."""
    record = tmp_path / "opens.json"
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"}
    given = json.dumps([[str(a) for a in args] for args in commands])
    done = subprocess.run([sys.executable, "-c", _COUNTING, str(record), given], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(record.read_text(encoding="utf-8"))


def assert_once(counts: dict[str, int], *inputs: Path) -> None:
    seen = {Path(p).name: n for p, n in counts.items()}
    got = {str(path): counts.get(os.path.realpath(path), 0) for path in inputs}
    assert all(n == 1 for n in got.values()), f"opens per input: {got} (all opens: {seen})"


EXPORT_NAMES = ("targets_points.csv", "targets_qualisys.tsv", "targets_vicon.csv", "targets.c3d",
                "targets.trc")


def test_ingest_with_pose_opens_each_input_once(tmp_path):
    """A points list, a QTM TSV, a Vicon CSV, a C3D and a TRC of the sample run, with --pose."""
    commands = [["ingest", EXPORTS / name, "-o", tmp_path / f"c{k}.h5", "--run", "r1", "--commands",
                 COMMANDS, "--truth", EXPORTS / "truth.csv", "--layout", LAYOUT, "--robot", ROBOT, "--pose"]
                for k, name in enumerate(EXPORT_NAMES)]
    for name, counts in zip(EXPORT_NAMES, opens(tmp_path, *commands), strict=True):
        assert_once(counts, EXPORTS / name, COMMANDS, EXPORTS / "truth.csv", LAYOUT, ROBOT)


def test_ingest_of_real_exports_opens_them_once(tmp_path, real_data):
    """A real QTM TSV (read into memory) and a 2 MB C3D (memory-mapped) alike."""
    exports = [real_data / "qualisys" / "pyeyesweb_QualisysTSVExample.tsv", real_data / "c3d" / "Vicon.c3d"]
    commands = [["ingest", export, "-o", tmp_path / f"c{k}.h5", "--run", "r1"]
                for k, export in enumerate(exports)]
    for export, counts in zip(exports, opens(tmp_path, *commands), strict=True):
        assert_once(counts, export)


def test_simulate_pose_calibrate_compensate_open_each_input_once(tmp_path):
    errors = SAMPLE / "errors" / "paper_table1.toml"
    sim, campaign, calibrated = tmp_path / "sim", tmp_path / "c.h5", tmp_path / "calibrated.toml"
    found = opens(
        tmp_path,
        ["simulate", "--robot", ROBOT, "--errors", errors, "--trajectory", "sine", "--axis", "z",
         "--amplitude-mm", "30", "--seed", "7", "--formats", "qualisys-tsv", "-o", sim],
        ["ingest", sim / "targets_qualisys.tsv", "-o", campaign, "--run", "sine_z", "--commands",
         sim / "commands.csv", "--layout", sim / "layout.toml", "--robot", ROBOT],
        ["pose", campaign, "--run", "sine_z"],  # (the campaign's own opens belong to the store)
        ["calibrate", campaign, "--runs", "sine_z", "--robot", ROBOT, "-o", calibrated],
        ["compensate", calibrated, "--robot", ROBOT, "--trajectory", sim / "commands.csv", "--method",
         "calibrated", "-o", tmp_path / "command.csv"])
    simulate, ingest, pose, calibrate, compensate = found
    assert_once(simulate, ROBOT, errors)
    assert_once(ingest, sim / "targets_qualisys.tsv", sim / "commands.csv", sim / "layout.toml", ROBOT)
    assert not any(Path(p).suffix in (".toml", ".csv", ".tsv") for p in pose)  # all from the campaign
    assert_once(calibrate, ROBOT)
    assert_once(compensate, calibrated, ROBOT, sim / "commands.csv")


def test_a_large_export_is_parsed_in_chunks_as_one_parse_would(tmp_path):
    """The threaded parse of one buffer (metrology._io._source.read_csv_at) equals a single parse.

    Private: no public path reaches it with a file small enough for a fast test and a
    chosen chunking; the public path is covered by the reader tests and the pose reference.
    """
    import pandas as pd

    from metro.core import open_input
    from metro.metrology._io._source import PARALLEL_BYTES, read_csv_at

    rng = np.random.default_rng(3)
    rows = 20_000
    ids = np.array(["P2", "B1", "P10", "B3"])[rng.integers(0, 4, rows)]
    table = pd.DataFrame({"frame": np.arange(rows) // 4, "id": ids, "x": rng.normal(size=rows).round(6)})
    path = tmp_path / "big.csv"
    body = table.to_csv(index=False, header=False)
    path.write_text("# a preamble line\nframe,id,x\n" + body * (PARALLEL_BYTES // len(body) + 1),
                    encoding="utf-8")
    options = {"sep": ",", "names": [0, 1, 2], "dtype": {0: "int64", 1: "category", 2: "float64"},
               "engine": "c", "index_col": False}
    with open_input(path) as found:
        assert found.size >= PARALLEL_BYTES  # (chunked)
        one = pd.read_csv(found.stream(), header=None, skiprows=2, **options)
        chunked = read_csv_at(found, 2, **options)
    pd.testing.assert_frame_equal(chunked, one)
    assert list(chunked[1].cat.categories) == ["B1", "B3", "P10", "P2"]


def test_a_chunked_parse_joins_coordinate_columns_into_one_row_buffer(tmp_path):
    """``rows_of``: the chunks' x/y/z columns are joined into one (rows, 3) buffer, equal to a single parse.

    The table's coordinate buffer (metrology._io._table.interleave) is then that buffer itself,
    not a copy; a group with a column that is not float64 is joined column by column.
    """
    import pandas as pd

    from metro.core import open_input
    from metro.metrology._io._source import PARALLEL_BYTES, read_csv_at
    from metro.metrology._io._table import interleave

    rng = np.random.default_rng(4)
    rows = 20_000
    ids = np.array(["B1", "P2"])[rng.integers(0, 2, rows)]
    table = pd.DataFrame({"frame": np.arange(rows) // 4, "id": ids,
                          **{axis: rng.normal(size=rows).round(6) for axis in "xyz"}})
    path = tmp_path / "big.csv"
    body = table.to_csv(index=False, header=False)
    path.write_text(body * (PARALLEL_BYTES // len(body) + 1), encoding="utf-8")
    options = {"sep": ",", "names": [0, 1, 2, 3, 4], "engine": "c", "index_col": False,
               "dtype": {0: "int64", 1: "category", 2: "float64", 3: "float64", 4: "float64"}}
    with open_input(path) as found:
        assert found.size >= PARALLEL_BYTES  # (chunked)
        one = pd.read_csv(found.stream(), header=None, **options)
        chunked = read_csv_at(found, 0, rows_of=[[2, 3, 4]], **options)
        mixed = read_csv_at(found, 0, rows_of=[[0, 2, 3]], **options)  # frame is int64: not grouped
    pd.testing.assert_frame_equal(chunked, one)
    pd.testing.assert_frame_equal(mixed, one)
    columns = [chunked[k].to_numpy() for k in (2, 3, 4)]
    rows_buffer = interleave(columns)
    assert rows_buffer.shape == (len(one), 3)
    assert all(np.shares_memory(rows_buffer, c) for c in columns)
    assert not np.shares_memory(mixed[2].to_numpy(), mixed[3].to_numpy())


def test_an_export_changed_on_disk_is_read_again(tmp_path):
    from metro.core import read_input

    path = tmp_path / "layout.toml"
    shutil.copy(LAYOUT, path)
    first = read_input(path)
    path.write_text(LAYOUT.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    second = read_input(path)
    assert second.data != first.data
    assert second.sha256 != first.sha256
    assert read_input(path) is second  # unchanged since: not read again



def test_a_model_is_read_once_by_the_commands_that_use_it(tmp_path):
    """evaluate, predict and compensate load the checkpoint and store its SHA-256 from one read."""
    campaign, model = tmp_path / "c.h5", tmp_path / "model.pt"
    found = opens(
        tmp_path,
        *(["ingest", EXPORTS / name, "-o", campaign, "--run", run, "--commands", COMMANDS, "--layout",
           LAYOUT, "--robot", ROBOT, "--pose"]
          for run, name in (("r1", "targets_points.csv"), ("r2", "targets_vicon.csv"))),
        ["train", campaign, "--runs", "r1", "--model", "cnn-gru", "--epochs", "2", "-o", model],
        ["evaluate", model, campaign, "--runs", "r2"],
        ["predict", model, "--trajectory", COMMANDS, "-o", tmp_path / "error.csv"],
        ["compensate", model, "--trajectory", COMMANDS, "--method", "iterative", "-o",
         tmp_path / "command.csv"])
    *_, evaluate, predict, compensate = found
    assert_once(evaluate, model)
    assert_once(predict, model, COMMANDS)
    assert_once(compensate, model, COMMANDS)
