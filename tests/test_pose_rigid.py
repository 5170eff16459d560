"""Rigid-body frames: Kabsch fits of the layout, against the simulator's truth and the circle method."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from metro import kinematics, metrology
from metro.cli.main import metro
from metro.kinematics import TargetLayout
from metro.metrology import (
    FLAG_BASE_DEGENERATE,
    FLAG_PLATFORM_GATE,
    FLAG_PLATFORM_TOO_FEW,
    MetrologyError,
    TargetTable,
    derive_poses,
)

REPO = Path(__file__).resolve().parent.parent

# 4 targets in a rectangle + 1 off the plane, per group: no circle through them
RECTANGLE = TargetLayout(
    base_ids=("B1", "B2", "B3", "B4", "B5"),
    base_positions_mm=[[400.0, 300, 0], [-400, 300, 0], [-400, -300, 0], [400, -300, 0], [0, 0, 120]],
    platform_ids=("P1", "P2", "P3", "P4", "P5"),
    platform_positions_mm=[[180.0, 120, 0], [-180, 120, 0], [-180, -120, 0], [180, -120, 0], [0, 40, 90]])


def simulated(robot, layout, seed=4, cycles=5, occlusions=None):
    trajectory = kinematics.circle_trajectory("xy", 20.0, 1.0, cycles=cycles, samples_per_cycle=100,
                                              center=robot)
    result = kinematics.simulate(robot, trajectory, layout=layout, seed=seed, occlusions=occlusions)
    return result, metrology.table_from_simulation(result)


def rms_and_predicted(series, truth):
    valid = series.valid
    error = series.poses[valid] - truth[valid]
    rms = np.sqrt(np.mean(error**2, axis=0))
    predicted = np.sqrt(np.mean(np.diagonal(series.covariance[valid], axis1=1, axis2=2), axis=0))
    coverage = (np.abs(error) <= series.expanded_uncertainty[valid]).mean(axis=0)
    return rms, predicted, coverage


def test_non_circular_layout_matches_truth_within_the_theoretical_rms(sample_robot):
    """Rectangle + off-plane targets: the default is rigid; errors vs truth have the predicted RMS."""
    result, table = simulated(sample_robot, RECTANGLE)
    series = derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                          layout=RECTANGLE)
    assert series.parameters["frame_method"] == "rigid"
    assert series.valid.mean() > 0.9
    rms, predicted, coverage = rms_and_predicted(series, result.actual)
    assert np.all(rms < 1.25 * predicted), (rms, predicted)
    assert np.all(rms > 0.8 * predicted), (rms, predicted)
    assert np.all((coverage >= 0.90) & (coverage <= 0.99)), coverage


def test_circle_method_cannot_frame_the_rectangle_layout(sample_robot):
    """The circle fit of a non-concyclic layout is gated: most frames are flagged."""
    _, table = simulated(sample_robot, RECTANGLE, cycles=1)
    circle = derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                          layout=RECTANGLE, frame_method="circle", uncertainty="none")
    assert circle.parameters["frame_method"] == "circle"
    assert circle.valid.mean() < 0.1


def test_rigid_monte_carlo_agrees_with_first_order(sample_robot):
    result, table = simulated(sample_robot, RECTANGLE, cycles=1)
    lin = derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                       layout=RECTANGLE)
    mc = derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                      layout=RECTANGLE, uncertainty="mc", mc_samples=400, rng=7)
    assert mc.parameters["frame_method"] == "rigid"
    ratio = np.sqrt(np.diagonal(mc.covariance, axis1=1, axis2=2)
                    / np.diagonal(lin.covariance, axis1=1, axis2=2))
    assert np.abs(np.median(ratio, axis=0) - 1).max() < 0.05, np.median(ratio, axis=0)
    np.testing.assert_array_equal(mc.poses, lin.poses)


@pytest.mark.parametrize("missing", [(), ((1, 5), (2, 2)), ((0, 0), (0, 6), (1, 9))])
def test_rigid_jacobian_matches_central_differences(sample_robot, missing):
    """First-order covariance = J S J^T, J by central differences of the rigid chain (noisy targets).

    ``missing``: (frame, target) pairs left out (the fit uses the other targets).
    """
    result, _ = simulated(sample_robot, RECTANGLE, cycles=1)
    xyz = result.targets_cam_mm[:3].copy()  # noisy: the Jacobian holds for non-zero residuals too
    for frame, target in missing:
        xyz[frame, target] = np.nan
    ids = RECTANGLE.target_ids
    sigma = 0.01

    def poses(points):
        table = TargetTable.from_arrays(np.arange(3), np.arange(3) * 0.01, ids, points)
        return derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                            layout=RECTANGLE, uncertainty="none", frame_method="rigid").poses

    table = TargetTable.from_arrays(np.arange(3), np.arange(3) * 0.01, ids, xyz,
                                    sigma_mm=np.full(xyz.shape[:2], sigma))
    series = derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                          layout=RECTANGLE, frame_method="rigid")
    step = 1e-4
    jac = np.zeros((3, 6, xyz.shape[1] * 3))
    for j in range(xyz.shape[1] * 3):
        plus, minus = xyz.copy(), xyz.copy()
        plus[:, j // 3, j % 3] += step
        minus[:, j // 3, j % 3] -= step
        jac[:, :, j] = (poses(plus) - poses(minus)) / (2 * step)
    numeric = sigma**2 * np.einsum("fai,fbi->fab", jac, jac)
    np.testing.assert_allclose(series.covariance, numeric, rtol=1e-4, atol=1e-12)


def test_on_a_circular_layout_rigid_and_circle_agree_within_noise(sample_robot):
    layout = TargetLayout.circle()
    result, table = simulated(sample_robot, layout, cycles=3)
    default = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot, layout=layout)
    assert default.parameters["frame_method"] == "circle"
    rigid = derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot, layout=layout,
                         frame_method="rigid")
    both = default.valid & rigid.valid
    assert both.mean() > 0.9
    variance = [np.mean(np.diagonal(s.covariance[both], axis1=1, axis2=2), axis=0) for s in (default, rigid)]
    difference = np.sqrt(np.mean((rigid.poses[both] - default.poses[both]) ** 2, axis=0))
    # two estimates of one truth from the same targets differ by less than their combined noise
    assert np.all(difference < np.sqrt(variance[0] + variance[1])), (difference, variance)
    # the rigid fit uses every target for the spin, the circle frame only the first one's direction
    assert variance[1][5] < variance[0][5]
    for series in (default, rigid):
        rms, predicted, _ = rms_and_predicted(series, result.actual)
        assert np.all((rms > 0.8 * predicted) & (rms < 1.25 * predicted)), (rms, predicted)


def test_missing_too_few_and_collinear_targets_are_flagged(sample_robot):
    """Any 3 targets frame the group (no x target needed); 2 do not; collinear ones are degenerate."""
    result, table = simulated(sample_robot, RECTANGLE, cycles=1,
                              occlusions={"P1": np.arange(10, 20), "P2": np.arange(10, 20),
                                          "P3": np.arange(30, 35), "P4": np.arange(30, 35),
                                          "P5": np.arange(30, 35)})
    series = derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                          layout=RECTANGLE)
    three = np.arange(10, 20)
    assert not np.any(series.flags[three] & np.uint32(FLAG_PLATFORM_TOO_FEW))
    assert np.all(np.isfinite(series.poses[three]))
    assert np.all(np.abs(series.poses[three] - result.actual[three])
                  < 5 * series.standard_uncertainty[three])
    assert np.all(series.flags[30:35] & np.uint32(FLAG_PLATFORM_TOO_FEW))
    assert np.isnan(series.poses[30:35]).all()
    assert any("fewer than 3 platform targets" in line for line in series.warnings)
    line = TargetLayout(base_ids=("B1", "B2", "B3"),
                        base_positions_mm=[[0.0, 0, 0], [100, 0, 0], [200, 0, 0]],
                        platform_ids=RECTANGLE.platform_ids,
                        platform_positions_mm=RECTANGLE.platform_positions_mm)
    collinear = derive_poses(table, line.base_ids, line.platform_ids, layout=line, frame_method="rigid",
                             uncertainty="none")
    assert np.all(collinear.flags & np.uint32(FLAG_BASE_DEGENERATE))
    assert np.isnan(collinear.poses).all()


def test_an_outlier_beyond_the_gate_is_flagged_and_named(sample_robot):
    result, table = simulated(sample_robot, RECTANGLE, cycles=1)
    data = table.data.copy()
    hit = (data["frame"] == 20) & (data["target_id"] == "P3")
    data.loc[hit, "z_mm"] += 1.0
    moved = TargetTable(data=data, source=table.source, format=table.format)
    series = derive_poses(moved, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                          layout=RECTANGLE)
    assert series.flags[20] & np.uint32(FLAG_PLATFORM_GATE)
    assert not series.valid[20]
    assert any("fitted layout position" in line and "P3 in 1" in line for line in series.warnings)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"frame_method": "rigid", "layout": None}, "frame_method rigid: needs the target layout"),
    ({"frame_method": "ellipse"}, "frame_method: expected circle or rigid, got 'ellipse'"),
    ({"frame_method": "rigid", "layout": TargetLayout.circle()}, "target 'B5' has no nominal position"),
])
def test_bad_frame_method_arguments_are_named(sample_robot, kwargs, match):
    _, table = simulated(sample_robot, RECTANGLE, cycles=1)
    arguments = {"layout": RECTANGLE, **kwargs}
    with pytest.raises(MetrologyError, match=match):
        derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, uncertainty="none", **arguments)


def test_metro_pose_frame_method_is_recorded(sample_robot, tmp_path):
    result, _ = simulated(sample_robot, RECTANGLE, cycles=1)
    paths = metrology.write_simulated_run(result, tmp_path / "sim", formats=["points"])
    robot_path = tmp_path / "robot.toml"
    robot_path.write_text(sample_robot.to_toml(), encoding="utf-8")
    campaign = tmp_path / "c.h5"
    runner = CliRunner()
    ingest = runner.invoke(metro, ["ingest", str(paths["points"]), "-o", str(campaign), "--run", "r",
                                   "--layout", str(paths["layout"]), "--robot", str(robot_path),
                                   "--truth", str(paths["truth"])], catch_exceptions=False)
    assert ingest.exit_code == 0, ingest.output
    for method in ("rigid", "circle", None):
        args = ["pose", str(campaign), "--run", "r", "--replace"]
        posed = runner.invoke(metro, args + (["--frame-method", method] if method else []),
                              catch_exceptions=False)
        if method == "circle":  # the rectangle layout is no circle: no valid frame, and pose says so
            assert posed.exit_code == 1, posed.output
            assert "0 valid" in posed.output
        else:
            assert posed.exit_code == 0, posed.output
        data = metrology.Campaign(campaign).read_run("r")
        recorded = data.attrs["pose_provenance"]["parameters"]["frame_method"]
        assert recorded == (method or "rigid")
        assert data.poses.parameters["frame_method"] == recorded
    bad = runner.invoke(metro, ["pose", str(campaign), "--run", "r", "--frame-method", "ellipse"])
    assert bad.exit_code != 0
    assert "ellipse" in bad.output



@pytest.mark.parametrize("n_targets", [3, 4, 5])
def test_gate_ratio_is_calibrated_like_a_normal_deviation(n_targets):
    """Clean Gaussian noise: each target's normal-equivalent ratio exceeds 2 in 4.55 % of frames."""
    # private on purpose: the layout fit's gate ratios, which derive_poses turns into flags only
    from metro.metrology._rigid import fit_rigid, gate_ratios

    rng = np.random.default_rng(n_targets)
    nominal = RECTANGLE.platform_positions_mm[[0, 1, 2, 4, 3][:n_targets]]
    n_frames, sigma = 50_000, 0.01
    points = (nominal[None] + rng.normal(size=(n_frames, n_targets, 3)) * sigma).transpose(2, 1, 0)
    fit = fit_rigid(np.ascontiguousarray(points), np.ones((n_targets, n_frames), bool), nominal)
    ratio = gate_ratios(fit, np.full((n_targets, n_frames), sigma))
    np.testing.assert_allclose((ratio > 2).mean(axis=1), 0.0455, atol=0.004)
    np.testing.assert_allclose((ratio > 3).mean(), 0.0027, atol=0.0006)


