"""Calibration on runs that excite only part of the geometry (issue #20 point 2).

The tour's runs move the platform along x only: 18 of the 42 parameter directions
are excited, and only 12 of those are worth estimating (the others would make the workspace worse).  ``metro
calibrate`` then estimates those, fixes the rest at nominal, says so in one line,
and the calibrated robot must be better on held-out runs of the same kind and no
worse on poses the runs never visited.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from metro.cli.main import metro
from metro.kinematics import (
    PARAMETER_NAMES,
    CalibrationConfig,
    CalibrationError,
    GeometricErrors,
    StewartPlatform,
    Trajectory,
    calibrate,
    circle_trajectory,
    command_lengths,
    predict_reached_poses,
    sample_reachable_poses,
    sine_trajectory,
)

# private on purpose: the design matrix the subset selection ranks; calibrate() does not return it
from metro.kinematics._identification import _residuals_and_jacobian

# per-pose standard uncertainty of the tour's simulated photogrammetry (median of its
# pose covariances: x, y, z in mm; alpha, beta, gamma in deg)
SAMPLE = Path(__file__).resolve().parent.parent / "sample_data"
TOUR_SIGMA = np.array([0.044, 0.044, 0.023, 0.0068, 0.0068, 0.0117])


def sine_x(robot, amplitude_mm):
    return sine_trajectory("x", amplitude_mm, center=robot)


def measured(nominal, real, commanded, rng):
    reached = predict_reached_poses(nominal, real, commanded)
    return reached + rng.normal(size=reached.shape) * TOUR_SIGMA


def mean_position_error(real, nominal, model, commanded):
    """Mean |reached - predicted| in mm (noise-free: the real robot is known)."""
    reached = predict_reached_poses(nominal, real, commanded)
    return float(np.mean(np.linalg.norm((reached - predict_reached_poses(nominal, model, commanded))[:, :3],
                                        axis=1)))


@pytest.fixture(scope="module")
def repo_robots():
    """The sample robot and the same robot with Table 1's errors (module scope: the fits are shared)."""
    nominal = StewartPlatform.from_toml(SAMPLE / "robots" / "lab_hexapod.toml")
    return nominal, GeometricErrors.from_toml(SAMPLE / "errors" / "paper_table1.toml").apply(nominal)


@pytest.fixture
def real_robot(sample_robot, repo):
    errors = GeometricErrors.from_toml(repo / "sample_data" / "errors" / "paper_table1.toml")
    return errors.apply(sample_robot)


@pytest.fixture(scope="module")
def sine_x_fit(repo_robots):
    sample_robot, real_robot = repo_robots
    rng = np.random.default_rng(11)
    commanded = np.concatenate([sine_x(sample_robot, a).poses for a in (10.0, 30.0, 50.0)])
    cov = np.broadcast_to(np.diag(TOUR_SIGMA**2), (len(commanded), 6, 6))
    result = calibrate(sample_robot, measured(sample_robot, real_robot, commanded, rng),
                       command_lengths(sample_robot, commanded), cov)
    return commanded, result


def test_rank_deficient_runs_estimate_a_subset_and_fix_the_rest(sample_robot, sine_x_fit):
    _, result = sine_x_fit
    ident = result.identifiability
    assert result.converged
    assert ident.rank == 18                     # 3 per leg: u(x)^T (da_i - db_i) and dl_i
    assert 0 < ident.n_estimated <= ident.rank
    fixed = ~ident.estimated
    # fixed at nominal means exactly nominal, in the parameters and in the written robot
    assert np.all(result.parameters[fixed] == 0.0)
    joints = np.concatenate([(result.robot.platform_joints_mm - sample_robot.platform_joints_mm).ravel(),
                             (result.robot.base_joints_mm - sample_robot.base_joints_mm).ravel(),
                             result.robot.length_offset_mm - sample_robot.length_offset_mm])
    assert np.all(joints[fixed] == 0.0)
    assert np.all(np.isnan(result.conditional_uncertainty[fixed]))
    # the estimated prefix is the one of least expected workspace error, and estimating all 18
    # identifiable directions would be expected to do worse on the workspace
    risk = ident.workspace_risk_mm2
    assert risk.shape == (19,)
    assert ident.n_estimated == int(np.argmin(risk))
    assert risk[ident.n_estimated] < risk[18]
    # one line names every fixed parameter and says why
    line = ident.statement()
    assert "\n" not in line
    assert line.startswith(f"fixed {int(fixed.sum())} of 42 parameters at nominal: these runs cannot "
                           f"identify 24 of them (rank 18 of 42), and estimating the other")
    assert "rank 18 of 42" in line
    assert all(name in line for name in np.asarray(PARAMETER_NAMES)[fixed])
    assert not any(name in line for name in np.asarray(PARAMETER_NAMES)[ident.estimated])
    assert line in result.warnings()


