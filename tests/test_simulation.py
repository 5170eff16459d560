"""Simulator physics: servo lag, backlash, deflection, random error, targets, Table 1 truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from metro import kinematics as k


@pytest.fixture
def table1(repo):
    return k.GeometricErrors.from_toml(repo / "sample_data" / "errors" / "paper_table1.toml")


def fit_sine(time_s, signal, omega):
    design = np.column_stack([np.sin(omega * time_s), np.cos(omega * time_s), np.ones_like(time_s)])
    (a, b, c), *_ = np.linalg.lstsq(design, signal, rcond=None)
    return np.hypot(a, b), np.degrees(np.arctan2(b, a)), c


@pytest.mark.parametrize("gain_per_s", [5.0, 30.0])
def test_servo_lag_following_error(gain_per_s):
    amplitude, omega = 20.0, 2 * np.pi * 0.1
    traj = k.sine_trajectory("x", amplitude)  # 0.1 Hz, 40 samples per cycle, 10 cycles
    command = 650.0 + traj.poses[:, 0]
    response = k.first_order_lag(traj.time_s, command, gain_per_s)
    steady = traj.time_s > 10.0  # after the first cycle: start transient gone
    following, phase_deg, _ = fit_sine(traj.time_s[steady], (command - response)[steady], omega)
    assert following == pytest.approx(amplitude * omega / gain_per_s, rel=0.02)
    # the error leads the motion by 90 deg - atan(omega / K_v): about 90 deg
    assert phase_deg == pytest.approx(90.0 - np.degrees(np.arctan(omega / gain_per_s)), abs=0.5)
    assert phase_deg > 80.0


def test_servo_lag_matches_the_analytic_response_on_irregular_sampling(rng):
    omega, gain = 2 * np.pi * 0.1, 8.0
    time_s = np.arange(0, 60, 0.1) + rng.uniform(-0.03, 0.03, 600)
    response = k.first_order_lag(time_s, np.sin(omega * time_s), gain)
    magnitude = 1 / np.hypot(1, omega / gain)
    lag = np.arctan(omega / gain)
    expected = magnitude * np.sin(omega * time_s - lag)
    steady = time_s > 5.0
    np.testing.assert_allclose(response[steady], expected[steady], atol=1e-5)


def test_dead_time_delays_the_response():
    time_s = np.arange(0, 30, 0.05)
    command = np.sin(2 * np.pi * 0.1 * time_s)
    plain = k.first_order_lag(time_s, command, 50.0)
    delayed = k.first_order_lag(time_s, command, 50.0, dead_time_s=0.5)
    shift = 10  # 0.5 s at 0.05 s per sample
    np.testing.assert_allclose(delayed[shift + 200:], plain[200:-shift], atol=1e-9)


def test_play_operator_matches_a_sequential_reference(rng):
    signal = np.cumsum(rng.normal(0, 0.01, (500, 3)), axis=0)
    width = np.array([0.0, 0.02, 0.1])
    fast = k.play_operator(signal, width)
    expected = np.empty_like(signal)
    expected[0] = signal[0]
    for n in range(1, len(signal)):
        expected[n] = np.clip(expected[n - 1], signal[n] - width / 2, signal[n] + width / 2)
    np.testing.assert_allclose(fast, expected, atol=1e-15)
    np.testing.assert_array_equal(fast[:, 0], signal[:, 0])


def perturbed_robot_by_hand(robot, errors):
    base = robot.base_joints_mm + errors.delta_b_mm
    platform = robot.platform_joints_mm + errors.delta_a_mm
    return base, platform


def test_table1_truth_equals_an_independent_fk(sample_robot, table1):
    traj = k.sine_trajectory("x", 40.0, cycles=1, center=sample_robot)
    result = k.simulate(sample_robot, traj, errors=table1, effects=k.NonGeometricEffects.none(), seed=3)
    base, platform = perturbed_robot_by_hand(sample_robot, table1)
    for n in range(0, len(traj), 7):
        pose = traj.poses[n]
        rot = Rotation.from_euler("xyz", pose[3:], degrees=True).as_matrix()
        commanded_lengths = np.linalg.norm(
            pose[:3] + sample_robot.platform_joints_mm @ rot.T - sample_robot.base_joints_mm, axis=1)
        lengths = commanded_lengths + table1.delta_l_mm

        def residual(q, lengths=lengths):
            r = Rotation.from_euler("xyz", q[3:], degrees=True).as_matrix()
            return np.linalg.norm(q[:3] + platform @ r.T - base, axis=1) - lengths

        fit = least_squares(residual, pose, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        np.testing.assert_allclose(result.actual[n], fit.x, atol=1e-8)
        np.testing.assert_allclose(result.leg_commands_mm[n], commanded_lengths, atol=1e-9)
    assert np.abs(result.pose_error()[:, :3]).max() > 0.3  # Table 1 errors are not negligible


def test_gravity_deflection_sags_by_the_vertical_stiffness(sample_robot):
    traj = k.Trajectory(time_s=[0.0, 1.0], poses=np.tile(sample_robot.home_pose, (2, 1)))
    stiffness = 2e4
    effects = k.NonGeometricEffects(leg_stiffness_n_per_mm=stiffness, payload_kg=80.0,
                                    measurement_noise=False)
    result = k.simulate(sample_robot, traj, effects=effects)
    legs = sample_robot.leg_vectors(sample_robot.home_pose)[0]
    unit_z = legs[:, 2] / np.linalg.norm(legs, axis=1)
    expected_dz = -80.0 * 9.81 / (stiffness * np.sum(unit_z**2))
    assert result.pose_error()[0, 2] == pytest.approx(expected_dz, rel=0.02)
    assert np.abs(result.pose_error()[0, [0, 1, 3, 4, 5]]).max() < 1e-3 * abs(expected_dz) + 1e-9


def test_random_error_is_bounded_and_uniform(sample_robot):
    traj = k.sine_trajectory("y", 10.0, cycles=50, center=sample_robot)
    effects = k.NonGeometricEffects(random_error_mm=0.04, measurement_noise=False)
    clean = k.simulate(sample_robot, traj, effects=k.NonGeometricEffects.none())
    noisy = k.simulate(sample_robot, traj, effects=effects, seed=11)
    added = noisy.actual - clean.actual
    assert np.abs(added[:, :3]).max() <= 0.04
    assert added[:, :3].std() == pytest.approx(0.04 / np.sqrt(3), rel=0.05)
    np.testing.assert_array_equal(added[:, 3:], 0.0)


def test_leg_gain_and_backlash_act_on_the_legs(sample_robot):
    traj = k.sine_trajectory("z", 30.0, cycles=2, center=sample_robot)
    effects = k.NonGeometricEffects(leg_gain_error=1e-3, backlash_mm=0.05, measurement_noise=False)
    result = k.simulate(sample_robot, traj, effects=effects)
    home = sample_robot.inverse(sample_robot.home_pose)[0]
    scaled = home + 1.001 * (result.leg_commands_mm - home)
    np.testing.assert_allclose(result.leg_actual_mm, k.play_operator(scaled, 0.05), atol=1e-12)
    assert 0 < np.abs(result.leg_actual_mm - result.leg_commands_mm).max() < 0.1


def test_targets_noise_and_occlusion(sample_robot):
    traj = k.circle_trajectory("xy", 30.0, cycles=5, center=sample_robot)
    result = k.simulate(sample_robot, traj, seed=5, occlusions={"P2": [3, 4], "B1": [0]})
    assert result.target_ids == ("B1", "B2", "B3", "B4", "P1", "P2", "P3", "P4")
    assert result.targets_cam_mm.shape == (200, 8, 3)
    # sigma = 5 um + 10 um/m times the distance to the camera (about 2.5 m)
    distance_m = np.linalg.norm(result.targets_true_cam_mm, axis=-1) / 1000
    np.testing.assert_allclose(result.target_sigma_mm, 0.005 + 0.010 * distance_m)
    assert distance_m.min() > 2.0
    assert distance_m.max() < 3.5
    z = (result.targets_cam_mm - result.targets_true_cam_mm) / result.target_sigma_mm[..., None]
    assert np.nanstd(z) == pytest.approx(1.0, rel=0.05)
    assert not result.visible[3, 5]
    assert not result.visible[0, 0]
    assert result.visible.sum() == 200 * 8 - 3
    assert np.isnan(result.targets_cam_mm[4, 5]).all()
    assert np.isfinite(result.targets_true_cam_mm).all()
    # geometry: platform targets keep their layout distances; base targets do not move
    platform = result.targets_true_cam_mm[:, 4:]
    layout = result.layout.platform_positions_mm
    np.testing.assert_allclose(np.linalg.norm(platform[:, 0] - platform[:, 2], axis=1),
                               np.linalg.norm(layout[0] - layout[2]), atol=1e-9)
    np.testing.assert_allclose(result.targets_true_cam_mm[:, :4],
                               result.targets_true_cam_mm[:1, :4].repeat(200, 0))
    # base2cam maps the base target frame (25 mm above the joints) into the camera
    base_cam = result.layout.base_positions_mm @ result.base2cam[:3, :3].T + result.base2cam[:3, 3]
    np.testing.assert_allclose(base_cam, result.targets_true_cam_mm[0, :4], atol=1e-9)


def test_seed_reproducibility_and_parameters(sample_robot, table1):
    import json

    traj = k.sine_trajectory("x", 20.0, cycles=1, center=sample_robot)
    one = k.simulate(sample_robot, traj, errors=table1, effects=k.NonGeometricEffects.typical(), seed=7)
    two = k.simulate(sample_robot, traj, errors=table1, effects=k.NonGeometricEffects.typical(), seed=7)
    other = k.simulate(sample_robot, traj, errors=table1, effects=k.NonGeometricEffects.typical(), seed=8)
    np.testing.assert_array_equal(one.targets_cam_mm, two.targets_cam_mm)
    assert not np.array_equal(one.targets_cam_mm, other.targets_cam_mm)
    parameters = json.loads(json.dumps(one.parameters))
    assert parameters["seed"] == 7
    assert parameters["effects"]["servo_gain_per_s"] == [30.0] * 6
    assert len(parameters["errors"]["vector_mm"]) == 42


def test_trajectory_generators(sample_robot):
    sine = k.sine_trajectory("beta", 3.0, frequency_hz=0.2, cycles=2, samples_per_cycle=20,
                             center=sample_robot)
    assert len(sine) == 40
    assert sine.time_s[-1] == pytest.approx(39 / 4)
    assert sine.poses[:, 4].max() == pytest.approx(3.0)
    others = [0, 1, 2, 3, 5]
    np.testing.assert_array_equal(sine.poses[:, others], np.tile(sample_robot.home_pose[others], (40, 1)))
    circle = k.circle_trajectory("yz", 10.0, center=sample_robot)
    radius = np.hypot(circle.poses[:, 1], circle.poses[:, 2] - sample_robot.home_pose[2])
    np.testing.assert_allclose(radius, 10.0)
    with pytest.raises(k.TrajectoryError, match="axis: expected one of"):
        k.sine_trajectory("w", 1.0)
    with pytest.raises(k.TrajectoryError, match="plane"):
        k.circle_trajectory("ab", 1.0)


def test_unreachable_trajectory_is_refused(sample_robot, tmp_path):
    traj = k.sine_trajectory("z", 300.0, center=sample_robot)
    with pytest.raises(k.TrajectoryError, match=r"trajectory: row \d+: .*beyond the stroke"):
        k.simulate(sample_robot, traj)
    path = tmp_path / "t.csv"
    traj.to_csv(path)
    first_bad = int(np.flatnonzero(~sample_robot.within_stroke(sample_robot.inverse(traj.poses)))[0])
    with pytest.raises(k.TrajectoryError, match=rf"t.csv: line {first_bad + 2}: "):
        k.load_trajectory(path, sample_robot)


def test_near_singular_commands_warn(sample_robot):
    unlimited = k.StewartPlatform(base_joints_mm=sample_robot.base_joints_mm,
                                  platform_joints_mm=sample_robot.platform_joints_mm,
                                  home_pose=sample_robot.home_pose)
    poses = np.tile(sample_robot.home_pose, (4, 1))
    poses[:, 5] = [0.0, 30.0, 60.0, 89.99]  # gamma = 90 deg is singular for this geometry
    traj = k.Trajectory(time_s=np.arange(4.0), poses=poses)
    with pytest.warns(k.SingularityWarning, match="row 3"):
        k.simulate(unlimited, traj, effects=k.NonGeometricEffects.none())


@pytest.mark.parametrize("steps", [1, 16, 17, 700])
def test_blocked_linear_recurrence_matches_the_sequential_one(rng, steps):
    # private on purpose: the servo model's recurrence against a closed form; simulate() reaches it only
    # mixed with the other effects
    from metro.kinematics._effects import _linear_recurrence

    forcing = rng.normal(size=(steps, 3))
    decay = np.array([0.0, 0.6, 0.9995])
    expected = np.zeros((steps + 1, 3))
    for step in range(steps):
        expected[step + 1] = decay * expected[step] + forcing[step]
    np.testing.assert_allclose(_linear_recurrence(forcing, decay), expected, atol=1e-12)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"servo_gain_per_s": 0.0}, "effects.servo_gain_per_s"),
    ({"servo_gain_per_s": [30.0, 30.0]}, "effects.servo_gain_per_s: expected a number or 6 numbers"),
    ({"backlash_mm": -0.1}, "effects.backlash_mm: must be >= 0"),
    ({"dead_time_s": -1.0}, "effects.dead_time_s"),
    ({"random_error_mm": float("nan")}, "effects.random_error_mm"),
    ({"servo_substeps": 0}, "effects.servo_substeps"),
    ({"leg_stiffness_n_per_mm": -5.0}, "effects.leg_stiffness_n_per_mm"),
    ({"gravity_m_per_s2": float("inf")}, "effects.gravity_m_per_s2"),
    ({"payload_center_mm": (0.0, 0.0)}, "effects.payload_center_mm"),
])
def test_bad_effects_are_refused(kwargs, message):
    with pytest.raises(k.KinematicsError, match=message):
        k.NonGeometricEffects(**kwargs)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"distance_mm": 0.0}, "camera.distance_mm"),
    ({"elevation_deg": 90.0}, "elevation_deg must lie in"),
    ({"look_at_mm": (0.0, 1.0)}, "camera.look_at_mm"),
])
def test_bad_camera_is_refused(kwargs, message):
    with pytest.raises(k.KinematicsError, match=message):
        k.CameraSetup(**kwargs)


def test_camera_looks_at_the_robot(sample_robot):
    cam2base = k.CameraSetup().cam2base(sample_robot)
    look = sample_robot.home_pose[:3]
    np.testing.assert_allclose(np.linalg.norm(cam2base[:3, 3] - look), 2500.0)
    np.testing.assert_allclose(cam2base[:3, 2], (look - cam2base[:3, 3]) / 2500.0, atol=1e-12)
    np.testing.assert_allclose(cam2base[:3, :3].T @ cam2base[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(cam2base[:3, :3]) == pytest.approx(1.0)
    assert abs(cam2base[2, 0]) < 1e-12  # image x axis horizontal


def test_servo_lag_through_the_whole_simulator(sample_robot):
    amplitude, omega, gain = 20.0, 2 * np.pi * 0.1, 30.0
    traj = k.sine_trajectory("x", amplitude, center=sample_robot)
    result = k.simulate(sample_robot, traj, effects=k.NonGeometricEffects(
        servo_gain_per_s=gain, measurement_noise=False))
    steady = traj.time_s > 10.0
    following, phase_deg, _ = fit_sine(traj.time_s[steady], -result.pose_error()[steady, 0], omega)
    assert following == pytest.approx(amplitude * omega / gain, rel=0.02)
    assert phase_deg == pytest.approx(90.0, abs=3.0)
