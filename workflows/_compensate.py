"""Compensate a desired trajectory file: read it, call :func:`models.compensate`, write the command."""

from __future__ import annotations

from pathlib import Path

from metro import models
from metro.kinematics import StewartPlatform, Trajectory
from metro.models import (
    CompensationConfig,
    CompensationError,
    CompensationResult,
    check_within_stroke,
    compensate,
)


def compensate_files(model_or_robot: str | Path, trajectory_path: str | Path, method: str,
                     output: str | Path, robot_path: str | Path | None = None,
                     residual_model: str | Path | None = None,
                     config: CompensationConfig | None = None,
                     summary_path: str | Path | None = None, device: str = "cpu") -> CompensationResult:
    """Compensate a desired trajectory CSV and write the commanded CSV (the CLI's work).

    Parameters
    ----------
    model_or_robot : str or Path
        A model checkpoint (``.pt``, any kind) or a calibrated robot TOML.
    trajectory_path : str or Path
        Desired trajectory CSV.
    method : str
        One of :data:`COMPENSATION_METHODS`.
    output : str or Path
        Commanded trajectory CSV (written only when everything succeeded).
    robot_path : str or Path, optional
        Nominal robot TOML: stroke checks and ``l1_mm ... l6_mm`` columns.
    residual_model : str or Path, optional
        Residual predictor for ``calibrated+residual``.
    config : CompensationConfig, optional
    summary_path : str or Path, optional
        JSON summary.
    device : str
        Where a model's network predicts (``cpu``, ``cuda``, ``auto``).

    Returns
    -------
    CompensationResult
    """
    source = Path(model_or_robot)
    trajectory = Trajectory.from_csv(trajectory_path)
    robot = StewartPlatform.from_toml(robot_path) if robot_path is not None else None
    model = calibrated = None
    if source.suffix.lower() == ".toml":
        calibrated = StewartPlatform.from_toml(source)
        if method == "dual-loop":
            raise CompensationError(f"{source}: dual-loop needs a learned error model, not a robot file")
    else:
        if method in ("calibrated", "calibrated+residual"):
            raise CompensationError(f"{source}: method {method} needs a calibrated robot TOML as "
                                    f"MODEL_OR_ROBOT")
        model = models.load_predictor(source, device=device)
    if residual_model is not None:
        if method != "calibrated+residual":
            raise CompensationError(f"{residual_model}: a residual model is only used by the method "
                                    "calibrated+residual")
        model = models.load_predictor(residual_model, device=device)
    if calibrated is not None and robot is None:
        raise CompensationError(f"{source}: a calibrated robot needs the nominal robot TOML too")
    if robot is not None:
        check_within_stroke(robot, trajectory.poses, str(trajectory_path), first_line=2)
    result = compensate(method, trajectory.time_s, trajectory.poses, model=model, robot=robot,
                        calibrated=calibrated, config=config)
    result.write_csv(output)
    if summary_path is not None:
        result.write_summary(summary_path)
    return result
