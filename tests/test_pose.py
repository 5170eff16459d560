"""Pose derivation: frames, platform2base, flags, first-order vs Monte Carlo covariance."""

from __future__ import annotations

import numpy as np
import pytest

from metro.core import matrices_from_poses
from metro.kinematics import StewartPlatform, TargetLayout
from metro.metrology import (
    FLAG_BASE_DEGENERATE,
    FLAG_BASE_NO_X_TARGET,
    FLAG_PLATFORM_DEGENERATE,
    FLAG_PLATFORM_GATE,
    FLAG_PLATFORM_TOO_FEW,
    FLAG_PLATFORM_UNCHECKED,
    FLAG_REASONS,
    InstrumentModel,
    MetrologyError,
    TargetTable,
    derive_poses,
    poses_from_targets,
)

BASE2CAM = [150.0, -2400.0, 900.0, -70.0, 5.0, 10.0]


def synthetic_targets(robot: StewartPlatform, truth: np.ndarray, layout: TargetLayout):
    """Noise-free targets (F, n, 3) in a camera frame for the given platform2base poses."""
    base_k, platform_k = robot.target_frames()
    base2cam = matrices_from_poses(BASE2CAM)[0]
    platform2cam = base2cam @ np.linalg.inv(base_k) @ matrices_from_poses(truth) @ platform_k
    base = np.einsum("ij,nj->ni", base2cam[:3, :3], layout.base_positions_mm) + base2cam[:3, 3]
    platform = (np.einsum("fij,nj->fni", platform2cam[:, :3, :3], layout.platform_positions_mm)
                + platform2cam[:, None, :3, 3])
    return np.concatenate([np.broadcast_to(base, (truth.shape[0], *base.shape)), platform], axis=1)


def synthetic_run(robot, n_frames, sigma_mm, rng, export_sigma=True):
    """Random poses near home and their noisy targets (independent of the simulator)."""
    layout = TargetLayout.circle()
    truth = robot.home_pose + rng.uniform(-1, 1, (n_frames, 6)) * [30, 30, 20, 4, 4, 8]
    xyz = synthetic_targets(robot, truth, layout)
    noisy = xyz + rng.normal(size=xyz.shape) * sigma_mm
    sigma = np.full(xyz.shape[:2], sigma_mm) if export_sigma else None
    table = TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, layout.target_ids,
                                    noisy, sigma_mm=sigma)
    return table, truth, layout


def test_noise_free_poses_are_exact(sample_robot, rng):
    table, truth, layout = synthetic_run(sample_robot, 200, 0.0, rng)
    series = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot,
                          uncertainty="none")
    assert series.valid.all()
    np.testing.assert_allclose(series.poses, truth, atol=1e-8)
    assert series.covariance is None
    assert series.expanded_uncertainty is None


def test_without_robot_the_target_frames_are_used(sample_robot, rng):
    table, truth, layout = synthetic_run(sample_robot, 20, 0.0, rng)
    series = derive_poses(table, layout.base_ids, layout.platform_ids, uncertainty="none")
    base_k, platform_k = sample_robot.target_frames()
    expected = np.linalg.inv(base_k) @ matrices_from_poses(truth) @ platform_k
    np.testing.assert_allclose(series.poses[:, :3], expected[:, :3, 3], atol=1e-8)


