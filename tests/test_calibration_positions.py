"""Position-only calibration (issue #26 point 6): a 3-DoF laser tracker with one SMR.

Simulated: a known robot (Table 1 errors) and SMR offset recovered from one point's
positions, through the files a lab has (a Leica tracker CSV with X/Y/Z and U(95), a
commands CSV) and the CLI.  Real: the position columns of the shared tracker log, read
as they are; that log is of a UR10 serial robot, so a hexapod calibration from it must
be refused, with the reason.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from metro.cli.main import metro
from metro.core import rotation_matrices
from metro.kinematics import (
    MIN_POSITION_POSES,
    POSITION_PARAMETER_NAMES,
    GeometricErrors,
    StewartPlatform,
    Trajectory,
    calibrate_positions,
    command_lengths,
    position_model,
    predict_reached_poses,
    sample_reachable_poses,
    validate_positions,
)

SAMPLE = Path(__file__).resolve().parent.parent / "sample_data"
SMR_MM = np.array([120.0, -40.0, 60.0])  # the reflector's nest on the platform (platform frame)
SIGMA_MM = 0.01
TRACKER = "/work/shared/real-data/tracker/ipa_Series_D_measurements_iso_cubes.csv"


@pytest.fixture
def real_robot(sample_robot, repo):
    errors = GeometricErrors.from_toml(repo / "sample_data" / "errors" / "paper_table1.toml")
    return errors.apply(sample_robot)


def smr_positions(nominal, real, commanded, rng=None):
    reached = predict_reached_poses(nominal, real, commanded)
    points = reached[:, :3] + np.einsum("nij,j->ni", rotation_matrices(reached[:, 3:]), SMR_MM)
    return points if rng is None else points + rng.normal(size=points.shape) * SIGMA_MM


def in_gauge(points: np.ndarray, nominal: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """Move platform points (flattened (7*3,): six joints and the SMR) rigidly so the fixed coordinates
    equal their nominal values (the gauge the calibration chose); returns the moved points, flattened."""
    from scipy.spatial.transform import Rotation

    moved = points.reshape(-1, 3)
    for _ in range(5):  # Gauss-Newton on the six fixed coordinates
        residual = (moved.ravel() - nominal)[fixed]
        jac = np.zeros((moved.size, 6))
        for k in range(3):
            axis = np.eye(3)[k]
            jac[:, k] = np.cross(axis, moved).ravel()
            jac[:, 3 + k] = np.tile(axis, len(moved))
        step = np.linalg.lstsq(jac[fixed], -residual, rcond=None)[0]
        moved = Rotation.from_rotvec(step[:3]).apply(moved) + step[3:]
    return moved.ravel()


def test_position_jacobian_matches_central_differences(sample_robot, rng):
    commanded = sample_reachable_poses(sample_robot, 5, rng, rotation_deg=6.0)
    lengths = command_lengths(sample_robot, commanded)
    params = rng.normal(0.0, 0.5, len(POSITION_PARAMETER_NAMES))
    _, jac, _ = position_model(sample_robot, lengths, params, SMR_MM, commanded)
    step = 1e-5
    numeric = np.empty_like(jac)
    for k in range(params.size):
        d = np.zeros_like(params)
        d[k] = step
        plus = position_model(sample_robot, lengths, params + d, SMR_MM, commanded)[0]
        minus = position_model(sample_robot, lengths, params - d, SMR_MM, commanded)[0]
        numeric[:, :, k] = (plus - minus) / (2 * step)
    np.testing.assert_allclose(jac, numeric, atol=1e-6)


@pytest.fixture(scope="module")
def position_fit():
    sample_robot = StewartPlatform.from_toml(SAMPLE / "robots" / "lab_hexapod.toml")
    real_robot = GeometricErrors.from_toml(SAMPLE / "errors" / "paper_table1.toml").apply(sample_robot)
    rng = np.random.default_rng(26)
    commanded = sample_reachable_poses(sample_robot, 200, rng, rotation_deg=6.0)
    points = smr_positions(sample_robot, real_robot, commanded, rng)
    cov = np.broadcast_to(np.eye(3) * SIGMA_MM**2, (len(points), 3, 3))
    return commanded, calibrate_positions(sample_robot, points, command_lengths(sample_robot, commanded), cov,
                                          commanded_poses=commanded)


def test_known_robot_and_smr_offset_recovered_from_positions(sample_robot, real_robot, position_fit):
    commanded, result = position_fit
    ident = result.identifiability
    assert result.converged
    assert result.measurement == "position"
    assert 0.9 < result.chi2_reduced < 1.1
    # positions never fix the platform frame: 6 of 45 directions are out of reach
    assert ident.rank == 39
    assert ident.n_estimated == 39
    assert np.all(result.parameters[~ident.estimated] == 0.0)
    # the base joints and the actuator offsets are not touched by that gauge: within 3 u
    truth_b = (real_robot.base_joints_mm - sample_robot.base_joints_mm).ravel()
    truth_l = real_robot.length_offset_mm - sample_robot.length_offset_mm
    u = result.conditional_uncertainty
    assert np.all(ident.estimated[18:42])
    assert np.max(np.abs((result.parameters[18:36] - truth_b) / u[18:36])) < 3.0
    assert np.max(np.abs((result.parameters[36:42] - truth_l) / u[36:42])) < 3.0
    # the spherical joints and the SMR: the truth moved into the calibration's platform frame (the
    # rigid motion that puts the fixed parameters at nominal), then within 3 u
    first_smr = result.smr_offset_mm - result.parameters[42:]
    nominal = np.concatenate([sample_robot.platform_joints_mm.ravel(), first_smr])
    truth = in_gauge(np.concatenate([real_robot.platform_joints_mm.ravel(), SMR_MM]), nominal,
                     ~ident.estimated[np.r_[0:18, 42:45]])
    estimate = np.concatenate([result.parameters[:18], result.parameters[42:]])
    z = (estimate - (truth - nominal)) / u[np.r_[0:18, 42:45]]
    assert np.nanmax(np.abs(z)) < 3.0
    # and the offsets were worth estimating: the truth is far from nominal in that frame
    assert np.max(np.abs(truth - nominal)) > 1.0
    # a held-out grid of the same kind: the calibrated model predicts where the SMR goes
    held = sample_reachable_poses(sample_robot, 60, np.random.default_rng(8), rotation_deg=6.0)
    validation = validate_positions(result, held, smr_positions(sample_robot, real_robot, held))
    assert validation.before.position_mae_mm > 0.3   # nominal geometry, the first SMR estimate
    assert validation.after.position_mae_mm < 0.01


def test_identifiability_report_says_what_positions_cannot_reach(sample_robot, real_robot, position_fit):
    _, result = position_fit
    gauge = result.identifiability.gauge
    assert "cannot fix the platform frame" in gauge
    assert "at most 39 of 45 parameters" in gauge
    assert f"at least {MIN_POSITION_POSES} poses" in gauge
    assert MIN_POSITION_POSES == 13
    line = result.identifiability.statement()
    assert line.startswith("fixed 6 of 45 parameters at nominal: these runs cannot identify them "
                           "(rank 39 of 45):")
    # fewer poses than needed: fewer equations than parameters, and it says so through the rank
    commanded = sample_reachable_poses(sample_robot, 8, np.random.default_rng(4), rotation_deg=6.0)
    few = calibrate_positions(sample_robot, smr_positions(sample_robot, real_robot, commanded),
                              command_lengths(sample_robot, commanded), commanded_poses=commanded)
    assert few.identifiability.rank <= 3 * 8
    assert f"(rank {few.identifiability.rank} of 45)" in few.identifiability.statement()


# ---------------------------------------------------------------- files and CLI, as a lab would

LEICA_HEADER = ("X  [mm],Y  [mm],Z  [mm],U(95)  [mm],U(95) X  [mm],U(95) Y  [mm],U(95) Z  [mm],Q0 ,Q1 ,Q2 "
                ",Q3 ,Image RMS  [µm],Target,Temperature  [°C],Pressure  [mBar],Humidity  [%],Time Stamp,OTG "
                "Applied,Delete,")


def write_smr_run(tmp_path, name, nominal, real, commanded, rng):
    """A Leica tracker CSV of one SMR (no orientation: Q0..Q3 empty) and the commands CSV."""
    points = smr_positions(nominal, real, commanded, rng)
    rows = []
    for i, (x, y, z) in enumerate(points):
        minute, second = divmod(i, 60)
        rows.append(f"{x:.4f},{y:.4f},{z:.4f},{2 * math.sqrt(3) * SIGMA_MM:.4f},{2 * SIGMA_MM:.4f},"
                    f"{2 * SIGMA_MM:.4f},{2 * SIGMA_MM:.4f},,,,,1.2,SMR 1.5in,20.5,1013.2,45.0,"
                    f"'11.10.2022 15:{minute:02d}:{second:02d}.000,True,False,")
    tracker = tmp_path / f"{name}_tracker.csv"
    tracker.write_bytes(("\r\n".join([LEICA_HEADER, *rows]) + "\r\n").encode("latin-1"))
    commands = tmp_path / f"{name}_commands.csv"
    Trajectory(time_s=np.arange(len(commanded), dtype=float), poses=commanded).to_csv(commands)
    return tracker, commands


def test_cli_position_only_calibration_from_tracker_files(tmp_path, sample_robot, sample_robot_path,
                                                           real_robot):
    rng = np.random.default_rng(61)
    campaign = tmp_path / "lab.h5"
    for name, count in (("grid", 200), ("check", 40)):
        commanded = sample_reachable_poses(sample_robot, count, rng, rotation_deg=6.0)
        tracker, commands = write_smr_run(tmp_path, name, sample_robot, real_robot, commanded, rng)
        ingest = CliRunner().invoke(metro, ["ingest", str(tracker), "-o", str(campaign), "--run", name,
                                            "--commands", str(commands)])
        assert ingest.exit_code == 0, ingest.output
    out, summary = tmp_path / "calibrated.toml", tmp_path / "calibration.json"
    result = CliRunner().invoke(metro, ["calibrate", str(campaign), "--runs", "grid", "--robot",
                                        str(sample_robot_path), "-o", str(out), "--json", str(summary),
                                        "--validate-runs", "check", "--positions"])
    assert result.exit_code == 0, result.output
    assert "200 positions of one point from 1 run(s), covariance-weighted" in result.output
    assert "rank 39/45, 39 parameters estimated" in result.output
    assert "positions only: positions of one point cannot fix the platform frame" in result.output
    assert "fixed 6 of 45 parameters at nominal" in result.output
    doc = json.loads(summary.read_text())
    assert doc["measurement"] == "position"
    assert set(doc["parameters"]) == set(POSITION_PARAMETER_NAMES)
    assert doc["validation"]["before"]["position_mae_mm"] > 0.3
    assert doc["validation"]["after"]["position_mae_mm"] < 0.02
    calibrated = StewartPlatform.from_toml(out)
    smr = np.asarray(doc["smr_offset_mm"])
    assert smr.shape == (3,)
    u_b = np.array([doc["parameters"][f"b{i + 1}_{c}_mm"]["conditional_uncertainty_mm"]
                    for i in range(6) for c in "xyz"])
    z = (calibrated.base_joints_mm - real_robot.base_joints_mm).ravel() / u_b
    assert np.max(np.abs(z)) < 3.0


def test_cli_positions_needs_one_point_per_run(sine_campaign_with_targets, sample_robot_path, tmp_path):
    result = CliRunner().invoke(metro, ["calibrate", str(sine_campaign_with_targets), "--runs", "two",
                                        "--robot", str(sample_robot_path), "-o", str(tmp_path / "c.toml"),
                                        "--positions"])
    assert result.exit_code != 0
    assert result.output.strip().splitlines()[-1] == (
        "Error: run two: position-only calibration needs the positions of one point; the run holds 2 "
        "targets (P1, P2)")


@pytest.fixture
def sine_campaign_with_targets(tmp_path):
    import pandas as pd

    from metro.metrology import Campaign, TargetTable

    rows = [{"frame": f, "time_s": float(f), "target_id": t, "x_mm": 1.0, "y_mm": 2.0, "z_mm": 3.0,
             "sigma_x_mm": 0.01, "sigma_y_mm": 0.01, "sigma_z_mm": 0.01}
            for f in range(3) for t in ("P1", "P2")]
    path = tmp_path / "two.h5"
    campaign = Campaign.create(path, {"campaign": "two"})
    campaign.write_run("two", targets=TargetTable(pd.DataFrame(rows)),
                       commands=Trajectory(time_s=np.arange(3.0), poses=np.zeros((3, 6))))
    return path


# ---------------------------------------------------------------- the real tracker log


def independent_positions(path: str) -> np.ndarray:
    """measurement_x/y/z of the ipa log, read with the csv module (';', decimal comma)."""
    with open(path, newline="", encoding="latin-1") as handle:
        rows = list(csv.DictReader(handle, delimiter=";"))
    return np.array([[float(row[f"measurement_{c}"].strip("\x00").replace(",", ".")) for c in "xyz"]
                     for row in rows])


def test_real_tracker_positions_read_as_they_are_and_hexapod_calibration_refused(tmp_path, sample_robot,
                                                                                  sample_robot_path):
    from metro import workflows
    from metro.metrology import Campaign

    campaign = tmp_path / "ipa.h5"
    ingest = CliRunner().invoke(metro, ["ingest", TRACKER, "-o", str(campaign), "--run", "cubes",
                                        "--commands", TRACKER])
    assert ingest.exit_code == 0, ingest.output
    run = Campaign(campaign).read_run("cubes")
    expected = independent_positions(TRACKER)
    assert expected.shape == (632, 3)
    assert run.targets.target_ids == ["measurement"]     # one point: a position-only run
    np.testing.assert_allclose(run.targets.data[["x_mm", "y_mm", "z_mm"]].to_numpy(), expected, atol=1e-9)
    # what the position-only path makes of it: the log's commands are a UR10's goals, far outside
    # the sample hexapod's stroke, so no hexapod parameter can be identified from it
    with pytest.raises(Exception, match=r"does not match the campaign: commanded pose 0 needs leg"):
        workflows.position_data(sample_robot, [run])
    out = tmp_path / "calibrated.toml"
    result = CliRunner().invoke(metro, ["calibrate", str(campaign), "--runs", "cubes", "--robot",
                                        str(sample_robot_path), "-o", str(out), "--positions"])
    assert result.exit_code != 0
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("Error: robot 'metro-lab-hexapod' does not match the campaign: commanded pose 0")
    assert "outside its stroke" in last
    assert not out.exists()
