"""Outputs follow their names and never destroy a file of another kind (issue #20 point 6).

Every command's file outputs are checked by the group before the command runs
(cli/_guard.py ``OUTPUT_SUFFIXES`` -> ``core.check_output``): a suffix the command does not
write is refused in one line, and an existing campaign, model checkpoint, PDF or campaign
manifest under the output's name is refused and left byte for byte as it was.
"""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from metro import core, metrology

# private on purpose: the table of output kinds every CLI writer is checked against
from metro.cli._guard import OUTPUT_SUFFIXES
from metro.cli.main import COMMANDS, metro

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data"
ROBOT = SAMPLE / "robots" / "lab_hexapod.toml"
TRAJECTORY = SAMPLE / "exports" / "commands.csv"


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def files(tmp_path) -> dict[str, Path]:
    campaign = tmp_path / "lab.h5"
    metrology.Campaign.create(campaign, {"operator": "pytest"})
    model = tmp_path / "model.pt"
    with zipfile.ZipFile(model, "w") as archive:  # what torch.save writes: a zip archive
        archive.writestr("model/data.pkl", b"weights")
    manifest = tmp_path / "campaign.toml"
    manifest.write_text((SAMPLE / "campaign" / "campaign.toml").read_text(encoding="utf-8"), encoding="utf-8")
    return {"campaign": campaign, "model": model, "manifest": manifest}


def _invoke(*args: object):
    return CliRunner().invoke(metro, [str(a) for a in args])


def _refused(result, fragment: str) -> None:
    assert result.exit_code != 0
    lines = result.output.strip().splitlines()
    assert lines[-1].startswith("Error: "), result.output
    assert fragment in lines[-1], result.output
    assert "Traceback" not in result.output


# the command lines (minus the output) of every command with a checked file output
CASES = {
    "export": lambda f, out: ("export", f["campaign"], "--run", "r1", "--what", "poses", "-o", out),
    "predict": lambda f, out: ("predict", f["model"], "--trajectory", TRAJECTORY, "-o", out),
    "compensate": lambda f, out: ("compensate", f["model"], "--trajectory", TRAJECTORY, "--method",
                                  "dual-loop", "-o", out),
    "refine": lambda f, out: ("refine", f["campaign"], "--run", "r1", "--desired", TRAJECTORY, "-o", out),
    "calibrate": lambda f, out: ("calibrate", f["campaign"], "--runs", "r1", "--robot", ROBOT, "-o", out),
    "train": lambda f, out: ("train", f["campaign"], "--runs", "r1", "-o", out),
    "evaluate": lambda f, out: ("evaluate", f["model"], f["campaign"], "--runs", "r1", "--json", out),
    "ingest": lambda f, out: ("ingest", TRAJECTORY, "-o", out, "--run", "r1"),
}


def test_every_file_output_of_every_command_is_checked():
    checked = {path[0] for path, _ in OUTPUT_SUFFIXES}
    assert set(CASES) | {"report"} == checked
    assert checked <= set(COMMANDS)


@pytest.mark.parametrize("command", sorted(CASES))
def test_an_output_suffix_the_command_cannot_write_is_refused_in_one_line(command, files, tmp_path):
    wrong = tmp_path / ("out.txt" if command != "export" else "poses.json")
    result = _invoke(*CASES[command](files, wrong))
    if command == "ingest":  # the campaign writers' own message (cli/_guard.py) speaks first
        _refused(result, f"{wrong}: a campaign is an HDF5 file; name it *.h5 (nothing was written)")
    else:
        _refused(result, f"{wrong}: metro {command} writes ")
        assert f"not {wrong.suffix}; nothing was written" in result.output
    assert not wrong.exists()


@pytest.mark.parametrize("command", sorted(CASES))
def test_a_campaign_under_the_output_name_is_never_overwritten(command, files, tmp_path):
    suffix = next(s for (path, _), suffixes in OUTPUT_SUFFIXES.items() if path == (command,)
                  for s in suffixes)
    if command == "ingest":  # a campaign writer: a model checkpoint named *.h5 is the other kind
        victim, kind = tmp_path / "renamed.h5", "model checkpoint"
        victim.write_bytes(files["model"].read_bytes())
    else:
        victim, kind = tmp_path / f"renamed{suffix}", "campaign HDF5"
        victim.write_bytes(files["campaign"].read_bytes())
    before = _sha(victim)
    result = _invoke(*CASES[command](files, victim))
    _refused(result, f"{victim}: is a {kind} file; metro {command} would replace it")
    assert _sha(victim) == before


