"""Compensators: dual-loop (paper), iterative, calibrated, calibrated+residual; file workflow."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from metro.kinematics import (
    GeometricErrors,
    Trajectory,
    calibrate,
    command_lengths,
    predict_reached_poses,
    sample_reachable_poses,
)
from metro.models import (
    CompensationConfig,
    CompensationError,
    KinematicErrorModel,
    ModelConfig,
    RunSeries,
    compensate,
    estimate_frequency_hz,
    fit_sinusoid,
    save_predictor,
    train,
)
from metro.workflows import compensate_files

KV = 30.0  # 1/s, servo velocity gain of the test-local dynamic robot
GAIN = np.array([1.01, 0.995, 1.0, 1.0, 1.0, 1.005])


def trajectory(robot, kind, amplitude, frequency_hz=0.1, cycles=10, per_cycle=40, dof=0):
    time_s = np.arange(cycles * per_cycle) / (frequency_hz * per_cycle)
    poses = np.tile(robot.home_pose, (time_s.size, 1))
    phase = 2 * np.pi * frequency_hz * time_s
    if kind == "sine":
        poses[:, dof] += amplitude * np.sin(phase)
    elif kind == "circle":
        poses[:, 0] += amplitude * np.cos(phase)
        poses[:, 1] += amplitude * np.sin(phase)
    elif kind == "eight":  # multi-axis figure-eight with rotations: never in training
        poses[:, 0] += amplitude * np.sin(phase)
        poses[:, 1] += 0.5 * amplitude * np.sin(2 * phase)
        poses[:, 3] += 1.5 * np.cos(phase)
        poses[:, 5] += 2.0 * np.sin(phase)
    return time_s, poses


def dynamic_robot(robot, time_s, commanded):
    """Steady-state servo lag 1/(1 + s/Kv) of a periodic command, then axis gain errors."""
    freq = np.fft.rfftfreq(time_s.size, time_s[1] - time_s[0])
    lagged = np.fft.irfft(np.fft.rfft(commanded, axis=0) / (1 + 2j * np.pi * freq / KV)[:, None],
                          n=time_s.size, axis=0)
    return robot.home_pose + (lagged - robot.home_pose) * GAIN


@pytest.fixture
def real_robot(sample_robot, repo):
    errors = GeometricErrors.from_toml(repo / "sample_data" / "errors" / "paper_table1.toml")
    return errors.apply(sample_robot)


def noise(rng, shape):
    """The paper's non-geometric error: uniform +-0.04 mm on x, y, z."""
    return rng.uniform(-0.04, 0.04, shape) * np.array([1, 1, 1, 0, 0, 0])


def mae(errors):
    return np.abs(errors).mean(axis=0)


def test_frequency_is_estimated_from_the_trajectory(sample_robot, rng):
    time_s, poses = trajectory(sample_robot, "sine", 20.0, frequency_hz=0.137, cycles=7)
    poses = poses + rng.normal(0, 0.01, poses.shape)
    assert estimate_frequency_hz(time_s, poses) == pytest.approx(0.137, rel=1e-3)
    _, still = trajectory(sample_robot, "sine", 0.0)
    with pytest.raises(CompensationError, match="does not move"):
        estimate_frequency_hz(time_s, still)


def test_sinusoid_fits_phase_aware_and_amplitude_offset(sample_robot, rng):
    time_s, desired = trajectory(sample_robot, "sine", 30.0)
    phase = 2 * np.pi * 0.1 * time_s
    error = np.zeros_like(desired)
    error[:, 0] = 0.3 * np.sin(phase) + 0.5 * np.cos(phase) + 0.2
    error[:, 1] = 0.1 + 0.05 * np.sin(phase)
    error += rng.normal(0, 0.001, error.shape)
    fit = fit_sinusoid(time_s, error, 0.1)
    np.testing.assert_allclose([fit.sin_coef[0], fit.cos_coef[0], fit.offset[0]], [0.3, 0.5, 0.2],
                               atol=2e-4)
    np.testing.assert_allclose(fit.offset[1], 0.1, atol=2e-4)
    assert fit.explained_fraction[0] > 0.999
    paper = fit_sinusoid(time_s, error, 0.1, "amplitude-offset", reference=desired)
    np.testing.assert_allclose(paper.cos_coef, 0.0, atol=1e-12)  # in phase with x = A sin
    np.testing.assert_allclose([paper.sin_coef[0], paper.offset[0]], [0.3, 0.2], atol=2e-4)


