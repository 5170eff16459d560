"""Campaign manifest: loading, defaults, and one-line errors that name the key."""

from __future__ import annotations

import textwrap

import pytest
from click.testing import CliRunner

from metro.batch import BatchError, Manifest
from metro.cli.main import metro

BASE = """
[campaign]
name = "mini"
operator = "A. Tester"
lab = "metrology lab"

[robot]
file = "robot.toml"

[layout]
file = "layout.toml"

[instrument]
name = "MoveInspect XR"
[instrument.uncertainty]
constant_mm = 0.005
per_metre_mm = 0.010
interpretation = "bound"

[defaults]
format_options = { units = "mm" }

[plan.pose]
uncertainty = "none"

[plan.model]
kind = "linear"

[plan.compensation]
methods = ["dual-loop"]

[plan.report]
title = "Mini"
formats = ["html"]

[[runs]]
name = "sine_10"
files = ["a.csv"]
commands = "a_cmd.csv"
role = "train"
trajectory = { kind = "sine", amplitude_mm = 10.0 }

[[runs]]
name = "sine_20"
files = ["b.tsv"]
format = "qualisys-tsv"
commands = "b_cmd.csv"
role = ["test", "compensate"]
options = { align = "offset=0.25" }
"""


def write(tmp_path, text: str):
    path = tmp_path / "campaign.toml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def test_loads_and_resolves_paths(tmp_path):
    manifest = Manifest.from_toml(write(tmp_path, BASE))
    assert manifest.campaign.name == "mini"
    assert manifest.robot == tmp_path / "robot.toml"
    assert manifest.instrument.interpretation == "bound"
    assert [r.name for r in manifest.runs] == ["sine_10", "sine_20"]
    first, second = manifest.runs
    assert first.files == (tmp_path / "a.csv",)
    assert first.commands == tmp_path / "a_cmd.csv"
    assert first.roles == ("train",)
    assert first.format is None
    assert first.format_options == {"units": "mm"}
    assert first.trajectory == {"kind": "sine", "amplitude_mm": 10.0}
    assert second.roles == ("test", "compensate")
    assert second.align == "offset=0.25"
    assert manifest.plan.steps == ("ingest", "pose", "train", "evaluate", "compensate", "report")
    assert manifest.plan.model.kind == "linear"
    assert manifest.plan.report.formats == ("html",)
    assert [r.name for r in manifest.runs_with_role("compensate")] == ["sine_20"]
    meta = manifest.metadata()
    assert meta["operator"] == "A. Tester"
    assert '"interpretation": "bound"' in meta["uncertainty_assumption"]


def test_plan_without_model_drops_model_steps(tmp_path):
    text = BASE.replace('[plan.model]\nkind = "linear"\n', "").replace(
        '[plan.compensation]\nmethods = ["dual-loop"]\n', "")
    manifest = Manifest.from_toml(write(tmp_path, text))
    assert manifest.plan.model is None
    assert manifest.plan.steps == ("ingest", "pose", "report")


def test_missing_files_are_listed(tmp_path):
    manifest = Manifest.from_toml(write(tmp_path, BASE))
    problems = manifest.missing_files()
    assert any(p.startswith("robot.file") for p in problems)
    assert any(p.startswith("runs[1].files[0] (sine_20)") for p in problems)
    (tmp_path / "robot.toml").write_text("", encoding="utf-8")
    assert not any(p.startswith("robot.file") for p in manifest.missing_files())