def test_rank_deficient_runs_recover_the_identifiable_combination(sample_robot, real_robot, repo, sine_x_fit):
    """What the sine-x design excites is recovered; the calibrated model matches the real robot there."""
    commanded, result = sine_x_fit
    truth = GeometricErrors.from_toml(repo / "sample_data" / "errors" / "paper_table1.toml").as_vector()
    jac = _residuals_and_jacobian(sample_robot, commanded, command_lengths(sample_robot, commanded),
                                  np.zeros(42))[1].reshape(-1, 42)
    # leg-length effect on the calibration design: the errors cause ~1 mm RMS; what the estimate
    # leaves is below half the pose noise (the directions left at nominal change the legs by less
    # than the noise on these runs: that is why they could not be estimated)
    rms = lambda v: float(np.sqrt(np.mean((jac @ v) ** 2)))  # noqa: E731
    assert rms(truth) > 1.0
    assert rms(result.parameters - truth) < 0.5 * TOUR_SIGMA[0]
    # held-out runs of the same kind: the error the real robot makes is predicted
    for amplitude in (20.0, 40.0):
        held = sine_x(sample_robot, amplitude).poses
        before = mean_position_error(real_robot, sample_robot, sample_robot, held)
        after = mean_position_error(real_robot, sample_robot, result.robot, held)
        assert before > 1.0
        assert after < 0.01 * before, (amplitude, before, after)


def test_rank_deficient_calibration_does_not_make_other_poses_worse(sample_robot, real_robot, sine_x_fit):
    """Poses outside the excited subspace (other axes, rotations, anywhere in the workspace)."""
    _, result = sine_x_fit
    others = {"sine y 40 mm": sine_trajectory("y", 40.0, center=sample_robot).poses,
              "sine z 20 mm": sine_trajectory("z", 20.0, center=sample_robot).poses,
              "circle xy 30 mm": circle_trajectory("xy", 30.0, center=sample_robot).poses,
              "sine gamma 3 deg": sine_trajectory("gamma", 3.0, center=sample_robot).poses,
              "random": sample_reachable_poses(sample_robot, 200, np.random.default_rng(1))}
    for name, poses in others.items():
        before = mean_position_error(real_robot, sample_robot, sample_robot, poses)
        after = mean_position_error(real_robot, sample_robot, result.robot, poses)
        assert after < before, (name, before, after)


def test_well_excited_design_estimates_all_42(sample_robot, real_robot, rng):
    commanded = sample_reachable_poses(sample_robot, 400, rng, rotation_deg=6.0)
    sigma = np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001])
    reached = predict_reached_poses(sample_robot, real_robot, commanded)
    result = calibrate(sample_robot, reached + rng.normal(size=reached.shape) * sigma,
                       command_lengths(sample_robot, commanded),
                       np.broadcast_to(np.diag(sigma**2), (400, 6, 6)))
    assert result.identifiability.n_estimated == 42
    assert result.identifiability.statement() == ""
    truth = np.concatenate([(real_robot.platform_joints_mm - sample_robot.platform_joints_mm).ravel(),
                            (real_robot.base_joints_mm - sample_robot.base_joints_mm).ravel(),
                            real_robot.length_offset_mm - sample_robot.length_offset_mm])
    z = (result.parameters - truth) / result.standard_uncertainty
    assert np.max(np.abs(z)) < 3.0


