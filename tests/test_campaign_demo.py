"""The shipped sample campaign, its generator, `metro demo` and `metro campaign status`."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from metro import batch, reports
from metro.batch import SAMPLE_MANIFEST, Manifest
from metro.cli.main import metro

DATA_FILES = ("commands.csv", "sent_commands.csv", "truth.csv", "targets_points.csv",
              "targets_points.txt", "targets_qualisys.tsv", "targets_vicon.csv", "targets.c3d")
TEST_RUNS = {f"{k}_{a}" for k in ("sine_x", "circle_xy") for a in (20, 40, 60)}


def test_sample_manifest_is_valid_and_complete():
    manifest = Manifest.from_toml(SAMPLE_MANIFEST)
    assert manifest.missing_files() == []
    names = [r.name for r in manifest.runs]
    assert len(names) == 20
    train = {r.name for r in manifest.runs_with_role("train")}
    test = {r.name for r in manifest.runs_with_role("test")}
    assert train == {f"{k}_{a}" for k in ("sine_x", "circle_xy") for a in (10, 30, 50)}
    assert test == TEST_RUNS
    compensated = {r.name: r for r in manifest.runs if r.compensated_from}
    assert {r.compensated_from for r in compensated.values()} == TEST_RUNS
    for run in compensated.values():
        assert run.roles == ()  # never used to train or score the model
        assert run.commands == manifest.run(run.compensated_from).commands  # the desired path
    loop = sorted((r.refinement.iteration, r.name) for r in manifest.runs if r.refinement is not None)
    assert loop == [(0, "circle_xy_40"), (1, "circle_xy_40_ilc1"), (2, "circle_xy_40_ilc2")]
    assert {r.refinement.desired for r in manifest.runs if r.refinement} == {
        manifest.run("circle_xy_40").commands}
    formats = {r.format for r in manifest.runs}
    assert formats == {"points", "qualisys-tsv", "vicon-csv", "c3d"}
    total = sum(p.stat().st_size for p in SAMPLE_MANIFEST.parent.rglob("*") if p.is_file())
    assert total < 4e6, f"sample campaign is {total / 1e6:.1f} MB"
    result = CliRunner().invoke(metro, ["campaign", "validate", str(SAMPLE_MANIFEST)])
    assert result.exit_code == 0, result.output
    assert result.output.rstrip().endswith("manifest OK")


@pytest.mark.slow
def test_generator_reproduces_the_shipped_files(tmp_path, repo):
    out = tmp_path / "campaign"
    subprocess.run([sys.executable, str(repo / "tools" / "make_sample_campaign.py"), "--out", str(out)],
                   check=True, capture_output=True, cwd=repo, timeout=300)
    shipped = SAMPLE_MANIFEST.parent
    def manifest_lines(path):  # the robot and layout paths are relative to the output folder
        return [line for line in path.read_text().splitlines() if not line.startswith("file = ")]

    assert manifest_lines(out / "campaign.toml") == manifest_lines(shipped / "campaign.toml")
    compared = 0
    for path in sorted((shipped / "runs").rglob("*")):
        if path.name in DATA_FILES:
            twin = out / path.relative_to(shipped)
            assert twin.read_bytes() == path.read_bytes(), f"{path.relative_to(shipped)} differs"
            compared += 1
    # 12 runs x (commands, truth, export) + 6 x (sent commands, truth, C3D) + 2 refinement runs x 3
    assert compared == 60


def _check_demo_outputs(out):
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] is True
    for name in ("campaign.h5", "model.pt", "calibrated_robot.toml", "reports/campaign.html",
                 "reports/campaign.pdf"):
        assert (out / name).stat().st_size > 0, name
    assert len(list((out / "compensated").glob("*.csv"))) == 18  # 6 runs x 3 methods
    dcc = reports.read_dcc(out / "reports" / "campaign.dcc.xml")  # the demo states what a DCC needs
    assert dcc.valid
    assert dcc.document == (out / "reports" / "campaign.pdf").read_bytes()
    calibrate = next(s for s in summary["steps"] if s["step"] == "calibrate")
    assert calibrate["status"] == "done"
    assert "held-out position MAE" in calibrate["detail"]
    rows = {r["run"]: r for r in summary["runs"]}
    assert rows["circle_xy_40"]["flagged"] == 46  # 40 frames without P3 + 6 without P1
    for row in rows.values():
        assert row["frames"] == 400
        if "test" in row["roles"]:
            # the Table 1 errors (~1.2 mm) are mostly learned: what remains is near the
            # noise floor (+-0.04 mm uniform per axis plus photogrammetric noise)
            assert row["predicted_residual_mm"] < 0.1 * row["measured_error_mm"]
        if row["compensated_from"]:
            # measured again with the dual-loop command: the paper's ~90 % reduction
            before = rows[row["compensated_from"]]["measured_error_mm"]
            assert row["measured_error_mm"] < 0.1 * before
            # the shipped runs executed exactly the command this campaign computes
            shipped = pd.read_csv(SAMPLE_MANIFEST.parent / "runs" / row["run"] / "sent_commands.csv")
            computed = pd.read_csv(out / "compensated" / f"{row['compensated_from']}.dual-loop.csv")
            np.testing.assert_allclose(computed.to_numpy(), shipped.to_numpy(), rtol=0, atol=2e-6)
    # the refinement loop: measured against the desired trajectory, iteration by iteration
    loop = [rows[name] for name in ("circle_xy_40", "circle_xy_40_ilc1", "circle_xy_40_ilc2")]
    assert [row["iteration"] for row in loop] == [0, 1, 2]
    assert loop[1]["measured_error_mm"] < 0.1 * loop[0]["measured_error_mm"]
    assert loop[2]["measured_error_mm"] < 1.1 * loop[1]["measured_error_mm"]  # at the noise floor
    for k in (1, 2):  # the shipped runs executed the commands this campaign refines
        shipped = pd.read_csv(SAMPLE_MANIFEST.parent / "runs" / f"circle_xy_40_ilc{k}" / "commands.csv",
                              comment="#")
        computed = pd.read_csv(out / "refined" / f"circle_xy_40.it{k}.csv", comment="#")
        np.testing.assert_allclose(computed.to_numpy(), shipped.to_numpy(), rtol=0, atol=2e-6)
    assert (out / "refined" / "circle_xy_40.it3.csv").exists()  # the next command


@pytest.mark.slow
def test_metro_demo_end_to_end(tmp_path):
    out = tmp_path / "demo"
    result = CliRunner().invoke(metro, ["demo", "--out", str(out), "--no-progress"])
    assert result.exit_code == 0, result.output
    assert "Where to look:" in result.output
    assert str(out / "reports" / "campaign.html") in result.output
    _check_demo_outputs(out)
    status = CliRunner().invoke(metro, ["campaign", "status", str(out)])
    assert status.exit_code == 0
    assert "circle_xy_40" in status.output


def test_status_without_summary_is_one_line(tmp_path):
    result = CliRunner().invoke(metro, ["campaign", "status", str(tmp_path)])
    assert result.exit_code == 1
    assert result.output.startswith("Error: ")
    assert "no summary yet" in result.output


def test_demo_refuses_a_missing_sample(tmp_path):
    with pytest.raises(batch.BatchError, match="campaign manifest not found"):
        batch.run_demo(tmp_path / "out", manifest=tmp_path / "absent.toml")