@pytest.mark.parametrize(("old", "new", "match"), [
    ('role = "train"', 'role = "trian"', r"runs\[0\]\.role: expected one of train, test, compensate"),
    ('name = "sine_20"', 'name = "sine_10"', r"runs\[1\]\.name: duplicate run name 'sine_10'"),
    ('name = "sine_20"', 'name = "bad/name"', r"runs\[1\]\.name: invalid run name"),
    ('files = ["a.csv"]', "files = []", r"runs\[0\]\.files: empty list"),
    ('files = ["a.csv"]', "files = 3", r"runs\[0\]\.files: expected an array or a string, got int"),
    ('format = "qualisys-tsv"', 'formt = "qualisys-tsv"', r"runs\[1\]\.formt: unknown key"),
    ('offset=0.25', 'sometimes', r"runs\[1\]\.options\.align: expected shared-clock, xcorr or offset"),
    ('interpretation = "bound"', 'interpretation = "maybe"',
     r"instrument\.uncertainty\.interpretation: expected one of standard, bound"),
    ("constant_mm = 0.005", "constant_mm = -1.0",
     r"instrument\.uncertainty\.constant_mm: must be a non-negative"),
    ("constant_mm = 0.005", 'constant_mm = "five"', r"constant_mm: expected a number, got str"),
    ('uncertainty = "none"', 'uncertainty = "exact"', r"plan\.pose\.uncertainty: expected one of"),
    ('name = "mini"', 'title = "mini"', r"campaign\.name: missing \(required\)"),
    ('role = "train"', 'role = ["train", "test"]', r"runs\[0\]\.role: a run cannot be both"),
    ('commands = "a_cmd.csv"', "", r"runs\[0\]\.commands: missing: role 'train' needs the commanded"),
])
def test_errors_name_the_key(tmp_path, old, new, match):
    assert old in BASE
    with pytest.raises(BatchError, match=match) as info:
        Manifest.from_toml(write(tmp_path, BASE.replace(old, new, 1)))
    assert "\n" not in str(info.value)
    assert str(tmp_path / "campaign.toml") in str(info.value)


def test_calibration_plan(tmp_path):
    text = BASE + "\n[plan.calibration]\noptions = { rcond = 1e-8 }\n"
    manifest = Manifest.from_toml(write(tmp_path, text))
    assert manifest.plan.calibration.options == {"rcond": 1e-8}
    assert manifest.plan.steps[:3] == ("ingest", "pose", "calibrate")
    no_robot = BASE.replace('[robot]\nfile = "robot.toml"\n', "")
    with pytest.raises(BatchError, match=r"plan\.calibration: needs robot\.file"):
        Manifest.from_toml(write(tmp_path, no_robot + "\n[plan.calibration]\n"))
    residual = BASE.replace('methods = ["dual-loop"]', 'methods = ["calibrated+residual"]')
    with pytest.raises(BatchError, match=r"plan\.compensation\.methods: calibrated\+residual needs "
                                            r"\[plan\.calibration\]"):
        Manifest.from_toml(write(tmp_path, residual))
    calibrated = BASE.replace('methods = ["dual-loop"]', 'methods = ["calibrated"]')
    with pytest.raises(BatchError, match=r"methods: calibrated needs \[plan\.calibration\]"):
        Manifest.from_toml(write(tmp_path, calibrated))
    accepted = Manifest.from_toml(write(tmp_path, residual + "\n[plan.calibration]\n"))
    assert accepted.plan.compensation.methods == ("calibrated+residual",)


def test_model_needs_a_training_run(tmp_path):
    with pytest.raises(BatchError, match="no run has role 'train'"):
        Manifest.from_toml(write(tmp_path, BASE.replace('role = "train"', 'role = "test"')))


def test_unreadable_files(tmp_path):
    with pytest.raises(BatchError, match="no such manifest file"):
        Manifest.from_toml(tmp_path / "absent.toml")
    with pytest.raises(BatchError, match="not valid TOML"):
        Manifest.from_toml(write(tmp_path, "[campaign\nname = 1"))
    with pytest.raises(BatchError, match=r"runs: missing \(required\)"):
        Manifest.from_toml(write(tmp_path, '[campaign]\nname = "x"\n'))
    with pytest.raises(BatchError, match=r"version: unsupported manifest version 7"):
        Manifest.from_toml(write(tmp_path, "version = 7\n" + BASE))


def test_cli_validate_reports_missing_files(tmp_path):
    path = write(tmp_path, BASE)
    result = CliRunner().invoke(metro, ["campaign", "validate", str(path)])
    assert result.exit_code == 1
    assert "Error: 6 referenced file(s) missing" in result.output
    for name in ("robot.toml", "layout.toml", "a.csv", "a_cmd.csv", "b.tsv", "b_cmd.csv"):
        (tmp_path / name).write_text("", encoding="utf-8")
    result = CliRunner().invoke(metro, ["campaign", "validate", str(path)])
    assert result.exit_code == 0, result.output
    assert "campaign 'mini': 2 run(s)" in result.output
    assert result.output.rstrip().endswith("manifest OK")


def test_cli_validate_bad_manifest_is_one_line(tmp_path):
    path = write(tmp_path, BASE.replace('role = "train"', 'role = "trian"'))
    result = CliRunner().invoke(metro, ["campaign", "validate", str(path)])
    assert result.exit_code == 1
    assert result.output.startswith("Error: ")
    assert result.output.count("\n") == 1
    assert "runs[0].role" in result.output