def test_nothing_identifiable_is_an_error_with_the_reason(sample_robot, sine_x_fit, real_robot):
    commanded = sine_x(sample_robot, 10.0).poses
    rng = np.random.default_rng(2)
    with pytest.raises(CalibrationError, match=r"nothing can be identified usefully: with the noise of "
                                               r"these runs, estimating any parameter would make the "
                                               r"expected error over the workspace larger"):
        calibrate(sample_robot, measured(sample_robot, real_robot, commanded, rng),
                  command_lengths(sample_robot, commanded),
                  np.broadcast_to(np.diag(TOUR_SIGMA**2), (len(commanded), 6, 6)),
                  CalibrationConfig(typical_error_mm=1e-4))


# ---------------------------------------------------------------- CLI, as the tour runs it


@pytest.fixture
def sine_campaign(tmp_path, sample_robot, sample_robot_path, real_robot):
    from metro.metrology import Campaign, PoseErrorSeries, PoseSeries

    rng = np.random.default_rng(5)
    path = tmp_path / "campaign.h5"
    campaign = Campaign.create(path, {"campaign": "tour", "robot_toml": sample_robot_path.read_text()})
    for amplitude in (10, 20, 30, 40, 50):
        trajectory = sine_x(sample_robot, float(amplitude))
        commanded = trajectory.poses
        poses = measured(sample_robot, real_robot, commanded, rng)
        cov = np.broadcast_to(np.diag(TOUR_SIGMA**2), (len(commanded), 6, 6))
        time_s, frames = trajectory.time_s, np.arange(len(commanded))
        campaign.write_run(f"sine{amplitude}",
                           poses=PoseSeries(frame=frames, time_s=time_s, poses=poses, covariance=cov),
                           commands=Trajectory(time_s=time_s, poses=commanded),
                           errors=PoseErrorSeries(time_s=time_s, commanded=commanded, measured=poses,
                                                  error=poses - commanded,
                                                  valid=np.ones(len(commanded), dtype=bool)))
    return path


def test_cli_calibrates_sine_x_runs_and_names_what_it_fixed(sine_campaign, sample_robot, sample_robot_path,
                                                            real_robot, tmp_path):
    out, summary = tmp_path / "calibrated.toml", tmp_path / "calibration.json"
    result = CliRunner().invoke(metro, [
        "calibrate", str(sine_campaign), "--runs", "sine10,sine30,sine50", "--robot", str(sample_robot_path),
        "-o", str(out), "--json", str(summary), "--validate-runs", "sine20,sine40"])
    assert result.exit_code == 0, result.output
    fixed_lines = [line for line in result.output.splitlines() if line.startswith("fixed ")]
    assert len(fixed_lines) == 1
    assert "rank 18 of 42" in fixed_lines[0]
    doc = json.loads(summary.read_text())
    fixed = doc["identifiability"]["fixed_parameters"]
    assert fixed
    assert all(name in fixed_lines[0] for name in fixed)
    assert doc["identifiability"]["fixed_statement"] == fixed_lines[0]
    assert fixed_lines[0] in doc["warnings"]
    assert all(doc["parameters"][name]["value_mm"] == 0.0 and not doc["parameters"][name]["estimated"]
               for name in fixed)
    # a usable calibrated robot: held-out sine runs, measured, before and after
    validation = doc["validation"]
    assert validation["after"]["position_mae_mm"] < 0.1 * validation["before"]["position_mae_mm"]
    calibrated = StewartPlatform.from_toml(out)
    assert out.read_text().splitlines()[1] == f"# warning: {fixed_lines[0]}"
    held = sine_trajectory("y", 30.0, center=sample_robot).poses
    assert (mean_position_error(real_robot, sample_robot, calibrated, held)
            < mean_position_error(real_robot, sample_robot, sample_robot, held))


def test_cli_fails_only_when_nothing_can_be_identified(sine_campaign, sample_robot_path, tmp_path):
    out = tmp_path / "calibrated.toml"
    result = CliRunner().invoke(metro, [
        "calibrate", str(sine_campaign), "--runs", "sine10", "--robot", str(sample_robot_path),
        "-o", str(out), "--typical-error-mm", "1e-4"])
    assert result.exit_code != 0
    assert "Traceback" not in result.output
    message = [line for line in result.output.splitlines() if line.strip()]
    assert message[-1].startswith("Error: nothing can be identified usefully")
    assert not out.exists()