def test_analytic_jacobian_matches_finite_differences(sample_robot, rng):
    """The first-order covariance equals J S J^T with J from central differences of the chain."""
    _, truth, layout = synthetic_run(sample_robot, 3, 0.0, rng)
    sigma = 0.01
    xyz = synthetic_targets(sample_robot, truth, layout)
    table = TargetTable.from_arrays(np.arange(3), np.arange(3) * 0.01, layout.target_ids, xyz,
                                    sigma_mm=np.full(xyz.shape[:2], sigma))
    series = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot)
    base_k, platform_k = sample_robot.target_frames()
    nb = len(layout.base_ids)
    step = 1e-4
    jac = np.zeros((3, 6, xyz.shape[1] * 3))
    for j in range(xyz.shape[1] * 3):
        plus, minus = xyz.copy(), xyz.copy()
        plus[:, j // 3, j % 3] += step
        minus[:, j // 3, j % 3] -= step
        diff = (poses_from_targets(plus[:, :nb], plus[:, nb:], base_k, platform_k)
                - poses_from_targets(minus[:, :nb], minus[:, nb:], base_k, platform_k))
        jac[:, :, j] = diff / (2 * step)
    numeric = sigma**2 * np.einsum("fai,fbi->fab", jac, jac)
    np.testing.assert_allclose(series.covariance, numeric, rtol=1e-4, atol=1e-12)


def test_linear_covariance_matches_scatter_and_monte_carlo(sample_robot, rng):
    table, truth, layout = synthetic_run(sample_robot, 400, 0.01, rng)
    lin = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot)
    error = lin.poses - truth
    predicted_sd = np.sqrt(np.mean(np.diagonal(lin.covariance, axis1=1, axis2=2), axis=0))
    rms = np.sqrt(np.mean(error**2, axis=0))
    assert np.all(rms < 1.25 * predicted_sd), (rms, predicted_sd)
    assert np.all(rms > 0.8 * predicted_sd), (rms, predicted_sd)
    coverage = (np.abs(error) <= lin.expanded_uncertainty).mean(axis=0)
    assert np.all((coverage >= 0.90) & (coverage <= 0.99)), coverage
    mc = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot, uncertainty="mc",
                      mc_samples=400, rng=7)
    variance_ratio = (np.diagonal(mc.covariance, axis1=1, axis2=2)
                      / np.diagonal(lin.covariance, axis1=1, axis2=2))
    assert np.abs(np.sqrt(np.median(variance_ratio, axis=0)) - 1).max() < 0.05
    assert mc.parameters["mc_samples"] == 400
    assert mc.parameters["seed"] == 7


def test_instrument_model_is_used_without_export_sigmas(sample_robot, rng):
    table, _, layout = synthetic_run(sample_robot, 5, 0.0, rng, export_sigma=False)
    standard = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot)
    bound = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot,
                         instrument=InstrumentModel(kind="bound"))
    np.testing.assert_allclose(bound.covariance, standard.covariance / 3.0, rtol=1e-10)
    assert standard.parameters["sigma_coordinates_from_instrument"] == 5 * 8 * 3
    assert bound.parameters["instrument"]["kind"] == "bound"
    # 5 um + 10 um/m at ~2.5 m: about 30 um per coordinate
    sigma = InstrumentModel().standard_uncertainty_mm(np.array([0.0, 0.0, 2500.0]))
    assert sigma == pytest.approx(0.030)


def test_flags_name_frames_and_targets(sample_robot, rng):
    table, truth, layout = synthetic_run(sample_robot, 60, 0.005, rng)
    data = table.data
    drop = ((data["frame"] == 10) & data["target_id"].isin(["P2", "P3"])) | (
        (data["frame"] == 20) & (data["target_id"] == "P4")) | (
        (data["frame"] == 30) & (data["target_id"] == "B1"))
    data = data.loc[~drop].reset_index(drop=True)
    outlier = (data["frame"] == 40) & (data["target_id"] == "P3")
    data.loc[outlier, "z_mm"] += 0.5  # 100 sigma
    series = derive_poses(TargetTable(data), layout.base_ids, layout.platform_ids, robot=sample_robot)
    assert series.flags[10] & FLAG_PLATFORM_TOO_FEW
    assert np.isnan(series.poses[10]).all()
    assert np.isnan(series.covariance[10]).all()
    assert series.flags[20] == FLAG_PLATFORM_UNCHECKED  # 3 targets: exact fit, pose kept
    assert series.valid[20]
    np.testing.assert_allclose(series.poses[20], truth[20], atol=0.05)
    assert series.flags[30] & FLAG_BASE_NO_X_TARGET
    assert np.isnan(series.poses[30]).all()
    assert series.flags[40] & FLAG_PLATFORM_GATE
    assert not series.valid[40]
    assert np.isfinite(series.poses[40]).all()
    text = "\n".join(series.warnings)
    # with 4 targets (2 redundant equations) an outlier spreads over the ring: without a
    # layout the suspect is the largest residual, which need not be the culprit
    assert "platform ring beyond the 3 sigma gate in 1 frames" in text
    assert "suspect target (largest circle residual)" in text
    assert "first: frame 40" in text
    assert FLAG_REASONS[FLAG_PLATFORM_TOO_FEW] in text
    assert series.valid.sum() >= 60 - 3 - 2  # the three broken frames (+ rare gate hits)
    # with the nominal layout the pairwise distances name the displaced target
    named = derive_poses(TargetTable(data), layout.base_ids, layout.platform_ids, robot=sample_robot,
                         uncertainty="none", layout=layout)
    assert "suspect target (distances vs the layout): P3 in 1" in "\n".join(named.warnings)