def geometric_runs(sample_robot, real_robot, rng):
    runs = []
    for kind in ("sine", "circle"):
        for amplitude in (10.0, 30.0, 50.0):
            time_s, commanded = trajectory(sample_robot, kind, amplitude)
            measured = predict_reached_poses(sample_robot, real_robot, commanded)
            runs.append(RunSeries(name=f"{kind}{amplitude:g}", time_s=time_s, commanded=commanded,
                                  error=measured + noise(rng, commanded.shape) - commanded))
    return runs


def test_geometric_scenario_paper_dual_loop_cuts_sine_mae(sample_robot, real_robot, rng):
    """Acceptance: the paper's dual-loop (amplitude + offset) cuts sine-x MAE by >= 90 %."""
    model = train(geometric_runs(sample_robot, real_robot, rng),
                  ModelConfig.for_kind("linear", base_features="pose+velocity+quadratic"))
    for amplitude in (20.0, 40.0, 60.0):
        time_s, desired = trajectory(sample_robot, "sine", amplitude)
        before = predict_reached_poses(sample_robot, real_robot, desired) - desired
        for form in ("amplitude-offset", "phase-aware"):
            result = compensate("dual-loop", time_s, desired, model=model, robot=sample_robot,
                                config=CompensationConfig(dual_loop_form=form))
            assert result.fit.frequency_hz == pytest.approx(0.1, rel=1e-3)
            after = predict_reached_poses(sample_robot, real_robot, result.commanded) - desired
            assert mae(after)[0] <= 0.10 * mae(before)[0], (amplitude, form)


def dynamic_runs(sample_robot, rng):
    plan = [("sine", a, 0) for a in (10.0, 30.0, 50.0)] + [("circle", a, 0) for a in (10.0, 30.0, 50.0)]
    plan += [("sine", 30.0, 1), ("sine", 20.0, 2), ("sine", 3.0, 3), ("sine", 3.0, 4), ("sine", 3.0, 5)]
    runs = []
    for i, (kind, amplitude, dof) in enumerate(plan):
        time_s, commanded = trajectory(sample_robot, kind, amplitude, dof=dof)
        measured = dynamic_robot(sample_robot, time_s, commanded) + noise(rng, commanded.shape)
        runs.append(RunSeries(name=f"run{i}", time_s=time_s, commanded=commanded,
                              error=measured - commanded))
    return runs


@pytest.fixture
def dynamic_model(sample_robot, rng):
    return train(dynamic_runs(sample_robot, rng),
                 ModelConfig.for_kind("linear", base_features="pose+velocity"))


def test_dynamic_scenario_phase_aware_beats_amplitude_offset(sample_robot, dynamic_model):
    for kind in ("sine", "circle"):
        time_s, desired = trajectory(sample_robot, kind, 40.0)
        scores = {}
        for form in ("phase-aware", "amplitude-offset"):
            result = compensate("dual-loop", time_s, desired, model=dynamic_model, robot=sample_robot,
                                config=CompensationConfig(dual_loop_form=form))
            reached = dynamic_robot(sample_robot, time_s, result.commanded)
            scores[form] = mae(reached - desired)[:2].mean()
        before = mae(dynamic_robot(sample_robot, time_s, desired) - desired)[:2].mean()
        assert scores["phase-aware"] < 0.1 * before
        assert scores["phase-aware"] < 0.2 * scores["amplitude-offset"]


def test_iterative_with_learned_model_on_unseen_figure_eight(sample_robot, dynamic_model):
    """Acceptance: iterative cuts MAE >= 90 % on a shape absent from training."""
    time_s, desired = trajectory(sample_robot, "eight", 40.0)
    result = compensate("iterative", time_s, desired, model=dynamic_model, robot=sample_robot)
    assert result.converged
    assert np.max(np.abs(result.residual)) < CompensationConfig().tolerance
    before = mae(dynamic_robot(sample_robot, time_s, desired) - desired)
    after = mae(dynamic_robot(sample_robot, time_s, result.commanded) - desired)
    moving = [0, 1, 3, 5]
    assert np.all(after[moving] <= 0.10 * before[moving]), after / before


