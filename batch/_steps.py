"""The pipeline steps: which library function each one calls.

This module is the only place that touches the other packages' APIs.  Per-run work
(:func:`measure_run`: ingest, pose and pose errors of one run, through the workflow
layer's pure half) is a function of a picklable :class:`MeasureTask`, so it can run in
a worker process or on a Dask worker; it returns a ``workflows.RunMeasurement`` and
writes nothing.  The runner (the only writer) stores it with
``workflows.store_measurements``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from ._exceptions import BatchError, RunStepError
from ._manifest import InstrumentSpec
from ._plan import CalibrationPlan, ModelPlan, PosePlan, ReportPlan
from ._run_spec import RunSpec


@dataclass(frozen=True)
class TargetIds:
    """The base and platform target ids, in layout order (counter-clockwise from +z)."""

    base: tuple[str, ...]
    platform: tuple[str, ...]

    @classmethod
    def from_layout_toml(cls, path: Path) -> TargetIds:
        """Read ``[base] ids`` and ``[platform] ids`` from a target layout TOML.

        Parameters
        ----------
        path : Path

        Returns
        -------
        TargetIds
        """
        from metro import core, kinematics

        try:
            doc = kinematics.parse_toml(core.read_input(path).text())  # (the one read of the layout)
        except FileNotFoundError:
            raise BatchError(f"{path}: no such layout file (layout.file)") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise BatchError(f"{path}: not valid TOML ({exc})") from None
        groups = []
        for group in ("base", "platform"):
            ids = doc.get(group, {}).get("ids") if isinstance(doc.get(group), dict) else None
            if not isinstance(ids, list) or len(ids) < 3 or not all(isinstance(i, str) for i in ids):
                raise BatchError(f"{path}: {group}.ids: expected a list of at least 3 target "
                                    f"id strings")
            groups.append(tuple(ids))
        return cls(base=groups[0], platform=groups[1])


@dataclass(frozen=True)
class MeasureTask:
    """Everything one worker needs to ingest and pose one run (picklable).

    Attributes
    ----------
    run : RunSpec
    target_ids : TargetIds or None
        ``None`` when the campaign has no layout: the pose step cannot run.
    layout : Path or None
        The target layout TOML (checks target groups; assigns ids of uncoded targets).
    robot : Path or None
        Robot description (target-frame to kinematic-frame transforms).
    instrument : InstrumentSpec
    pose : PosePlan
    do_pose : bool
        Derive poses (and errors, when the run has commands) after ingest.
    campaign : Path or None
        The campaign the worker writes the run into itself (its run files in parallel with
        the other workers', the index update under the lock); ``None``: the measurement is
        returned to the caller instead.
    """

    run: RunSpec
    target_ids: TargetIds | None
    layout: Path | None
    robot: Path | None
    instrument: InstrumentSpec
    pose: PosePlan
    do_pose: bool
    campaign: Path | None = None


@dataclass(frozen=True)
class StoredRun:
    """What a worker returns for a run it wrote into the campaign itself: the name and summary.

    Attributes
    ----------
    run : str
    summary : dict
        :func:`measurement_summary` of the stored measurement.
    """

    run: str
    summary: dict[str, Any]


def measurement_summary(measurement: Any) -> dict[str, Any]:
    """Target rows (0 for instrument body poses), frames, flagged frames and mean position error (JSON).

    Parameters
    ----------
    measurement : workflows.RunMeasurement

    Returns
    -------
    dict
    """
    targets = measurement.targets
    out: dict[str, Any] = {"targets_rows": 0 if targets is None else len(targets.data)}
    if measurement.poses is not None:
        flags = np.asarray(measurement.poses.flags)
        out["frames"] = int(flags.shape[0])
        out["flagged"] = int(np.count_nonzero(flags))
    if measurement.errors is not None:
        out["error_mm"] = position_error_mm(measurement.errors.error, measurement.errors.valid)
    return out


def position_error_mm(error: np.ndarray, valid: np.ndarray | None = None) -> float | None:
    """Mean Euclidean position error over the valid frames, mm.

    Parameters
    ----------
    error : numpy.ndarray, shape (F, 6)
        Pose errors (mm, deg); only the x, y, z columns are used.
    valid : numpy.ndarray, shape (F,), bool, optional

    Returns
    -------
    float or None
        ``None`` when no frame is valid.

    Examples
    --------
    >>> import numpy as np
    >>> position_error_mm(np.array([[3.0, 4.0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0]]))
    3.0
    """
    error = np.asarray(error, dtype=float)
    keep = np.all(np.isfinite(error[:, :3]), axis=1)
    if valid is not None:
        keep &= np.asarray(valid, dtype=bool)
    if not keep.any():
        return None
    return float(np.mean(np.linalg.norm(error[keep, :3], axis=1)))


def _instrument_model(spec: InstrumentSpec) -> Any:
    from metro import metrology

    return metrology.InstrumentModel(constant_mm=spec.constant_mm, per_metre_mm=spec.per_metre_mm,
                                     kind=spec.interpretation, name=spec.name)


def _main_flag_reason(poses: Any) -> str:
    """Return the flag reason set on the most frames (why nothing could be posed)."""
    flags = np.asarray(poses.flags, dtype=np.uint64)
    counts = {bit: int(np.count_nonzero(flags & np.uint64(bit))) for bit in poses.flag_reasons}
    if not counts or max(counts.values()) == 0:
        return "no flag recorded"
    bit = max(counts, key=counts.get)
    return f"{poses.flag_reasons[bit]}, {counts[bit]} frames"


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def measure_run(task: MeasureTask) -> Any:
    """Measure one run (:func:`measured_run`) and, with ``task.campaign``, store it from this worker.

    Parameters
    ----------
    task : MeasureTask

    Returns
    -------
    StoredRun or workflows.RunMeasurement
        The stored run's summary (the data stays in the worker), or the measurement.
    """
    measured = measured_run(task)
    if task.campaign is None:
        return measured
    from metro import workflows

    workflows.store_measurements(task.campaign, [measured])  # the typed run, written by this process
    return StoredRun(run=measured.run, summary=measurement_summary(measured))


def measured_run(task: MeasureTask) -> Any:
    """Ingest one run's export files and, when asked, derive its poses and pose errors.

    Pure: reads the run's files, writes nothing. The workflow layer does the work
    (:func:`workflows.read_measurement`, :func:`workflows.pose_measurement`: the pipeline
    and provenance of ``metro ingest --pose``); this adds the run's roles and
    trajectory description and names the failing step.

    Parameters
    ----------
    task : MeasureTask

    Returns
    -------
    workflows.RunMeasurement

    Raises
    ------
    RunStepError
        Any domain error of the readers (step ``ingest``) or the pose chain (``pose``).
    """
    from metro import core, metrology, workflows

    run = task.run
    for key, file in [*(("files", f) for f in run.files), ("commands", run.commands),
                      ("truth", run.truth)]:
        if file is not None and not Path(file).exists():
            raise RunStepError("ingest", f"{key}: no such file {file}")
    attrs = {"roles": ",".join(run.roles), **{f"trajectory_{k}" if k == "kind" else k: v
                                              for k, v in run.trajectory.items()}}
    if run.compensated_from is not None:
        attrs["compensated_from"] = run.compensated_from
        attrs["compensation_method"] = run.compensation_method or ""
    if run.refinement is not None:  # the loop this run is an iteration of
        attrs["refinement_of"] = run.refinement.name
        attrs["refinement_iteration"] = run.refinement.iteration
    try:
        bodies = None if run.platform_body is None else workflows.BodyOptions(
            run.platform_body, run.base_body, align=run.align)
        measured = workflows.read_measurement(
            [str(f) for f in run.files], run.name,
            reading=workflows.ReadOptions.from_mapping(run.format_options, format=run.format),
            files=workflows.RunFiles(commands=run.commands, truth=run.truth, layout=task.layout,
                                     robot=task.robot), attrs=attrs, bodies=bodies)
    except (core.MetroError, OSError) as exc:
        raise RunStepError("ingest", _first_line(exc)) from None
    if bodies is not None:  # the instrument measured the poses: nothing to fit
        if not np.any(measured.poses.valid):
            raise RunStepError("pose", f"no frame of {len(measured.poses)} has a tracked platform body")
        return measured
    if not task.do_pose:
        return measured
    if task.target_ids is None:
        raise RunStepError("pose", "no target layout (layout.file) to pose with")
    plan = task.pose
    options = metrology.PoseOptions(base_ids=task.target_ids.base, platform_ids=task.target_ids.platform,
                                    uncertainty=plan.uncertainty, gate_k=plan.gate_k,
                                    mc_samples=plan.mc_samples, seed=plan.seed, align=run.align,
                                    use_export_sigmas=task.instrument.use_export_sigmas)
    try:
        measured = workflows.pose_measurement(measured, options,
                                              instrument=_instrument_model(task.instrument))
    except (core.MetroError, OSError) as exc:
        raise RunStepError("pose", _first_line(exc)) from None
    if not np.any(measured.poses.valid):
        raise RunStepError("pose", f"no frame of {len(measured.poses)} has a usable pose "
                                   f"({_main_flag_reason(measured.poses)})")
    return measured


# ------------------------------------------------------------- campaign-level steps
def calibrate_robot(campaign_path: Path, run_names: list[str], validate_names: list[str],
                    robot: Path, plan: CalibrationPlan, target: Path) -> str:
    """Identify the 42 geometric parameters, write the calibrated robot, store the result.

    Parameters
    ----------
    campaign_path : Path
    run_names : list of str
        Identification runs (the ``train`` runs).
    validate_names : list of str
        Held-out runs for the validation (empty: none).
    robot : Path
        Nominal robot TOML.
    plan : CalibrationPlan
    target : Path
        Calibrated robot TOML (atomic); the summary goes to ``/calibration/campaign``.

    Returns
    -------
    str
        A one-line description for the step list.
    """
    import dataclasses

    from metro import kinematics, workflows

    known = {f.name for f in dataclasses.fields(kinematics.CalibrationConfig)}
    unknown = sorted(set(plan.options) - known)
    if unknown:
        raise BatchError(f"plan.calibration.options: unknown key(s) {', '.join(unknown)} "
                            f"(known: {', '.join(sorted(known))})")
    outcome = workflows.calibrate_campaign(campaign_path, run_names, robot, validate_runs=validate_names,
                                           config=kinematics.CalibrationConfig(**plan.options))
    outcome.write(target)
    outcome.store(campaign_path, "campaign")
    ident = outcome.result.identifiability
    detail = f"rank {ident.rank}/42, {ident.n_estimated} estimated, from {len(run_names)} run(s)"
    if outcome.validation is not None:
        detail += (f"; held-out position MAE {outcome.validation.before.position_mae_mm:.4g} -> "
                   f"{outcome.validation.after.position_mae_mm:.4g} mm")
    return detail


def train_model(campaign_path: Path, run_names: list[str], plan: ModelPlan, model_path: Path) -> str:
    """Train ``plan.kind`` on the named runs of the campaign and save the checkpoint.

    Parameters
    ----------
    campaign_path : Path
        The campaign HDF5 holding the runs' pose errors.
    run_names : list of str
        Training runs.
    plan : ModelPlan
    model_path : Path
        Checkpoint destination (written atomically by ``models.save_predictor``).

    Returns
    -------
    str
        A one-line description for the step list.
    """
    from metro import metrology

    campaign = metrology.Campaign(campaign_path)
    runs = [campaign.read_run(name) for name in run_names]
    _train_and_save(runs, plan, model_path)
    return f"{plan.kind} on {len(runs)} run(s)"


def _train_and_save(runs: list[Any], plan: ModelPlan, model_path: Path) -> None:
    """Train the plan's model kind (its options and seed) on ``runs`` and save the checkpoint."""
    from metro import models

    config = models.ModelConfig.from_dict({"kind": plan.kind, **plan.options},
                                          source="manifest plan.model")
    models.save_predictor(models.train(runs, config, seed=plan.seed), model_path)


def train_residual_model(campaign_path: Path, run_names: list[str], plan: ModelPlan, robot: Path,
                         calibrated: Path, model_path: Path) -> str:
    """Train ``plan.kind`` on what the calibrated robot leaves of the named runs' errors.

    The model of ``calibrated+residual`` compensation: its targets are the measured pose
    errors minus the error the calibrated kinematic model predicts for the same commands
    (``models.KinematicErrorModel``), so that the two together explain the error.

    Parameters
    ----------
    campaign_path : Path
    run_names : list of str
        Training runs.
    plan : ModelPlan
    robot, calibrated : Path
        Nominal and calibrated robot TOML.
    model_path : Path
        Checkpoint destination (atomic).

    Returns
    -------
    str
        A one-line description for the step list.
    """
    import dataclasses

    from metro import kinematics, metrology, models

    kinematic = models.KinematicErrorModel(kinematics.StewartPlatform.from_toml(robot),
                                           kinematics.StewartPlatform.from_toml(calibrated))
    campaign = metrology.Campaign(campaign_path)
    runs = []
    for name in run_names:
        series = models.RunSeries.from_run_data(campaign.read_run(name))
        explained = kinematic.predict(series.time_s, series.commanded)
        runs.append(dataclasses.replace(
            series, error=series.error - explained,
            truth_error=None if series.truth_error is None else series.truth_error - explained))
    _train_and_save(runs, plan, model_path)
    return f"{plan.kind} on what the calibrated robot leaves, {len(runs)} run(s)"


def evaluate_runs(campaign_path: Path, model_path: Path, run_names: list[str]) -> dict[str, float | None]:
    """Predict the error of the named runs, store the predictions, return the residuals.

    Parameters
    ----------
    campaign_path : Path
    model_path : Path
        Checkpoint from :func:`train_model`.
    run_names : list of str
        Runs not used in training.

    Returns
    -------
    dict of str to (float or None)
        Per run, the mean Euclidean position error left after subtracting the
        predicted error (mm), over the valid frames.
    """
    from metro import core, metrology, models

    campaign = metrology.Campaign(campaign_path)
    predictor = models.load_predictor(model_path)
    runs = [campaign.read_run(name) for name in run_names]
    result = models.evaluate(predictor, runs)
    model_sha256 = core.file_sha256(model_path)
    residual: dict[str, float | None] = {}
    for run in runs:
        predicted = result.predictions[run.name]
        campaign.write_predictions(run.name, predictor.kind, predicted,
                                   attrs={"model_sha256": model_sha256, "model_kind": predictor.kind})
        residual[run.name] = position_error_mm(run.errors.error - predicted, run.errors.valid)
    return residual


def compensate_run(campaign_path: Path, model_path: Path, run_name: str, commands: Path, method: str,
                   options: dict[str, Any], robot: Path | None, target: Path,
                   calibrated: Path | None = None) -> dict[str, Any]:
    """Compensate one run's commanded (desired) trajectory with the trained model.

    Writes the compensated command CSV to ``target`` (atomically) and stores it with
    its predicted residual under ``/compensation/<run>/<method>`` in the campaign.

    Parameters
    ----------
    campaign_path : Path
    model_path : Path
        The trained model (for ``calibrated+residual``: the residual model of
        :func:`train_residual_model`; unused by ``calibrated``).
    run_name : str
    commands : Path
        The run's commanded trajectory CSV, taken as the desired trajectory.
    method : str
        ``dual-loop``, ``iterative`` ... (``models.compensate``).
    options : dict
        ``models.CompensationConfig`` fields (``dual_loop_form``, ``tolerance`` ...).
    robot : Path or None
        Nominal robot: stroke check and leg-length columns.
    target : Path
        Output CSV.
    calibrated : Path or None
        Calibrated robot TOML (the ``calibrate`` step), for ``method = "calibrated"``.

    Returns
    -------
    dict
        The compensator's JSON summary.
    """
    import dataclasses

    from metro import core, kinematics, metrology, models

    known = {f.name for f in dataclasses.fields(models.CompensationConfig)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise BatchError(f"plan.compensation.options: unknown key(s) {', '.join(unknown)} "
                            f"(known: {', '.join(sorted(known))})")
    desired = kinematics.Trajectory.from_csv(commands)
    nominal = kinematics.StewartPlatform.from_toml(robot) if robot else None
    config = models.CompensationConfig(**options)
    if method in ("calibrated", "calibrated+residual"):
        if calibrated is None:
            raise BatchError(f"method {method}: needs the calibrate step ([plan.calibration])")
        model = models.load_predictor(model_path) if method == "calibrated+residual" else None
        result = models.compensate(method, desired.time_s, desired.poses, robot=nominal,
                                   calibrated=kinematics.StewartPlatform.from_toml(calibrated),
                                   model=model, config=config)
    else:
        result = models.compensate(method, desired.time_s, desired.poses,
                                   model=models.load_predictor(model_path), robot=nominal, config=config)
    result.write_csv(target)
    summary = result.summary()
    datasets = {"time_s": (result.time_s, "s"), "commanded": (result.commanded, core.POSE_UNIT_ATTR),
                "predicted_error": (result.predicted_error, core.POSE_UNIT_ATTR),
                "residual": (result.residual, core.POSE_UNIT_ATTR)}
    source = calibrated if method == "calibrated" else model_path  # calibrated+residual: its residual model
    metrology.Campaign(campaign_path).write_group(
        f"/compensation/{run_name}/{method}", datasets,
        attrs={"summary": summary, "model_sha256": core.file_sha256(source)})
    return summary




def build_reports(campaign_path: Path, stem: Path, plan: ReportPlan, model_path: Path | None,
                  run_names: list[str]) -> list[Path]:
    """Build the campaign report once and render it to ``stem.html`` / ``stem.pdf`` (and ``stem.dcc.xml``).

    Parameters
    ----------
    campaign_path : Path
    stem : Path
        Output path without suffix.
    plan : ReportPlan
    model_path : Path or None
        The trained model, when there is one (its history and comparison go in).
    run_names : list of str
        Runs to include (the failed ones are left out).

    Returns
    -------
    list of Path
        The files written (each atomically).
    """
    from metro import reports

    report = reports.build_report(campaign_path, runs=run_names, model=model_path, title=plan.title)
    return [Path(p) for p in reports.write_report(report, stem, formats=list(plan.formats))]