def test_collinear_coincident_and_partly_sigma_less_frames(sample_robot, rng):
    """Degenerate rings lose their pose; a missing sigma falls back to the instrument model."""
    table, truth, layout = synthetic_run(sample_robot, 80, 0.005, rng)
    data = table.data.copy()
    collinear = (data["frame"] == 50) & data["target_id"].str.startswith("P")
    data.loc[collinear, ["x_mm", "y_mm", "z_mm"]] = np.c_[np.arange(4) * 10.0, np.zeros(4), np.zeros(4)]
    coincident = (data["frame"] == 60) & data["target_id"].str.startswith("B")
    data.loc[coincident, ["x_mm", "y_mm", "z_mm"]] = 5.0
    data.loc[(data["frame"] == 70) & (data["target_id"] == "B2"), "sigma_x_mm"] = np.nan
    series = derive_poses(TargetTable(data), layout.base_ids, layout.platform_ids, robot=sample_robot)
    assert series.flags[50] & FLAG_PLATFORM_DEGENERATE
    assert series.flags[60] & FLAG_BASE_DEGENERATE
    for frame in (50, 60):
        assert not series.valid[frame]
        assert np.isnan(series.poses[frame]).all()
        assert np.isnan(series.covariance[frame]).all()
    assert series.parameters["sigma_coordinates_from_instrument"] == 1
    assert series.valid[70]
    np.testing.assert_allclose(series.poses[70], truth[70], atol=0.05)
    text = "\n".join(series.warnings)
    assert f"{FLAG_REASONS[FLAG_PLATFORM_DEGENERATE]} (first: frame 50)" in text
    assert f"{FLAG_REASONS[FLAG_BASE_DEGENERATE]} (first: frame 60)" in text


def test_rings_of_different_sizes(rng):
    """Four base and six platform targets, some frames with only three platform targets."""
    n_frames = 200
    angle = np.deg2rad(np.arange(6) * 60.0 + 7.0)
    platform_ring = np.c_[150 * np.cos(angle), 150 * np.sin(angle), np.zeros(6)]
    base_ring = np.c_[300 * np.cos(angle[:4] * 1.5), 300 * np.sin(angle[:4] * 1.5), np.zeros(4)]
    lift = np.c_[rng.normal(size=(n_frames, 2)) * 5, 400 + rng.normal(size=n_frames)]
    xyz = np.concatenate([np.broadcast_to(base_ring, (n_frames, 4, 3)),
                          platform_ring[None] + lift[:, None]], axis=1)
    noisy = xyz + rng.normal(size=xyz.shape) * 0.01
    noisy[5:15, 6:9] = np.nan
    ids = ["B1", "B2", "B3", "B4", "P1", "P2", "P3", "P4", "P5", "P6"]
    table = TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, ids, noisy,
                                    sigma_mm=np.full(xyz.shape[:2], 0.01))
    series = derive_poses(table, ids[:4], ids[4:])
    assert np.all(series.flags[5:15] & FLAG_PLATFORM_UNCHECKED)
    assert series.valid.sum() >= n_frames - 5  # the 3-target frames keep their pose (rare gate hits aside)
    # the platform frame origin is the ring centre: its z in the base frame is the lift
    np.testing.assert_allclose(series.poses[series.valid, 2], lift[series.valid, 2], atol=0.05)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"base_ids": ["B1", "B2"]}, "base targets: need at least 3 ids"),
    ({"platform_ids": ["P1", "P1", "P2"]}, "id 'P1' listed twice"),
    ({"platform_ids": ["B1", "P2", "P3"]}, "'B1' is listed for both"),
    ({"platform_ids": ["P1", "P2", "PX"]}, "target 'PX' does not occur in the table"),
    ({"uncertainty": "exact"}, "expected linear, mc or none"),
])
def test_bad_arguments_are_named(sample_robot, rng, kwargs, match):
    table, _, layout = synthetic_run(sample_robot, 3, 0.0, rng)
    args = {"base_ids": layout.base_ids, "platform_ids": layout.platform_ids, **kwargs}
    with pytest.raises(MetrologyError, match=match):
        derive_poses(table, args.pop("base_ids"), args.pop("platform_ids"), **args)
