"""42-parameter kinematic calibration: Jacobian, recovery, identifiability, uncertainty, I/O."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tomllib

from metro.kinematics import (
    PARAMETER_NAMES,
    CalibrationConfig,
    KinematicsError,
    StewartPlatform,
    calibrate,
    command_lengths,
    predict_reached_poses,
    sample_reachable_poses,
    suggest_poses,
    validate_calibration,
    with_parameters,
)

# private on purpose: the analytic Jacobian is checked against finite differences; the public calibrate()
# only uses it
from metro.kinematics._identification import _residuals_and_jacobian


@pytest.fixture
def table1(repo) -> np.ndarray:
    doc = tomllib.loads((repo / "sample_data" / "errors" / "paper_table1.toml").read_text())["errors"]
    return np.concatenate([np.ravel(doc["delta_a_mm"]), np.ravel(doc["delta_b_mm"]),
                           np.asarray(doc["delta_l_mm"], dtype=float)])


def measure(nominal, real, commanded, rng, sigma):
    """Poses the real robot reaches for nominal-IK commands, plus Gaussian noise."""
    reached = predict_reached_poses(nominal, real, commanded)
    return reached + rng.normal(size=reached.shape) * sigma


def paper_trajectory(robot, kind, amplitude_mm, frequency_hz=0.1, cycles=10, per_cycle=40):
    time_s = np.arange(cycles * per_cycle) / (frequency_hz * per_cycle)
    poses = np.tile(robot.home_pose, (time_s.size, 1))
    phase = 2 * np.pi * frequency_hz * time_s
    if kind == "sine":
        poses[:, 0] += amplitude_mm * np.sin(phase)
    else:
        poses[:, 0] += amplitude_mm * np.cos(phase)
        poses[:, 1] += amplitude_mm * np.sin(phase)
    return time_s, poses


SIGMA = np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001])  # mm, deg


def test_parameter_names_follow_the_vector_layout():
    assert len(PARAMETER_NAMES) == 42
    assert PARAMETER_NAMES[0] == "a1_x_mm"
    assert PARAMETER_NAMES[18] == "b1_x_mm"
    assert PARAMETER_NAMES[36] == "l1_mm"
    assert PARAMETER_NAMES[-1] == "l6_mm"


def test_identification_jacobian_matches_central_differences(sample_robot, rng):
    poses = sample_reachable_poses(sample_robot, 15, rng)
    lengths = command_lengths(sample_robot, poses)
    params = rng.normal(0, 1.0, 42)
    _, jac = _residuals_and_jacobian(sample_robot, poses, lengths, params)
    step = 1e-5
    for k in range(42):
        dp = np.zeros(42)
        dp[k] = step
        plus = _residuals_and_jacobian(sample_robot, poses, lengths, params + dp)[0]
        minus = _residuals_and_jacobian(sample_robot, poses, lengths, params - dp)[0]
        np.testing.assert_allclose(jac[..., k], (plus - minus) / (2 * step), atol=1e-8)


def test_noise_free_calibration_recovers_table1_exactly(sample_robot, table1, rng):
    real = with_parameters(sample_robot, table1)
    commanded = sample_reachable_poses(sample_robot, 120, rng, rotation_deg=6.0)
    measured = predict_reached_poses(sample_robot, real, commanded)
    result = calibrate(sample_robot, measured, command_lengths(sample_robot, commanded))
    assert result.converged
    assert result.identifiability.rank == 42
    np.testing.assert_allclose(result.parameters, table1, atol=1e-6)
    np.testing.assert_allclose(result.robot.length_offset_mm, table1[36:], atol=1e-6)
    assert result.rms_residual_after_mm < 1e-8 < result.rms_residual_before_mm


def test_weighted_calibration_within_three_sigma_and_cuts_trajectory_mae(sample_robot, table1, rng):
    """Acceptance (geometric scenario): parameters within 3 u, trajectory MAE cut >= 99 %."""
    from metro.models import compensate

    real = with_parameters(sample_robot, table1)
    commanded = sample_reachable_poses(sample_robot, 400, rng, rotation_deg=6.0)
    measured = measure(sample_robot, real, commanded, rng, SIGMA)
    covariance = np.broadcast_to(np.diag(SIGMA**2), (400, 6, 6))
    result = calibrate(sample_robot, measured, command_lengths(sample_robot, commanded), covariance)
    assert result.weighted
    assert result.converged
    assert result.identifiability.rank == 42
    assert np.all(result.identifiability.identifiable)
    z = (result.parameters - table1) / result.standard_uncertainty
    assert np.max(np.abs(z)) < 3.0, PARAMETER_NAMES[int(np.argmax(np.abs(z)))]
    assert 0.8 < result.chi2_reduced < 1.2
    for kind in ("sine", "circle"):
        for amplitude in (20.0, 40.0, 60.0):
            time_s, desired = paper_trajectory(sample_robot, kind, amplitude)
            before = predict_reached_poses(sample_robot, real, desired) - desired
            comp = compensate("calibrated", time_s, desired, robot=sample_robot,
                              calibrated=result.robot)
            after = predict_reached_poses(sample_robot, real, comp.commanded) - desired
            reduction = 1 - np.abs(after).mean(axis=0) / np.abs(before).mean(axis=0)
            assert np.all(reduction >= 0.99), (kind, amplitude, reduction)


def test_uncertainty_is_calibrated_by_monte_carlo(sample_robot, table1):
    """The reported u matches the scatter of estimates over repeated noisy experiments."""
    rng = np.random.default_rng(7)
    real = with_parameters(sample_robot, table1)
    commanded = sample_reachable_poses(sample_robot, 150, rng, rotation_deg=6.0)
    lengths = command_lengths(sample_robot, commanded)
    covariance = np.broadcast_to(np.diag(SIGMA**2), (150, 6, 6))
    estimates, sigma = [], None
    for _ in range(40):
        result = calibrate(sample_robot, measure(sample_robot, real, commanded, rng, SIGMA), lengths,
                           covariance)
        estimates.append(result.parameters)
        sigma = result.standard_uncertainty
    ratio = np.std(estimates, axis=0, ddof=1) / sigma
    assert 0.7 < np.median(ratio) < 1.3
    assert np.all((ratio > 0.5) & (ratio < 1.6))


def test_translation_only_data_leave_joint_combinations_unidentifiable(sample_robot, table1, rng):
    """Without rotations da_i and db_i enter only as da_i - db_i: 3 null directions per leg."""
    real = with_parameters(sample_robot, table1)
    commanded = sample_reachable_poses(sample_robot, 300, rng, rotation_deg=6.0)
    commanded[:, 3:] = 0.0
    measured = measure(sample_robot, real, commanded, rng, SIGMA)
    covariance = np.broadcast_to(np.diag(SIGMA**2), (300, 6, 6))
    result = calibrate(sample_robot, measured, command_lengths(sample_robot, commanded), covariance)
    ident = result.identifiability
    assert ident.rank == 24
    assert len(ident.null_combinations) == 18
    assert all(c.startswith("leg ") for c in ident.null_combinations)
    leg1 = [c for c in ident.null_combinations if c.startswith("leg 1:")]
    assert len(leg1) == 3
    assert all("a1_" in c and "b1_" in c for c in leg1)
    # the actuator offsets stay identifiable and within 3 u of the truth
    assert np.all(ident.identifiable[36:])
    assert not np.any(ident.identifiable[:36])
    assert np.all(np.isnan(result.standard_uncertainty[:36]))
    z = (result.parameters[36:] - table1[36:]) / result.standard_uncertainty[36:]
    assert np.max(np.abs(z)) < 3.0
    # gauge: the parameters fixed at nominal stay exactly there (in the calibrated robot too);
    # with R = I each leg's da_i - db_i is estimated through one of the pair, never both
    fixed = ~ident.estimated
    assert np.all(result.parameters[fixed] == 0.0)
    assert ident.n_estimated <= ident.rank
    assert not np.any(ident.estimated[:18] & ident.estimated[18:36])
    moved = np.concatenate([(result.robot.platform_joints_mm - sample_robot.platform_joints_mm).ravel(),
                            (result.robot.base_joints_mm - sample_robot.base_joints_mm).ravel()])
    assert np.all(moved[fixed[:36]] == 0.0)
    # and the identified combination da_i - db_i is right
    np.testing.assert_allclose(result.delta_a_mm - result.delta_b_mm,
                               (table1[:18] - table1[18:36]).reshape(6, 3), atol=0.5)


def test_pose_suggestion_restores_rank(sample_robot, rng):
    poses = sample_reachable_poses(sample_robot, 60, rng)
    poses[:, 3:] = 0.0
    candidates = sample_reachable_poses(sample_robot, 300, rng, rotation_deg=6.0)
    for criterion in ("d-optimal", "min-singular"):
        suggestion = suggest_poses(sample_robot, poses, candidates, 8, criterion=criterion,
                                   pose_sigma=SIGMA)
        assert suggestion.poses.shape == (8, 6)
        assert sample_robot.within_stroke(command_lengths(sample_robot, suggestion.poses)).all()
        assert suggestion.min_singular_before < 1e-6 * suggestion.min_singular_after
        assert np.isfinite(suggestion.condition_after)
    # with a full-rank design the greedy choice still raises the smallest singular value
    rich = sample_reachable_poses(sample_robot, 40, rng, rotation_deg=6.0)
    better = suggest_poses(sample_robot, rich, candidates, 10, criterion="min-singular")
    assert better.min_singular_after > better.min_singular_before
    assert better.condition_after < better.condition_before


def test_validation_and_files_round_trip(sample_robot, table1, rng, tmp_path):
    real = with_parameters(sample_robot, table1)
    commanded = sample_reachable_poses(sample_robot, 200, rng, rotation_deg=6.0)
    measured = measure(sample_robot, real, commanded, rng, SIGMA)
    result = calibrate(sample_robot, measured, command_lengths(sample_robot, commanded),
                       config=CalibrationConfig(max_iterations=20))
    assert not result.weighted
    assert np.all(np.isfinite(result.standard_uncertainty))
    held_out = sample_reachable_poses(sample_robot, 50, rng, rotation_deg=3.0)
    check = validate_calibration(sample_robot, result.robot, held_out,
                                 measure(sample_robot, real, held_out, rng, SIGMA))
    assert check.after.position_mae_mm < 0.05 * check.before.position_mae_mm
    result.write(tmp_path / "cal.toml", tmp_path / "cal.json")
    loaded = StewartPlatform.from_toml(tmp_path / "cal.toml")
    np.testing.assert_allclose(loaded.base_joints_mm, result.robot.base_joints_mm, atol=1e-12)
    np.testing.assert_allclose(loaded.length_offset_mm, result.robot.length_offset_mm, atol=1e-12)
    summary = json.loads((tmp_path / "cal.json").read_text())
    assert summary["identifiability"]["rank"] == 42
    assert set(summary["parameters"]) == set(PARAMETER_NAMES)
    assert summary["parameters"]["l2_mm"]["standard_uncertainty_mm"] > 0


@pytest.mark.parametrize(("change", "match"), [
    ("lengths_shape", "commanded lengths: expected shape"),
    ("nan_length", "commanded lengths: row 3"),
    ("nan_pose", "measured poses: row 2"),
    ("cov_shape", "pose covariance: expected shape"),
    ("few", "at least 7 poses"),
])
def test_bad_inputs_are_named(sample_robot, rng, change, match):
    poses = sample_reachable_poses(sample_robot, 20, rng)
    lengths = command_lengths(sample_robot, poses)
    cov = np.broadcast_to(np.eye(6) * 1e-4, (20, 6, 6)).copy()
    if change == "lengths_shape":
        lengths = lengths[:, :5]
    elif change == "nan_length":
        lengths[3, 1] = np.nan
    elif change == "nan_pose":
        poses[2, 4] = np.nan
    elif change == "cov_shape":
        cov = cov[:10]
    elif change == "few":
        poses, lengths, cov = poses[:5], lengths[:5], cov[:5]
    with pytest.raises(KinematicsError, match=match):
        calibrate(sample_robot, poses, lengths, cov)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("rcond", 1e-12, "rcond: expected 1e-7 <= rcond < 1"),
    ("leg_sigma_mm", -1.0, "leg_sigma_mm: expected a finite value >= 0"),
    ("max_iterations", 0, "max_iterations must be >= 1"),
])
def test_config_is_validated(field, value, match):
    with pytest.raises(KinematicsError, match=match):
        CalibrationConfig(**{field: value})
