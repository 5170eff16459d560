"""The paper's prediction experiment (Zhou et al. 2025, section 3, Table 3), reproduced.

Data come from metro's simulator (:func:`kinematics.simulate`), as the paper
generated them through the kinematic model: commanded poses → nominal inverse
kinematics → leg commands → (dynamic scenario: leg gain error, first-order servo lag,
backlash) → forward kinematics of the robot with the Table 1 geometric errors → true
pose; the measured pose adds the paper's uniform ±0.04 mm non-geometric error to x,
y and z, drawn from one seeded stream per trajectory type.  The poses are taken from
the simulator directly, without the photogrammetric measurement, so the noise floor is
exactly that of the paper (0.04/√3 = 0.023 mm RMS per axis) and the noise-free error
is known.

Every model is trained on the 10/30/50 mm runs of one trajectory type (sine in x or
circle in xy) and tested on the 20/40/60 mm runs; scores pool the three position
DOF (mm), as the paper reports a single RMSE/MAE per amplitude.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from metro.core import atomic_path
from metro.kinematics import (
    GeometricErrors,
    NonGeometricEffects,
    StewartPlatform,
    circle_trajectory,
    sample_data_dir,
    simulate,
    sine_trajectory,
)
from metro.models import ModelConfig, ModelError, RunSeries

PAPER_TABLE3 = {  # amplitude mm -> (RMSE, MAE) in mm
    "cnn-gru": {20: (0.0025, 0.0030), 40: (0.0027, 0.0032), 60: (0.0028, 0.0032)},
    "gru": {20: (0.0030, 0.0037), 40: (0.0040, 0.0049), 60: (0.0049, 0.0060)},
}
NOISE_HALF_WIDTH_MM = 0.04
NOISE_STD_MM = NOISE_HALF_WIDTH_MM / np.sqrt(3.0)

# Dynamic scenario (the paper gives no values; plausible laboratory figures):
DYNAMIC_EFFECTS = {"servo_gain_per_s": 30.0, "leg_gain_error": 2e-4, "backlash_mm": 0.05}

# label -> (kind, config overrides); "linear (pose)" is the static regression the
# issue asks for, "linear (pose+vel)" adds the commanded velocities, "quadratic" is
# the recommended model's regression base alone.
MODEL_VARIANTS: dict[str, tuple[str, dict]] = {
    "zero": ("zero", {}),
    "offset": ("offset", {}),
    "linear (pose)": ("linear", {"base_features": "pose"}),
    "linear (pose+vel)": ("linear", {"base_features": "pose+velocity"}),
    "quadratic (pose+vel+pose²)": ("linear", {"base_features": "pose+velocity+quadratic"}),
    "cnn-gru (paper)": ("cnn-gru", {}),
    "gru (paper)": ("gru", {}),
    "recommended": ("recommended", {}),
}
STATIC_BASELINES = ("zero", "offset", "linear (pose)")


def _sample_paths() -> tuple[Path, Path]:
    root = sample_data_dir()
    return root / "robots" / "lab_hexapod.toml", root / "errors" / "paper_table1.toml"


def commanded_trajectory(trajectory: str, amplitude_mm: float, robot: object,
                         frequency_hz: float = 0.1, cycles: int = 10,
                         samples_per_cycle: int = 40) -> object:
    """Build the paper's sine in x or circle in xy about the robot's home pose.

    Parameters
    ----------
    trajectory : str
        ``"sine"`` or ``"circle"``.
    amplitude_mm : float
        Sine amplitude or circle radius.
    robot : kinematics.StewartPlatform
        Centre of the motion: its home pose.
    frequency_hz : float
    cycles, samples_per_cycle : int

    Returns
    -------
    kinematics.Trajectory
    """
    if trajectory == "sine":
        return sine_trajectory("x", amplitude_mm, frequency_hz, cycles, samples_per_cycle, center=robot)
    if trajectory == "circle":
        return circle_trajectory("xy", amplitude_mm, frequency_hz, cycles, samples_per_cycle,
                                 center=robot)
    raise ModelError(f"trajectory {trajectory!r}: expected 'sine' or 'circle'")


def simulate_run(name: str, trajectory: str, amplitude_mm: float, dynamic: bool,
                 rng: np.random.Generator, cycles: int = 10,
                 noise_mm: float = NOISE_HALF_WIDTH_MM) -> RunSeries:
    """One simulated run of the sample robot with the paper's Table 1 errors.

    The robot runs in :func:`kinematics.simulate` (its random error and measurement
    noise off): that is the noise-free truth.  The paper's ±``noise_mm`` uniform
    error on x, y and z is then drawn from ``rng``, so one generator can feed the
    runs of an experiment in turn (:func:`reproduce` does).

    Parameters
    ----------
    name : str
    trajectory : str
        ``"sine"`` or ``"circle"``.
    amplitude_mm : float
    dynamic : bool
        Add :data:`DYNAMIC_EFFECTS` (leg gain error, servo lag, backlash) on the legs.
    rng : numpy.random.Generator
        Draws the ±``noise_mm`` uniform error.
    cycles : int
    noise_mm : float

    Returns
    -------
    RunSeries
        ``error`` = noisy measured − commanded, ``truth_error`` = true − commanded.
    """
    robot_path, errors_path = _sample_paths()
    nominal = StewartPlatform.from_toml(robot_path)
    table1 = GeometricErrors.from_toml(errors_path)
    commanded = commanded_trajectory(trajectory, amplitude_mm, nominal, cycles=cycles)
    effects = NonGeometricEffects(measurement_noise=False, **(DYNAMIC_EFFECTS if dynamic else {}))
    result = simulate(nominal, commanded, errors=table1, effects=effects,
                      trajectory_info={"kind": trajectory, "amplitude_mm": amplitude_mm, "name": name})
    truth_error = result.pose_error()
    noise = np.zeros_like(truth_error)
    noise[:, :3] = rng.uniform(-noise_mm, noise_mm, (len(result.time_s), 3))
    return RunSeries(name, result.time_s, result.commanded, truth_error + noise, truth_error=truth_error)


@dataclass(frozen=True)
class ReproductionRow:
    """One model on one test run: pooled position RMSE/MAE (mm).

    Attributes
    ----------
    scenario, trajectory, model : str
    amplitude_mm : float
    rmse_mm, mae_mm : float
        Against the noisy measured error.
    rmse_truth_mm, mae_truth_mm : float
        Against the noise-free error.
    train_s : float
        Training wall time of the model.
    """

    scenario: str
    trajectory: str
    model: str
    amplitude_mm: float
    rmse_mm: float
    mae_mm: float
    rmse_truth_mm: float
    mae_truth_mm: float
    train_s: float


@dataclass(frozen=True)
class ReproductionResult:
    """All rows of a reproduction run plus its settings.

    Attributes
    ----------
    rows : tuple of ReproductionRow
    settings : dict
    uncorrected : dict
        ``(scenario, trajectory, amplitude) -> (rms, mae)`` of the error itself, mm.
    notes : dict
        ``(scenario, trajectory) -> str``: what the recommended model's validation
        gate decided.
    """

    rows: tuple[ReproductionRow, ...]
    settings: dict
    uncorrected: dict = field(default_factory=dict)
    notes: dict = field(default_factory=dict)

    def score(self, scenario: str, trajectory: str, model: str, amplitude_mm: float) -> ReproductionRow:
        """Look one row up.

        Returns
        -------
        ReproductionRow
        """
        for row in self.rows:
            if (row.scenario, row.trajectory, row.model, row.amplitude_mm) == (
                    scenario, trajectory, model, amplitude_mm):
                return row
        raise KeyError((scenario, trajectory, model, amplitude_mm))

    def to_dict(self) -> dict:
        """JSON-friendly form.

        Returns
        -------
        dict
        """
        return {"settings": self.settings,
                "rows": [row.__dict__ for row in self.rows],
                "uncorrected": [{"scenario": s, "trajectory": t, "amplitude_mm": a, "rms_mm": v[0],
                                 "mae_mm": v[1]} for (s, t, a), v in self.uncorrected.items()],
                "notes": [{"scenario": s, "trajectory": t, "note": v} for (s, t), v in self.notes.items()]}

    def markdown(self) -> str:
        """Tables laid out like the paper's Table 3, one per scenario and trajectory.

        Returns
        -------
        str
        """
        out = []
        keys = sorted({(r.scenario, r.trajectory) for r in self.rows}, key=lambda k: (k[0] != "geometric",
                                                                                      k[1] != "sine"))
        for scenario, trajectory in keys:
            rows = [r for r in self.rows if (r.scenario, r.trajectory) == (scenario, trajectory)]
            amplitudes = sorted({r.amplitude_mm for r in rows})
            models = list(dict.fromkeys(r.model for r in rows))
            out.append(f"#### {scenario} scenario, {trajectory} (test amplitudes "
                       f"{', '.join(f'{a:g}' for a in amplitudes)} mm)")
            out.append("")
            out.append("RMSE / MAE in mm, position DOF pooled. *measured*: against the noisy "
                       "measured error (floor 0.023 / 0.020 mm); *truth*: against the noise-free "
                       "error.")
            out.append("")
            header = "| model | train s |" + "".join(
                f" {a:g} mm RMSE meas. | MAE meas. | RMSE truth | MAE truth |" for a in amplitudes)
            out.append(header)
            out.append("|" + "---|" * (2 + 4 * len(amplitudes)))
            if scenario == "geometric":
                for paper_model, values in PAPER_TABLE3.items():
                    cells = "".join(f" {values[int(a)][0]:.4f} | {values[int(a)][1]:.4f} | – | – |"
                                    if int(a) in values else " – | – | – | – |" for a in amplitudes)
                    out.append(f"| paper {paper_model} (Table 3) | – |{cells}")
            uncorrected = "".join(
                f" {self.uncorrected[(scenario, trajectory, a)][0]:.4f} | "
                f"{self.uncorrected[(scenario, trajectory, a)][1]:.4f} | – | – |" for a in amplitudes)
            out.append(f"| (error itself, uncorrected) | – |{uncorrected}")
            for model in models:
                cells = ""
                train_s = 0.0
                for a in amplitudes:
                    row = self.score(scenario, trajectory, model, a)
                    train_s = row.train_s
                    cells += (f" {row.rmse_mm:.4f} | {row.mae_mm:.4f} | {row.rmse_truth_mm:.5f} | "
                              f"{row.mae_truth_mm:.5f} |")
                out.append(f"| {model} | {train_s:.1f} |{cells}")
            out.append("")
            if (scenario, trajectory) in self.notes:
                out.append(self.notes[(scenario, trajectory)])
                out.append("")
        return "\n".join(out)


def write_reproduction(result: ReproductionResult, out_dir: str | Path) -> list[Path]:
    """Write ``prediction.md`` (the tables) and ``prediction.json`` (every row) atomically.

    Parameters
    ----------
    result : ReproductionResult
    out_dir : str or Path

    Returns
    -------
    list of Path
    """
    out_dir = Path(out_dir)
    paths = [out_dir / "prediction.md", out_dir / "prediction.json"]
    with atomic_path(paths[0]) as tmp:
        tmp.write_text(result.markdown() + "\n", encoding="utf-8")
    with atomic_path(paths[1]) as tmp:
        tmp.write_text(json.dumps(result.to_dict(), indent=2) + "\n", encoding="utf-8")
    return paths


def _pooled(residual: np.ndarray) -> tuple[float, float]:
    position = residual[:, :3]
    return float(np.sqrt(np.mean(position ** 2))), float(np.mean(np.abs(position)))


def _train_and_score(task: dict) -> dict:
    """Train one model variant on the training runs and score it on the test runs (one task).

    A module-level function of plain data, so an executor can run it in a worker process
    or on a Dask worker; the training runs on one intra-op thread (``models.fit_network``).

    Parameters
    ----------
    task : dict
        ``label``, ``epochs``, ``seed``, ``device``, ``train_runs`` and ``test_runs``
        (RunSeries).

    Returns
    -------
    dict
        ``scores``: per test amplitude ``(rmse, mae, rmse_truth, mae_truth)``; ``train_s``;
        ``note``: the recommended model's gate decision, or None.
    """
    from metro.models import evaluate, train

    kind, overrides = MODEL_VARIANTS[task["label"]]
    epochs = task["epochs"]
    config = ModelConfig.for_kind(kind, epochs=epochs, lr_decay_epoch=max(1, int(round(0.8 * epochs))),
                                  device=task["device"], **overrides)
    start = time.perf_counter()
    predictor = train(task["train_runs"], config, seed=task["seed"])
    train_s = time.perf_counter() - start
    result = evaluate(predictor, task["test_runs"])
    note = None
    if kind == "recommended":
        mae = predictor.history.validation_mae_mm_deg
        decision = "kept" if predictor.history.residual_net_kept else "dropped"
        nan = float("nan")
        note = (f"recommended: residual GRU {decision} (validation MAE, position mm / "
                f"orientation deg: regression base {mae.get('base position_mm', nan):.5f} / "
                f"{mae.get('base orientation_deg', nan):.5f}, base + GRU "
                f"{mae.get('base+net position_mm', nan):.5f} / "
                f"{mae.get('base+net orientation_deg', nan):.5f}).")
    scores = []
    for run in task["test_runs"]:
        predicted = result.predictions[run.name]
        scores.append((*_pooled(predicted - run.error), *_pooled(predicted - run.truth_error)))
    return {"scores": scores, "train_s": train_s, "note": note}


def _in_process(fn: Callable[[dict], dict], tasks: Sequence[dict]):
    for index, task in enumerate(tasks):
        yield index, fn(task)


def reproduce(scenarios: Sequence[str] = ("geometric", "dynamic"),
              trajectories: Sequence[str] = ("sine", "circle"),
              models: Sequence[str] = tuple(MODEL_VARIANTS),
              train_amplitudes_mm: Sequence[float] = (10.0, 30.0, 50.0),
              test_amplitudes_mm: Sequence[float] = (20.0, 40.0, 60.0),
              epochs: int = 500, cycles: int = 10, seed: int = 0,
              progress: Callable[[int, int], None] | None = None,
              executor: object | None = None, device: str = "auto") -> ReproductionResult:
    """Simulate, train every model, and score it on the test amplitudes.

    The runs are simulated here, one seeded stream per scenario and trajectory; each
    model's training and scoring is an independent task (the same seed, one intra-op
    thread), so running the tasks in parallel processes gives the rows of the serial
    run (only the recorded training wall times differ).

    Parameters
    ----------
    scenarios : sequence of str
        ``"geometric"`` (Table 1 errors + ±0.04 mm, the paper) and/or ``"dynamic"``
        (plus gain error, servo lag and backlash on the legs).
    trajectories : sequence of str
        ``"sine"`` (x) and/or ``"circle"`` (xy).
    models : sequence of str
        Labels of :data:`MODEL_VARIANTS`.
    train_amplitudes_mm, test_amplitudes_mm : sequence of float
    epochs : int
        Epochs of the networks (the paper: 500; the learning-rate decay stays at 4/5).
    cycles : int
        Cycles per run (the paper: 10).
    seed : int
        Seeds the simulation noise and the networks.
    progress : callable, optional
        Called as ``progress(models_done, models)`` after each model is trained and
        scored (one model per scenario, trajectory and variant).
    executor : object, optional
        Runs the tasks: anything with ``map_unordered(fn, tasks)`` yielding
        ``(index, result or exception)`` as tasks finish (``batch.LocalExecutor``, a
        local process pool, or ``batch.DaskExecutor``).  Default: one after the other
        in this process.
    device : str
        Where the networks train (``auto``: CUDA when available, ``cpu``, ``cuda``).

    Returns
    -------
    ReproductionResult
    """
    unknown = [m for m in models if m not in MODEL_VARIANTS]
    if unknown:
        raise ModelError(f"reproduce: unknown model(s) {', '.join(unknown)}; expected "
                         f"{', '.join(MODEL_VARIANTS)}")
    uncorrected, tasks = {}, []
    for s_index, scenario in enumerate(scenarios):
        if scenario not in ("geometric", "dynamic"):
            raise ModelError(f"scenario {scenario!r}: expected 'geometric' or 'dynamic'")
        for t_index, trajectory in enumerate(trajectories):
            rng = np.random.default_rng([seed, s_index, t_index])
            runs = {a: simulate_run(f"{trajectory}_{a:g}", trajectory, a, scenario == "dynamic", rng,
                                    cycles=cycles)
                    for a in (*train_amplitudes_mm, *test_amplitudes_mm)}
            test_runs = [runs[a] for a in test_amplitudes_mm]
            for a, run in zip(test_amplitudes_mm, test_runs, strict=True):
                uncorrected[(scenario, trajectory, a)] = _pooled(run.error)
            tasks += [{"scenario": scenario, "trajectory": trajectory, "label": label, "epochs": epochs,
                       "seed": seed, "device": device, "train_runs": [runs[a] for a in train_amplitudes_mm],
                       "test_runs": test_runs} for label in models]
    # the networks' trainings are the long tasks: start them first so the workers finish together
    order = sorted(range(len(tasks)), key=lambda i: not ModelConfig.for_kind(
        MODEL_VARIANTS[tasks[i]["label"]][0]).has_network)
    results: list[dict | None] = [None] * len(tasks)
    run_all = executor.map_unordered if executor is not None else _in_process
    for done, (index, result) in enumerate(run_all(_train_and_score, [tasks[i] for i in order]), 1):
        if isinstance(result, BaseException):
            raise result
        results[order[index]] = result
        if progress is not None:
            progress(done, len(tasks))
    rows, notes = [], {}
    for task, result in zip(tasks, results, strict=True):
        key = (task["scenario"], task["trajectory"])
        if result["note"] is not None:
            notes[key] = result["note"]
        for a, scores in zip(test_amplitudes_mm, result["scores"], strict=True):
            rmse_mm, mae_mm, rmse_truth_mm, mae_truth_mm = scores
            rows.append(ReproductionRow(*key, task["label"], float(a), rmse_mm, mae_mm, rmse_truth_mm,
                                        mae_truth_mm, result["train_s"]))
    settings = {"scenarios": list(scenarios), "trajectories": list(trajectories),
                "train_amplitudes_mm": list(train_amplitudes_mm),
                "test_amplitudes_mm": list(test_amplitudes_mm), "epochs": epochs, "cycles": cycles,
                "seed": seed, "noise_half_width_mm": NOISE_HALF_WIDTH_MM,
                "dynamic_effects": DYNAMIC_EFFECTS, "frequency_hz": 0.1, "sample_rate_hz": 4.0,
                "path": "metro.kinematics.simulate (nominal IK -> leg effects -> FK with Table 1 errors), "
                        "poses taken without photogrammetry, + uniform noise on x, y, z"}
    return ReproductionResult(rows=tuple(rows), settings=settings, uncorrected=uncorrected, notes=notes)