def test_gate_flags_clean_frames_at_the_k_sigma_rate(sample_robot):
    """Through derive_poses: clean frames are flagged at about the union of the per-target rates."""
    from metro.core import matrices_from_poses

    rng = np.random.default_rng(3)
    n_frames, sigma = 4000, 0.01
    truth = sample_robot.home_pose + rng.uniform(-1, 1, (n_frames, 6)) * [20, 20, 10, 3, 3, 5]
    base_k, platform_k = sample_robot.target_frames()
    chain = np.linalg.inv(base_k) @ matrices_from_poses(truth) @ platform_k  # platform target -> base target
    base = np.broadcast_to(RECTANGLE.base_positions_mm, (n_frames, 5, 3))
    platform = (np.einsum("fij,nj->fni", chain[:, :3, :3], RECTANGLE.platform_positions_mm)
                + chain[:, None, :3, 3])
    xyz = np.concatenate([base, platform], axis=1) + rng.normal(size=(n_frames, 10, 3)) * sigma
    table = TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, RECTANGLE.target_ids,
                                    xyz, sigma_mm=np.full((n_frames, 10), sigma))
    series = derive_poses(table, RECTANGLE.base_ids, RECTANGLE.platform_ids, robot=sample_robot,
                          layout=RECTANGLE, gate_k=2.0, uncertainty="none")
    rate = np.mean(series.flags & np.uint32(FLAG_PLATFORM_GATE) != 0)
    union = 5 * 0.0455  # correlated residuals: at most the sum of the per-target rates
    assert 0.6 * union < rate < union, rate
    np.testing.assert_allclose(series.poses, truth, atol=0.1)