def test_calibrated_methods_on_combined_errors(sample_robot, real_robot, rng):
    """Calibration removes the geometry; the residual model then removes the lag."""
    commanded = sample_reachable_poses(sample_robot, 300, rng, rotation_deg=6.0)
    measured = predict_reached_poses(sample_robot, real_robot, commanded) + noise(rng, commanded.shape)
    calibrated = calibrate(sample_robot, measured, command_lengths(sample_robot, commanded)).robot

    def combined(time_s, command):
        return predict_reached_poses(sample_robot, real_robot, dynamic_robot(sample_robot, time_s, command))

    kinematic = KinematicErrorModel(sample_robot, calibrated)
    runs = []
    for i, (time_s, command) in enumerate(trajectory(sample_robot, k, a) for k in ("sine", "circle")
                                          for a in (10.0, 30.0, 50.0)):
        measured = combined(time_s, command) + noise(rng, command.shape)
        residual = measured - command - kinematic.predict(time_s, command)
        runs.append(RunSeries(name=f"r{i}", time_s=time_s, commanded=command, error=residual))
    residual_model = train(runs, ModelConfig.for_kind("linear", base_features="pose+velocity"))
    time_s, desired = trajectory(sample_robot, "circle", 40.0)
    before = mae(combined(time_s, desired) - desired)[:2].mean()
    only_cal = compensate("calibrated", time_s, desired, robot=sample_robot, calibrated=calibrated)
    both = compensate("calibrated+residual", time_s, desired, robot=sample_robot,
                      calibrated=calibrated, model=residual_model)
    iterative_cal = compensate("iterative", time_s, desired, robot=sample_robot, calibrated=calibrated)
    np.testing.assert_allclose(iterative_cal.commanded, only_cal.commanded, atol=1e-4)
    after_cal = mae(combined(time_s, only_cal.commanded) - desired)[:2].mean()
    after_both = mae(combined(time_s, both.commanded) - desired)[:2].mean()
    assert both.converged
    assert after_both < 0.5 * after_cal < 0.5 * before
    assert after_both < 0.05 * before


class ConstantError:
    kind = "constant"

    def __init__(self, error):
        self.error = np.asarray(error, dtype=float)

    def predict(self, time_s, commanded):
        return np.broadcast_to(self.error, np.shape(commanded)).copy()


def test_stroke_limits_are_enforced(sample_robot):
    time_s, desired = trajectory(sample_robot, "sine", 5.0, dof=2)
    desired[:, 2] += 55.0  # legs near the top of their stroke
    assert sample_robot.within_stroke(command_lengths(sample_robot, desired)).all()
    with pytest.raises(CompensationError, match=r"compensated command \(iterative\): row \d+ leg \d"):
        compensate("iterative", time_s, desired, model=ConstantError([0, 0, -60.0, 0, 0, 0]),
                   robot=sample_robot)
    desired[:, 2] += 100.0
    with pytest.raises(CompensationError, match="desired trajectory: row 0 leg 1 .* outside the stroke"):
        compensate("iterative", time_s, desired, model=ConstantError(np.zeros(6)), robot=sample_robot)


def test_constant_error_is_cancelled_exactly_by_every_model_method(sample_robot):
    time_s, desired = trajectory(sample_robot, "circle", 20.0)
    model = ConstantError([0.2, -0.1, 0.3, 0.01, 0.0, -0.02])
    for method in ("dual-loop", "iterative"):
        result = compensate(method, time_s, desired, model=model, robot=sample_robot)
        np.testing.assert_allclose(result.commanded, desired - model.error, atol=1e-9)
        np.testing.assert_allclose(result.leg_lengths_mm, command_lengths(sample_robot, result.commanded))


