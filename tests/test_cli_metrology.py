"""metro ingest / pose / export / info end to end, on simulator output in every format."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from io_corpus import CASES, DEFAULT_LAYOUT

from metro import kinematics, metrology, workflows
from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent
FORMATS = ["points", "points-per-epoch", "qualisys-tsv", "vicon-csv", "c3d"]


def sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def invoke(*args):
    return CliRunner().invoke(metro, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    """A simulated circle run (300 frames at 100 Hz) written in every export format.

    P2 is occluded in frames 50-59 (3 platform targets: exact fit, kept) and P3 and P4
    in frames 100-104 (2 platform targets: flagged, no pose).
    """
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.circle_trajectory("xy", 20.0, 1.0, cycles=3, samples_per_cycle=100, center=robot)
    result = kinematics.simulate(robot, trajectory, seed=11,
                                 occlusions={"P2": np.arange(50, 60), "P3": np.arange(100, 105),
                                             "P4": np.arange(100, 105)})
    out = tmp_path_factory.mktemp("sim")
    paths = metrology.write_simulated_run(result, out)
    robot_path = out / "robot.toml"
    robot_path.write_text(robot.to_toml(), encoding="utf-8")
    return {"paths": paths, "result": result, "robot": robot_path, "dir": out}


def ingest_args(sim, fmt, campaign, run=None):
    paths = sim["paths"]
    return ["ingest", paths[fmt], "-o", campaign, "--run", run or fmt, "--commands", paths["commands"],
            "--truth", paths["truth"], "--layout", paths["layout"], "--robot", sim["robot"]]


@pytest.mark.parametrize("fmt", FORMATS)
def test_end_to_end_every_format(sim_dir, tmp_path, fmt):
    """Poses match the truth within 2x the theoretical (first-order) RMS; U (k=2) covers 90-99 %."""
    campaign = tmp_path / "campaign.h5"
    result = invoke(*ingest_args(sim_dir, fmt, campaign))
    assert result.exit_code == 0, result.output
    assert f"run '{fmt}'" in result.output
    result = invoke("pose", campaign, "--run", fmt)  # ids from the stored layout
    assert result.exit_code == 0, result.output
    assert "5 of 300 frames: fewer than 3 platform targets" in result.output
    run = metrology.Campaign(campaign).read_run(fmt)
    series, truth = run.poses, run.truth.poses
    assert series.valid.sum() >= 300 - 5 - 6  # the 5 occluded frames, rare gate hits
    assert np.isnan(series.poses[100:105]).all()
    assert series.valid[50:60].all()
    valid = series.valid
    error = series.poses[valid] - truth[valid]
    theoretical = np.sqrt(np.mean(np.diagonal(series.covariance[valid], axis1=1, axis2=2), axis=0))
    rms = np.sqrt(np.mean(error**2, axis=0))
    assert np.all(rms <= 2 * theoretical), (rms, theoretical)
    coverage = (np.abs(error) <= series.expanded_uncertainty[valid]).mean(axis=0)
    assert np.all((coverage >= 0.90) & (coverage <= 0.99)), coverage
    assert run.errors is not None
    np.testing.assert_array_equal(run.errors.valid, valid)
    np.testing.assert_allclose(run.errors.error[valid], series.poses[valid] - run.commands.poses[valid],
                               atol=1e-9)


def test_monte_carlo_and_first_order_agree(sim_dir, tmp_path):
    campaign = tmp_path / "campaign.h5"
    assert invoke(*ingest_args(sim_dir, "points", campaign, "r")).exit_code == 0
    linear = workflows.pose_run(campaign, "r").poses
    mc = workflows.pose_run(campaign, "r", uncertainty="mc", mc_samples=500, seed=3, replace=True).poses
    both = linear.valid & mc.valid
    ratio = np.sqrt(np.diagonal(mc.covariance[both], axis1=1, axis2=2)
                    / np.diagonal(linear.covariance[both], axis1=1, axis2=2))
    assert np.all(np.abs(np.median(ratio, axis=0) - 1) < 0.10), np.median(ratio, axis=0)


def test_export_poses_targets_errors_and_info(sim_dir, tmp_path):
    campaign = tmp_path / "campaign.h5"
    assert invoke(*ingest_args(sim_dir, "c3d", campaign, "run1")).exit_code == 0
    result = invoke("pose", campaign, "--run", "run1", "--base-targets", "B1,B2,B3,B4",
                    "--platform-targets", "P1,P2,P3,P4")
    assert result.exit_code == 0, result.output
    assert "median U (k=2): x_mm" in result.output
    out = tmp_path / "poses.csv"
    assert invoke("export", campaign, "--run", "run1", "--what", "poses", "-o", out).exit_code == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[:8] == ["frame", "time_s", "x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg"]
    assert header[8:14] == ["U_x_mm", "U_y_mm", "U_z_mm", "U_alpha_deg", "U_beta_deg", "U_gamma_deg"]
    poses = pd.read_csv(out)
    series = metrology.Campaign(campaign).read_run("run1").poses
    np.testing.assert_allclose(poses[["x_mm", "gamma_deg"]].to_numpy(), series.poses[:, [0, 5]], atol=1e-6,
                               equal_nan=True)
    errors_csv = tmp_path / "errors.csv"
    assert invoke("export", campaign, "--run", "run1", "--what", "errors", "-o", errors_csv).exit_code == 0
    assert "error_x_mm" in errors_csv.read_text().splitlines()[0]
    # round trip: targets export -> read gives the same ids and coordinates (1e-9 mm)
    targets_csv = tmp_path / "targets.csv"
    assert invoke("export", campaign, "--run", "run1", "--what", "targets", "-o", targets_csv).exit_code == 0
    stored = metrology.Campaign(campaign).read_run("run1").targets.data
    back = metrology.read_targets(targets_csv).data
    assert back["target_id"].tolist() == stored["target_id"].tolist()
    np.testing.assert_allclose(back[["x_mm", "y_mm", "z_mm"]].to_numpy(),
                               stored[["x_mm", "y_mm", "z_mm"]].to_numpy(), rtol=0, atol=1e-9)
    result = invoke("info", campaign)
    assert result.exit_code == 0
    assert "metro-campaign v2" in result.output
    assert "- run1: targets, poses, commands, errors, truth" in result.output
    assert "uncertainty linear" in result.output


def test_existing_run_is_refused_and_left_byte_identical(sim_dir, tmp_path):
    campaign = tmp_path / "campaign.h5"
    assert invoke(*ingest_args(sim_dir, "points", campaign, "r")).exit_code == 0
    before = sha(campaign)
    result = invoke(*ingest_args(sim_dir, "points", campaign, "r"))
    assert result.exit_code != 0
    expected = f"Error: {campaign}: run 'r' already exists (use --replace to overwrite it)"
    assert result.output.strip() == expected
    assert sha(campaign) == before
    assert invoke(*ingest_args(sim_dir, "c3d", campaign, "r"), "--replace").exit_code == 0
    assert metrology.Campaign(campaign).read_run("r").attrs["provenance"]["format"] == "c3d"
    # the workflow says it in the lab's words; only the command line names its option
    from metro import workflows

    with pytest.raises(workflows.RunExistsError) as caught:
        workflows.ingest_run(campaign, [sim_dir["paths"]["points"]], "r",
                             files=workflows.RunFiles(layout=sim_dir["paths"]["layout"]))
    assert str(caught.value) == f"{campaign}: run 'r' already exists"


@pytest.mark.parametrize(("args", "message"), [
    (["pose", "{c}", "--run", "nope"], "no run 'nope' (runs: r)"),
    (["pose", "{c}", "--run", "r", "--base-targets", "B1,B2"], "base targets: need at least 3 ids"),
    (["pose", "{c}", "--run", "r", "--platform-targets", "P1,P2,P9"], "target 'P9' does not occur"),
    (["pose", "{c}", "--run", "r", "--align", "later"], "expected shared-clock, xcorr or offset=SECONDS"),
    (["export", "{c}", "--run", "r", "--what", "poses", "-o", "{t}/p.csv"], "has no poses"),
    (["ingest", "{t}/missing.csv", "-o", "{c}", "--run", "x"], "missing.csv: no such file"),
    (["ingest", "{s}/targets_points.csv", "-o", "{c}", "--run", "x", "--commands", "{t}/none.csv"],
     "none.csv: no such file"),
    (["ingest", "{s}/targets_points.csv", "-o", "{c}", "--run", "a/b"],
     "must be non-empty, printable and contain no '/'"),
])
def test_cli_errors_are_one_line_and_leave_the_campaign(sim_dir, tmp_path, args, message):
    campaign = tmp_path / "campaign.h5"
    paths = sim_dir["paths"]
    assert invoke("ingest", paths["points"], "-o", campaign, "--run", "r", "--layout",
                  paths["layout"]).exit_code == 0
    before = sha(campaign)
    filled = [a.format(c=campaign, t=tmp_path, s=sim_dir["dir"]) for a in args]
    result = invoke(*filled)
    assert result.exit_code != 0
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert lines[0].startswith("Error: ")
    assert message in lines[0]
    assert "Traceback" not in result.output
    assert sha(campaign) == before
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize("case", [c for c in CASES if c.reader == "targets"], ids=lambda c: c.id)
def test_bad_input_corpus_through_the_cli(sim_dir, tmp_path, case):
    """Every corpus file: a one-line error and a byte-identical campaign, or a recorded warning."""
    campaign = tmp_path / "campaign.h5"
    shutil.copy(sim_dir["paths"]["points"], tmp_path / "good.csv")
    assert invoke("ingest", tmp_path / "good.csv", "-o", campaign, "--run", "good").exit_code == 0
    before = sha(campaign)
    args = ["ingest", case.path, "-o", campaign, "--run", "bad"]
    if case.format:
        args += ["--format", case.format]
    if case.layout:
        args += ["--layout", case.layout]
    result = invoke(*args)
    if case.fatal:
        assert result.exit_code != 0, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1, result.output
        assert lines[0].startswith("Error: ")
        assert case.message in lines[0]
        assert sha(campaign) == before
    else:
        assert result.exit_code == 0, result.output
        assert case.message in result.output
        assert metrology.Campaign(campaign).run_names() == ["bad", "good"]


def test_frame_with_two_platform_targets_is_flagged(tmp_path):
    campaign = tmp_path / "campaign.h5"
    source = next(c for c in CASES if c.id == "two_platform_targets.csv")
    result = invoke("ingest", source.path, "-o", campaign, "--run", "r", "--layout", DEFAULT_LAYOUT)
    assert result.exit_code == 0, result.output
    result = invoke("pose", campaign, "--run", "r")
    assert result.exit_code == 0, result.output
    assert "1 of 3 frames: fewer than 3 platform targets: no platform frame (first: frame 1)" in result.output
    series = metrology.Campaign(campaign).read_run("r").poses
    assert series.valid.tolist() == [True, False, True]
    assert np.isnan(series.poses[1]).all()


def test_instrument_bound_assumption_without_export_sigmas(tmp_path):
    """C3D carries no sigmas: the recorded assumption (figure read as a bound, /sqrt 3) is used."""
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.sine_trajectory("z", 10.0, 1.0, cycles=4, samples_per_cycle=100, center=robot)
    effects = kinematics.NonGeometricEffects(noise_is_bound=True)
    result = kinematics.simulate(robot, trajectory, effects=effects, seed=5)
    paths = metrology.write_simulated_run(result, tmp_path / "sim", formats=["c3d"])
    campaign = tmp_path / "campaign.h5"
    run = invoke("ingest", paths["c3d"], "-o", campaign, "--run", "r", "--truth", paths["truth"],
                 "--layout", paths["layout"], "--instrument", "bound")
    assert run.exit_code == 0, run.output
    robot_path = tmp_path / "robot.toml"
    robot_path.write_text(robot.to_toml(), encoding="utf-8")
    assert invoke("pose", campaign, "--run", "r", "--robot", robot_path).exit_code == 0
    store = metrology.Campaign(campaign)
    assert store.metadata()["uncertainty_assumption"]["kind"] == "bound"
    data = store.read_run("r")
    series = data.poses
    assert series.parameters["sigma_coordinates_from_export"] == 0
    error = series.poses[series.valid] - data.truth.poses[series.valid]
    coverage = (np.abs(error) <= series.expanded_uncertainty[series.valid]).mean(axis=0)
    assert np.all((coverage >= 0.90) & (coverage <= 0.99)), coverage
    mc = workflows.pose_run(campaign, "r", uncertainty="mc", mc_samples=400, seed=1, replace=True).poses
    ratio = np.sqrt(np.diagonal(mc.covariance[series.valid], axis1=1, axis2=2)
                    / np.diagonal(series.covariance[series.valid], axis1=1, axis2=2))
    assert np.all(np.abs(np.median(ratio, axis=0) - 1) < 0.10), np.median(ratio, axis=0)


def test_pose_without_robot_warns_about_the_frame_offset(tmp_path):
    from click.testing import CliRunner

    from metro.cli.main import metro

    sample = Path(__file__).resolve().parent.parent / "sample_data"
    exports = sample / "exports"
    runner = CliRunner()
    outputs = {}
    for name, extra in (("bare", []), ("robot", ["--robot", str(sample / "robots" / "lab_hexapod.toml")])):
        campaign = tmp_path / f"{name}.h5"
        ingest = runner.invoke(metro, [
            "ingest", str(exports / "targets_points.csv"), "-o", str(campaign), "--run", "r",
            "--layout", str(exports / "layout.toml"), "--commands", str(exports / "commands.csv"), *extra])
        assert ingest.exit_code == 0, ingest.output
        pose = runner.invoke(metro, ["pose", str(campaign), "--run", "r"])
        assert pose.exit_code == 0, pose.output
        outputs[name] = pose.output
    assert "no robot description" in outputs["bare"]
    assert "no robot description" not in outputs["robot"]


@pytest.mark.parametrize("command", ["ingest", "pose"])
def test_no_implementation_knobs_in_the_help(command):
    """The parser, the pose maths and the HDF5 filter are not technician options."""
    result = invoke(command, "--help")
    assert result.exit_code == 0
    for option in ("--parser", "--engine", "--compression"):
        assert option not in result.output