@pytest.mark.parametrize("command", ["predict", "compensate"])
def test_predict_and_compensate_onto_the_campaign_file_leave_it_unchanged(command, files):
    before = _sha(files["campaign"])
    result = _invoke(*CASES[command](files, files["campaign"]))
    _refused(result, "writes CSV files (-o *.csv), not .h5")
    assert _sha(files["campaign"]) == before
    assert metrology.Campaign(files["campaign"]).run_names() == []


def test_calibrate_never_replaces_a_campaign_manifest(files):
    before = _sha(files["manifest"])
    result = _invoke(*CASES["calibrate"](files, files["manifest"]))
    _refused(result, "is a campaign manifest file; metro calibrate would replace it with a TOML file")
    assert _sha(files["manifest"]) == before


def test_report_writes_the_format_its_name_says_and_refuses_a_contradiction(files, tmp_path):
    result = _invoke("report", files["campaign"], "-o", tmp_path / "r.pdf", "--format", "html")
    assert result.exit_code != 0
    assert "-o " in result.output
    assert "names a PDF file but --format is html" in result.output
    result = _invoke("report", files["campaign"], "-o", tmp_path / "r.txt")
    _refused(result, "metro report writes HTML, PDF files (-o *.html or *.pdf), not .txt")
    victim = tmp_path / "old.pdf"
    victim.write_bytes(files["campaign"].read_bytes())
    result = _invoke("report", files["campaign"], "-o", tmp_path / "old")
    _refused(result, f"{victim}: is a campaign HDF5 file")
    assert not (tmp_path / "old.html").exists()


def test_file_kinds_are_read_from_the_bytes(files, tmp_path):
    assert core.file_kind(files["campaign"]) == "campaign HDF5"
    assert core.file_kind(files["model"]) == "model checkpoint"
    assert core.file_kind(files["manifest"]) == "campaign manifest"
    assert core.file_kind(ROBOT) is None  # a robot TOML: calibrate may replace it
    assert core.file_kind(tmp_path / "missing.csv") is None
    assert core.check_output(tmp_path / "a.CSV", (".csv",), "metro export") == ".csv"


@pytest.fixture(scope="module")
def targets_campaign(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("export") / "c.h5"
    exports = SAMPLE / "exports"
    result = _invoke("ingest", exports / "targets.c3d", "-o", path, "--run", "r1", "--layout",
                     exports / "layout.toml", "--commands", exports / "commands.csv", "--pose")
    assert result.exit_code == 0, result.output
    return path


@pytest.mark.parametrize("name", ["t.csv", "t.tsv", "t.c3d"])
def test_export_writes_the_targets_in_the_format_the_name_says(targets_campaign, tmp_path, name):
    out = tmp_path / name
    result = _invoke("export", targets_campaign, "--run", "r1", "--what", "targets", "-o", out)
    assert result.exit_code == 0, result.output
    expected = {".csv": "points", ".tsv": "qualisys-tsv", ".c3d": "c3d"}[out.suffix]
    assert metrology.detect_format(out) == expected
    back = metrology.read_targets(out).data
    stored = metrology.Campaign(targets_campaign).read_run("r1", parts=("targets",)).targets.data
    # the same targets in every frame (C3D holds float32 points: 1e-4 mm)
    assert len(back) == len(stored)
    key = ["frame", "target_id"]
    a = back.sort_values(key)[["x_mm", "y_mm", "z_mm"]].to_numpy()
    b = stored.sort_values(key)[["x_mm", "y_mm", "z_mm"]].to_numpy()
    assert abs(a - b).max() < (1e-4 if out.suffix == ".c3d" else 1e-9)


@pytest.mark.parametrize("what", ["poses", "errors"])
def test_export_refuses_a_target_format_for_poses_and_errors(targets_campaign, tmp_path, what):
    out = tmp_path / "x.c3d"
    result = _invoke("export", targets_campaign, "--run", "r1", "--what", what, "-o", out)
    _refused(result, f"{out}: the {what} are written as *.csv, not .c3d; nothing was written")
    assert not out.exists()