def test_files_workflow_and_bad_inputs(sample_robot, sample_robot_path, real_robot, rng, tmp_path):
    model = train(geometric_runs(sample_robot, real_robot, rng), ModelConfig.for_kind("linear"))
    model_path = save_predictor(model, tmp_path / "model.pt")
    time_s, desired = trajectory(sample_robot, "sine", 20.0)
    desired_path = tmp_path / "desired.csv"
    Trajectory(time_s=time_s, poses=desired).to_csv(desired_path)
    out = tmp_path / "commanded.csv"
    result = compensate_files(model_path, desired_path, "dual-loop", out, robot_path=sample_robot_path,
                              summary_path=tmp_path / "summary.json")
    table = pd.read_csv(out)
    assert list(table.columns) == ["time_s", "x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg",
                                   "gamma_deg"] + [f"l{i}_mm" for i in range(1, 7)]
    assert len(table) == len(desired)
    np.testing.assert_allclose(table[["x_mm", "y_mm"]].to_numpy(), result.commanded[:, :2], atol=1e-6)
    # NaN row in the desired trajectory: one line named, nothing written
    lines = desired_path.read_text().splitlines()
    lines[5] = "2.5,nan,0,600,0,0,0"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(Exception, match=r"bad.csv: line 6, column x_mm"):
        compensate_files(model_path, bad, "dual-loop", tmp_path / "never.csv", robot_path=sample_robot_path)
    # beyond the workspace
    far = tmp_path / "far.csv"
    Trajectory(time_s=time_s, poses=desired + [0, 0, 400, 0, 0, 0]).to_csv(far)
    with pytest.raises(CompensationError, match=r"far.csv: line 2 leg 1 .* outside the stroke"):
        compensate_files(model_path, far, "iterative", tmp_path / "never.csv", robot_path=sample_robot_path)
    # a robot file where a model is needed, and the reverse
    with pytest.raises(CompensationError, match="dual-loop needs a learned error model"):
        compensate_files(sample_robot_path, desired_path, "dual-loop", tmp_path / "never.csv",
                         robot_path=sample_robot_path)
    with pytest.raises(CompensationError, match="needs a calibrated robot TOML"):
        compensate_files(model_path, desired_path, "calibrated", tmp_path / "never.csv",
                         robot_path=sample_robot_path)
    assert not (tmp_path / "never.csv").exists()


@pytest.mark.slow
def test_geometric_scenario_paper_cnn_gru_dual_loop(sample_robot, real_robot, rng):
    """The paper's own pipeline: CNN-GRU (Table 2 settings, 500 epochs) + dual-loop, >= 90 %."""
    model = train(geometric_runs(sample_robot, real_robot, rng), ModelConfig.for_kind("cnn-gru"), seed=0)
    for amplitude in (20.0, 40.0, 60.0):
        time_s, desired = trajectory(sample_robot, "sine", amplitude)
        before = predict_reached_poses(sample_robot, real_robot, desired) - desired
        result = compensate("dual-loop", time_s, desired, model=model, robot=sample_robot,
                            config=CompensationConfig(dual_loop_form="amplitude-offset"))
        after = predict_reached_poses(sample_robot, real_robot, result.commanded) - desired
        assert mae(after)[0] <= 0.10 * mae(before)[0], amplitude


class _CausalError:
    """e_i = w(t_i) sin(q_i / 7) + 0.01 (q_i - q_{i-2}): samples i - 2 ... i; counts its predictions.

    The slope w grows along the trajectory, so the early samples converge in fewer steps.
    """

    def __init__(self, context: bool):
        self.predicted = 0
        if context:
            self.context_samples = 2

    def predict(self, time_s, commanded, rows=None):
        previous = np.concatenate([commanded[:1], commanded[:1], commanded[:-2]])
        slope = 0.1 + 3.0 * (time_s / time_s[-1])[:, None] ** 4
        error = slope * np.sin(commanded / 7.0) + 0.01 * (commanded - previous)
        self.predicted += commanded.shape[0] if rows is None else len(rows)
        return error if rows is None else error[rows]


def test_iterative_repredicts_only_where_a_command_moved(sample_robot):
    """A model stating its context is re-predicted only around moved rows; the command is the same
    fixed point as with a model re-predicted everywhere, within the tolerance."""
    time_s, desired = trajectory(sample_robot, "eight", 40.0)
    config = CompensationConfig(tolerance=1e-6)
    everywhere, around = _CausalError(context=False), _CausalError(context=True)
    full = compensate("iterative", time_s, desired, model=everywhere, config=config)
    local = compensate("iterative", time_s, desired, model=around, config=config)
    counts = everywhere.predicted, around.predicted
    for result in (full, local):
        assert result.converged
        assert np.max(np.abs(result.residual)) < config.tolerance
        exact = result.commanded + around.predict(time_s, result.commanded) - desired
        np.testing.assert_allclose(result.residual, exact, rtol=0, atol=1e-12)   # the kept errors are current
    np.testing.assert_allclose(local.commanded, full.commanded, rtol=0, atol=2 * config.tolerance)
    assert counts[0] == full.iterations * len(time_s)
    assert counts[1] < 0.9 * counts[0], (counts, full.iterations, local.iterations)
