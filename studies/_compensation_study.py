"""The closed-loop compensation study behind ``metro reproduce compensation``.

For each scenario (geometric: the paper's Table 1 errors + uniform +-0.04 mm;
dynamic: servo lag, backlash and actuator gain error; combined: both):

1. simulate the paper's training runs (sine x and circle xy, 10/30/50 mm, 0.1 Hz,
   10 cycles, 40 samples per cycle) and re-measure them through the normal path
   (``metrology.write_simulated_run`` in C3D -> ``read_targets`` -> ``derive_poses``);
2. train the error predictor, calibrate the 42 parameters from the same runs
   and train a residual predictor on what calibration leaves;
3. compensate the test trajectories (20/40/60 mm, plus a figure-eight that no
   model saw) with every method, run the new commands on the simulated robot
   and re-measure them the same way.

"calibrated (pose set)" is calibrated instead on a static run of 500 random
reachable poses (+-50 mm, +-6 deg, each held 4 s; the three settled mid-hold
samples averaged): the classical calibration experiment, which identifies all 42
parameters.

Reported per trajectory: max AE and MAE of the tracking error against the desired
trajectory, measured (photogrammetry) and true (noise-free actual pose), over the
steady state (the first cycle, which starts from rest at full speed, is not
scored).  Sine: the x error; circle and figure-eight: the Euclidean xy error.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from metro.core import atomic_path
from metro.kinematics import (
    GeometricErrors,
    NonGeometricEffects,
    StewartPlatform,
    Trajectory,
    calibrate,
    circle_trajectory,
    command_lengths,
    sample_data_dir,
    simulate,
    sine_trajectory,
)
from metro.models import CompensationConfig, CompensationError, KinematicErrorModel, RunSeries, compensate

SCENARIOS: tuple[str, ...] = ("geometric", "dynamic", "combined")
STUDY_METHODS: tuple[str, ...] = ("none", "offset only", "dual-loop (paper)", "dual-loop (phase-aware)",
                                  "iterative", "calibrated", "calibrated+residual",
                                  "calibrated (pose set)")
POSE_SET_SIZE = 500  # static calibration poses (random, reachable, +-50 mm, +-6 deg)
# Samples per held pose (4 s at 4 Hz). The controller's spline interpolator rings
# around each step (about 4 mm one sample before the next pose), so the middle
# samples of the hold, where the ringing has decayed below 2 um, are the ones used.
POSE_SET_HOLD = 16
TRAIN_AMPLITUDES_MM = (10.0, 30.0, 50.0)
TEST_AMPLITUDES_MM = (20.0, 40.0, 60.0)
FREQUENCY_HZ = 0.1
SETTLE_CYCLES = 1  # cycles at the start of each test run left out of the scores

# Zhou et al. 2025: Table 4 (simulation) and Table 6 (experiment), before -> after, mm.
PAPER_TABLE4 = {
    ("sine", 20): (0.7822, 0.6887, 0.0059, 0.0024), ("sine", 40): (0.8699, 0.6888, 0.0058, 0.0025),
    ("sine", 60): (0.9579, 0.6889, 0.0064, 0.0026), ("circle", 20): (0.4682, 0.4001, 0.0316, 0.0164),
    ("circle", 40): (0.5323, 0.4012, 0.0545, 0.0319), ("circle", 60): (0.5974, 0.4029, 0.0814, 0.0475),
}
PAPER_TABLE6 = {
    ("sine", 20): (2.3170, 1.4921, 0.0730, 0.0295), ("sine", 40): (3.1579, 1.5212, 0.0822, 0.0400),
    ("sine", 60): (4.0367, 1.8820, 0.0627, 0.0544), ("circle", 20): (1.6981, 0.9757, 0.0652, 0.0326),
    ("circle", 40): (2.4819, 1.2051, 0.0987, 0.0499), ("circle", 60): (3.2555, 1.6180, 0.0979, 0.0389),
}


def scenario_setup(name: str, table1: GeometricErrors) -> tuple[GeometricErrors, NonGeometricEffects]:
    """Geometric errors and non-geometric effects of one scenario.

    Parameters
    ----------
    name : {"geometric", "dynamic", "combined"}
    table1 : GeometricErrors
        The paper's Table 1.

    Returns
    -------
    errors : GeometricErrors
    effects : NonGeometricEffects
    """
    dynamic = {"servo_gain_per_s": 30.0, "backlash_mm": 0.02, "leg_gain_error": 2e-4}
    if name == "geometric":
        return table1, NonGeometricEffects(random_error_mm=0.04)
    if name == "dynamic":
        return GeometricErrors.zeros(), NonGeometricEffects(**dynamic)
    if name == "combined":
        return table1, NonGeometricEffects(random_error_mm=0.04, **dynamic)
    raise CompensationError(f"scenario: expected one of {', '.join(SCENARIOS)} or all, got {name!r}")


def figure_eight(robot: StewartPlatform, amplitude_mm: float, frequency_hz: float = 0.1,
                 cycles: int = 10, samples_per_cycle: int = 40) -> Trajectory:
    """Multi-axis figure-eight with rotations (x at f, y at 2f, alpha and gamma at f).

    Parameters
    ----------
    robot : StewartPlatform
        Centred on its home pose.
    amplitude_mm : float
    frequency_hz : float
    cycles, samples_per_cycle : int

    Returns
    -------
    Trajectory
    """
    time_s = np.arange(cycles * samples_per_cycle) / (frequency_hz * samples_per_cycle)
    phase = 2 * np.pi * frequency_hz * time_s
    poses = np.tile(robot.home_pose, (time_s.size, 1))
    poses[:, 0] += amplitude_mm * np.sin(phase)
    poses[:, 1] += 0.5 * amplitude_mm * np.sin(2 * phase)
    poses[:, 3] += 1.5 * np.sin(phase)
    poses[:, 5] += 2.0 * np.cos(phase)
    return Trajectory(time_s=time_s, poses=poses)


@dataclass(frozen=True)
class Measured:
    """A simulated run re-measured through the points export and ``derive_poses``."""

    time_s: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    covariance: np.ndarray | None
    valid: np.ndarray
    truth: np.ndarray  # noise-free actual pose (no random error, no measurement noise)


def run_and_measure(robot: StewartPlatform, trajectory: Trajectory, errors: GeometricErrors,
                    effects: NonGeometricEffects, seed: int, workdir: Path,
                    export_format: str = "c3d") -> Measured:
    """Simulate a commanded trajectory and re-measure it through the normal ingest path.

    Parameters
    ----------
    robot : StewartPlatform
    trajectory : Trajectory
        Commanded poses.
    errors, effects
        The scenario.
    seed : int
    workdir : Path
        Where the simulated run's files are written and read back.
    export_format : str
        Target export written by ``metrology.write_simulated_run`` and read back
        by ``metrology.read_targets`` (one of ``metrology.ALL_FORMATS``).

    Returns
    -------
    Measured
    """
    from metro.metrology import derive_poses, read_targets, write_simulated_run

    result = simulate(robot, trajectory, errors=errors, effects=effects, seed=seed)
    files = write_simulated_run(result, workdir / f"run-{seed}", formats=(export_format,))
    layout = result.layout
    series = derive_poses(read_targets(files[export_format]), layout.base_ids, layout.platform_ids,
                          robot=robot, uncertainty="linear")
    quiet = simulate(robot, trajectory, errors=errors,
                     effects=replace(effects, random_error_mm=None, measurement_noise=False), seed=seed)
    if series.time_s.shape != result.time_s.shape:
        raise CompensationError(f"{files[export_format]}: {series.time_s.size} frames read back for "
                                f"{result.time_s.size} simulated samples")
    valid = series.valid & np.all(np.isfinite(series.poses), axis=1)
    return Measured(time_s=result.time_s, commanded=result.commanded, measured=series.poses,
                    covariance=series.covariance, valid=valid, truth=quiet.actual)


def _tracking_error(kind: str, error: np.ndarray) -> np.ndarray:
    if kind == "sine":
        return np.abs(error[:, 0])
    return np.linalg.norm(error[:, :2], axis=1)


@dataclass(frozen=True)
class StudyRow:
    """One trajectory, one method: tracking error after compensation (mm).

    Attributes
    ----------
    scenario, kind, method : str
    amplitude_mm : float
    measured_max_ae, measured_mae : float
        Against the re-measured pose.
    truth_max_ae, truth_mae : float
        Against the noise-free true pose.
    note : str
    """

    scenario: str
    kind: str
    amplitude_mm: float
    method: str
    measured_max_ae: float
    measured_mae: float
    truth_max_ae: float
    truth_mae: float
    note: str = ""


@dataclass(frozen=True)
class CompensationStudy:
    """All rows of the study and how they were produced."""

    rows: list[StudyRow]
    parameters: dict = field(default_factory=dict)

    def table_markdown(self, scenario: str, basis: str = "truth") -> str:
        """Return the markdown table (Tables 4/6 layout: max AE / MAE, mm) of one scenario."""
        rows = [r for r in self.rows if r.scenario == scenario]
        header = "| trajectory | " + " | ".join(STUDY_METHODS) + " |"
        if scenario == "geometric":
            header += " paper Table 4 before -> after |"
        lines = [header, "|" + "---|" * (header.count("|") - 1)]
        keys = sorted({(r.kind, r.amplitude_mm) for r in rows},
                      key=lambda k: (("sine", "circle", "eight").index(k[0]), k[1]))
        for kind, amp in keys:
            label = {"sine": f"Ax = {amp:g}", "circle": f"rxoy = {amp:g}", "eight": f"eight {amp:g}"}[kind]
            cells = []
            for method in STUDY_METHODS:
                match = [r for r in rows if (r.kind, r.amplitude_mm, r.method) == (kind, amp, method)]
                if not match:
                    cells.append("—")
                    continue
                r = match[0]
                mx, mae = ((r.truth_max_ae, r.truth_mae) if basis == "truth"
                           else (r.measured_max_ae, r.measured_mae))
                cells.append(f"{mx:.4f} / {mae:.4f}" + (f" ({r.note})" if r.note else ""))
            line = f"| {label} | " + " | ".join(cells) + " |"
            if scenario == "geometric":
                paper = PAPER_TABLE4.get((kind, int(amp)))
                line += (f" {paper[0]:.4f} / {paper[1]:.4f} -> {paper[2]:.4f} / {paper[3]:.4f} |"
                         if paper else " — |")
            lines.append(line)
        return "\n".join(lines)

    def summary_markdown(self) -> str:
        """Return the reduction of the true MAE per scenario and method, as a markdown table."""
        lines = ["| scenario | trajectories | " + " | ".join(STUDY_METHODS[1:]) + " |",
                 "|---|---|" + "---|" * (len(STUDY_METHODS) - 1)]
        for scenario in dict.fromkeys(r.scenario for r in self.rows):
            for label, kinds in (("sine + circle", ("sine", "circle")), ("figure-eight", ("eight",))):
                rows = [r for r in self.rows if r.scenario == scenario and r.kind in kinds]
                before = {(r.kind, r.amplitude_mm): r.truth_mae for r in rows if r.method == "none"}
                cells = []
                for method in STUDY_METHODS[1:]:
                    cut = [1.0 - r.truth_mae / before[(r.kind, r.amplitude_mm)] for r in rows
                           if r.method == method]
                    cells.append(f"{100 * min(cut):.1f}–{100 * max(cut):.1f} %" if len(cut) > 1
                                 else f"{100 * cut[0]:.1f} %" if cut else "—")
                lines.append(f"| {scenario} | {label} | " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def markdown(self) -> str:
        """Return the whole report (every scenario, truth and measured bases) as markdown."""
        parts = ["Reduction of the MAE against the noise-free true pose, relative to \"none\" "
                 "(range over the trajectories):", "", self.summary_markdown(), "",
                 "Each cell: max AE / MAE in mm of the tracking error after compensation "
                 "(sine: x error; circle and figure-eight: Euclidean xy error), steady state "
                 f"(first {SETTLE_CYCLES} cycle not scored). "
                 "\"none\" is the uncompensated run (the paper's \"before\").", ""]
        for scenario in dict.fromkeys(r.scenario for r in self.rows):
            for basis, title in (("truth", "against the noise-free true pose"),
                                 ("measured", "as re-measured (photogrammetry, with the random error)")):
                parts += [f"#### {scenario} scenario, {title}", "", self.table_markdown(scenario, basis), ""]
        parts += ["Paper, Table 6 (experiment), before -> after (max AE / MAE, mm): " + "; ".join(
            f"{'Ax' if k == 'sine' else 'rxoy'} = {a}: {v[0]:.4f} / {v[1]:.4f} -> {v[2]:.4f} / {v[3]:.4f}"
            for (k, a), v in PAPER_TABLE6.items()), ""]
        for scenario, cals in self.parameters.get("calibration", {}).items():
            parts.append(f"Calibration, {scenario} scenario: " + "; ".join(
                f"{label}: {c['poses']} poses, rank {c['rank']}/42, condition number "
                f"{c['condition_number']:.3g}, chi2/dof {c['chi2_reduced']:.3g}, RMS leg residual "
                f"{c['rms_leg_residual_mm'][0]:.4f} -> {c['rms_leg_residual_mm'][1]:.4f} mm"
                for label, c in cals.items()))
        parts += ["", "Settings: " + json.dumps({k: v for k, v in self.parameters.items()
                                                 if k != "calibration"}, sort_keys=True), ""]
        return "\n".join(parts)

    def as_dict(self) -> dict:
        """JSON-serialisable form."""
        return {"parameters": self.parameters, "rows": [r.__dict__ for r in self.rows]}


def pose_set_trajectory(robot: StewartPlatform, count: int, rng: np.random.Generator,
                        hold: int = POSE_SET_HOLD, rate_hz: float = 4.0) -> Trajectory:
    """Build a static calibration run: random reachable poses, each held for ``hold`` samples.

    Parameters
    ----------
    robot : StewartPlatform
    count : int
        Number of distinct poses (within +-50 mm, +-6 deg of home and the stroke).
    rng : numpy.random.Generator
    hold : int
        Samples per pose.
    rate_hz : float
        Sample rate.

    Returns
    -------
    Trajectory
    """
    from metro.kinematics import sample_reachable_poses

    poses = np.repeat(sample_reachable_poses(robot, count, rng, 50.0, 6.0), hold, axis=0)
    return Trajectory(time_s=np.arange(poses.shape[0]) / rate_hz, poses=poses)


def _calibrate_on_pose_set(robot: StewartPlatform, errors: GeometricErrors, effects: NonGeometricEffects,
                           seed: int, workdir: Path, count: int, export_format: str = "c3d") -> object:
    trajectory = pose_set_trajectory(robot, count, np.random.default_rng(seed))
    m = run_and_measure(robot, trajectory, errors, effects, seed, workdir, export_format)
    # the three samples around mid-hold (ringing < 2 um), averaged: a static pose measured 3 times
    middle = np.arange(POSE_SET_HOLD // 2 - 1, POSE_SET_HOLD // 2 + 2)
    index = (np.arange(count)[:, None] * POSE_SET_HOLD + middle[None]).reshape(-1)
    valid = m.valid[index].reshape(count, 3).all(axis=1)
    measured = m.measured[index].reshape(count, 3, 6).mean(axis=1)[valid]
    commanded = m.commanded[index].reshape(count, 3, 6)[:, 0][valid]
    cov = None
    if m.covariance is not None:
        cov = m.covariance[index].reshape(count, 3, 6, 6).mean(axis=1)[valid] / 3.0
    return calibrate(robot, measured, command_lengths(robot, commanded), cov)


def _train_model(runs: list, kind: str) -> object:
    from metro.models import ModelConfig, train

    config = (ModelConfig.for_kind("linear", base_features="pose+velocity+quadratic") if kind == "linear"
              else ModelConfig.for_kind(kind))
    return train(runs, config, seed=0)


def run_study(robot: StewartPlatform, table1: GeometricErrors, scenarios: tuple[str, ...] = SCENARIOS,
              model_kind: str = "linear", seed: int = 0, quick: bool = False,
              export_format: str = "c3d",
              progress: Callable[[int, int], None] | None = None) -> CompensationStudy:
    """Run the closed-loop compensation study.

    Parameters
    ----------
    robot : StewartPlatform
        Nominal robot.
    table1 : GeometricErrors
        The paper's Table 1 errors.
    scenarios : tuple of str
    model_kind : str
        Learned predictor kind (``linear`` by default: pose, velocity and quadratic
        features; ``cnn-gru`` for the paper's model, much slower to train).
    seed : int
    quick : bool
        Fewer cycles per run (3 instead of 10) for a fast check.
    export_format : str
        Target export every simulated run is written in and read back from
        (``metrology.ALL_FORMATS``; C3D, the fastest to write and read, by default).
    progress : callable, optional
        Called as ``progress(trajectories_done, trajectories)`` after each test
        trajectory has been compensated every way and re-measured.

    Returns
    -------
    CompensationStudy
    """
    cycles = 3 if quick else 10
    rows: list[StudyRow] = []
    calibrations: dict[str, dict] = {}
    total, done = len(scenarios) * (2 * len(TEST_AMPLITUDES_MM) + 1), 0
    with tempfile.TemporaryDirectory(prefix="metro-comp-") as tmp:
        workdir = Path(tmp)
        for s_index, scenario in enumerate(scenarios):
            errors, effects = scenario_setup(scenario, table1)
            base_seed = seed + 1000 * s_index
            train_runs, cal_measured, cal_lengths, cal_cov = [], [], [], []
            trajs = [(f"sine{a:g}", sine_trajectory("x", a, cycles=cycles, center=robot))
                     for a in TRAIN_AMPLITUDES_MM]
            trajs += [(f"circle{a:g}", circle_trajectory("xy", a, cycles=cycles, center=robot))
                      for a in TRAIN_AMPLITUDES_MM]
            measured_runs = []
            for k, (name, traj) in enumerate(trajs):
                m = run_and_measure(robot, traj, errors, effects, base_seed + k, workdir, export_format)
                measured_runs.append((name, m))
                train_runs.append(RunSeries(name=name, time_s=m.time_s, commanded=m.commanded,
                                            error=np.where(m.valid[:, None], m.measured - m.commanded, 0.0),
                                            valid=m.valid))
                cal_measured.append(m.measured[m.valid])
                cal_lengths.append(command_lengths(robot, m.commanded[m.valid]))
                if m.covariance is not None:
                    cal_cov.append(m.covariance[m.valid])
            model = _train_model(train_runs, model_kind)
            cov = np.concatenate(cal_cov) if len(cal_cov) == len(trajs) else None
            calibration = calibrate(robot, np.concatenate(cal_measured), np.concatenate(cal_lengths), cov)
            kinematic = KinematicErrorModel(robot, calibration.robot)
            pose_set = _calibrate_on_pose_set(robot, errors, effects, base_seed + 50, workdir,
                                              POSE_SET_SIZE // 4 if quick else POSE_SET_SIZE,
                                              export_format)
            calibrations[scenario] = {label: _calibration_summary(c) for label, c in
                                      (("trajectory runs", calibration), ("pose set", pose_set))}
            residual_runs = [RunSeries(name=r.name, time_s=r.time_s, commanded=r.commanded,
                                       error=r.error - kinematic.predict(r.time_s, r.commanded),
                                       valid=r.valid) for r in train_runs]
            residual = _train_model(residual_runs, model_kind)

            for t_index, (kind, amplitude, desired) in enumerate(_test_trajectories(robot, cycles)):
                t, q = desired.time_s, desired.poses
                commands = _compensated_commands(t, q, robot, model, residual, calibration.robot,
                                                 pose_set.robot)
                for m_index, (method, (command, note)) in enumerate(commands.items()):
                    run_seed = base_seed + 100 + 10 * t_index + m_index
                    m = run_and_measure(robot, Trajectory(time_s=t, poses=command), errors, effects,
                                        run_seed, workdir, export_format)
                    # steady state: the first cycle (start from rest at full speed) is not scored
                    scored = t >= t[0] + SETTLE_CYCLES / FREQUENCY_HZ
                    measured_err = _tracking_error(kind, (m.measured - q)[m.valid & scored])
                    truth_err = _tracking_error(kind, (m.truth - q)[scored])
                    rows.append(StudyRow(scenario=scenario, kind=kind, amplitude_mm=amplitude, method=method,
                                         measured_max_ae=float(measured_err.max()),
                                         measured_mae=float(measured_err.mean()),
                                         truth_max_ae=float(truth_err.max()),
                                         truth_mae=float(truth_err.mean()), note=note))
                done += 1
                if progress is not None:
                    progress(done, total)
    parameters = {"scenarios": list(scenarios), "model_kind": model_kind, "seed": seed, "cycles": cycles,
                  "export_format": export_format,
                  "samples_per_cycle": 40, "frequency_hz": FREQUENCY_HZ,
                  "scored": f"cycles {SETTLE_CYCLES + 1}..{cycles} (steady state)",
                  "train_amplitudes_mm": list(TRAIN_AMPLITUDES_MM),
                  "test_amplitudes_mm": list(TEST_AMPLITUDES_MM),
                  "dynamic": {"servo_gain_per_s": 30.0, "backlash_mm": 0.02, "leg_gain_error": 2e-4},
                  "random_error_mm": 0.04, "robot": robot.name}
    parameters["calibration"] = calibrations
    return CompensationStudy(rows=rows, parameters=parameters)


def _test_trajectories(robot: StewartPlatform, cycles: float) -> list[tuple[str, float, Trajectory]]:
    """Return the test trajectories (kind, amplitude in mm, trajectory): sines, circles, a figure eight."""
    tests = [("sine", a, sine_trajectory("x", a, cycles=cycles, center=robot)) for a in TEST_AMPLITUDES_MM]
    tests += [("circle", a, circle_trajectory("xy", a, cycles=cycles, center=robot))
              for a in TEST_AMPLITUDES_MM]
    tests.append(("eight", 40.0, figure_eight(robot, 40.0, cycles=cycles)))
    return tests


def _compensated_commands(t: np.ndarray, q: np.ndarray, robot: StewartPlatform, model: Any, residual: Any,
                          calibrated: StewartPlatform,
                          pose_set_calibrated: StewartPlatform) -> dict[str, tuple[np.ndarray, str]]:
    """Return the command of every compared method for the desired poses ``q`` at ``t``, with a note."""
    commands: dict[str, tuple[np.ndarray, str]] = {"none": (q, "")}
    commands["offset only"] = (q - model.predict(t, q).mean(axis=0), "")
    for label, form in (("dual-loop (paper)", "amplitude-offset"),
                        ("dual-loop (phase-aware)", "phase-aware")):
        res = compensate("dual-loop", t, q, model=model, robot=robot,
                         config=CompensationConfig(dual_loop_form=form, frequency_hz=0.1))
        commands[label] = (res.commanded, "")
    res = compensate("iterative", t, q, model=model, robot=robot)
    commands["iterative"] = (res.commanded, "" if res.converged else "not converged")
    res = compensate("calibrated", t, q, robot=robot, calibrated=calibrated)
    commands["calibrated"] = (res.commanded, "")
    res = compensate("calibrated", t, q, robot=robot, calibrated=pose_set_calibrated)
    commands["calibrated (pose set)"] = (res.commanded, "")
    res = compensate("calibrated+residual", t, q, robot=robot, calibrated=calibrated, model=residual)
    commands["calibrated+residual"] = (res.commanded, "" if res.converged else "not converged")
    return commands


def _calibration_summary(calibration: Any) -> dict[str, Any]:
    """Return what the study records of one calibration: poses, rank, condition, chi2, leg residuals."""
    return {"poses": calibration.n_poses, "rank": calibration.identifiability.rank,
            "condition_number": calibration.identifiability.condition_number,
            "chi2_reduced": calibration.chi2_reduced,
            "rms_leg_residual_mm": [calibration.rms_residual_before_mm, calibration.rms_residual_after_mm]}


BEGIN_MARK = "<!-- BEGIN compensation -->"
END_MARK = "<!-- END compensation -->"


def _read_results_block(results_md: Path) -> str:
    try:
        doc = results_md.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CompensationError(f"{results_md}: no such file") from None
    start, end = doc.find(BEGIN_MARK), doc.find(END_MARK)
    if start < 0 or end < start:
        raise CompensationError(f"{results_md}: no {BEGIN_MARK} ... {END_MARK} block")
    return doc


def write_study(study: CompensationStudy, out_dir: str | Path,
                results_md: str | Path | None = None) -> list[Path]:
    """Write the study (markdown + JSON) and optionally fill the block of a results file.

    Parameters
    ----------
    study : CompensationStudy
    out_dir : str or Path
    results_md : str or Path, optional
        A markdown file holding the ``<!-- BEGIN compensation -->`` ...
        ``<!-- END compensation -->`` block; only that block is replaced.

    Returns
    -------
    list of Path
        Files written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = study.markdown()
    written = []
    for name, content in (("compensation_tables.md", text),
                          ("compensation_study.json", json.dumps(study.as_dict(), indent=2) + "\n")):
        with atomic_path(out_dir / name) as tmp:
            tmp.write_text(content, encoding="utf-8")
        written.append(out_dir / name)
    if results_md is not None:
        results_md = Path(results_md)
        doc = _read_results_block(results_md)
        start, end = doc.find(BEGIN_MARK), doc.find(END_MARK)
        block = ("## Compensation and calibration (output of `metro reproduce compensation`)\n\n"
                 "Method and discussion: docs/compensation.md and docs/calibration.md.\n\n" + text)
        new = doc[:start + len(BEGIN_MARK)] + "\n" + block + "\n" + doc[end:]
        with atomic_path(results_md) as tmp:
            tmp.write_text(new, encoding="utf-8")
        written.append(results_md)
    return written


def reproduce(scenario: str = "all", out_dir: str | Path = "out/reproduce-compensation",
              robot_path: str | Path | None = None, errors_path: str | Path | None = None,
              model_kind: str = "linear", seed: int = 0, quick: bool = False,
              results_md: str | Path | None = None,
              export_format: str = "c3d",
              progress: Callable[[int, int], None] | None = None) -> tuple[CompensationStudy, list[Path]]:
    """Run the study for ``metro reproduce compensation`` and write its outputs.

    Parameters
    ----------
    scenario : {"geometric", "dynamic", "combined", "all"}
    out_dir : str or Path
    robot_path, errors_path : str or Path, optional
        Default: the sample robot and the paper's Table 1 in ``sample_data``.
    model_kind, seed, quick, export_format, progress
        See :func:`run_study`.
    results_md : str or Path, optional
        Markdown file whose compensation block is replaced.

    Returns
    -------
    study : CompensationStudy
    written : list of Path
    """
    sample = sample_data_dir()
    robot = StewartPlatform.from_toml(robot_path or sample / "robots" / "lab_hexapod.toml")
    table1 = GeometricErrors.from_toml(errors_path or sample / "errors" / "paper_table1.toml")
    scenarios = SCENARIOS if scenario == "all" else (scenario,)
    for name in scenarios:
        scenario_setup(name, table1)  # validates the name before any work
    if results_md is not None:
        _read_results_block(Path(results_md))
    study = run_study(robot, table1, scenarios=scenarios, model_kind=model_kind, seed=seed, quick=quick,
                      export_format=export_format, progress=progress)
    return study, write_study(study, out_dir, results_md)
