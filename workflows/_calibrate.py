"""Calibrate a robot from campaign runs: collect the poses, identify, validate, store.

"Read files, call the maths, write once": the identification itself is
:func:`kinematics.calibrate`; this module reads the runs through
:class:`metrology.Campaign` and writes the calibrated robot, its summary and the
``/calibration/<name>`` group.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomllib

from metro import kinematics, metrology
from metro.core import POSE_COLUMNS, MetroError, atomic_path
from metro.kinematics import CalibrationError, StewartPlatform
from metro.models import CompensationError


@dataclass(frozen=True)
class CalibrationData:
    """Calibration input gathered from measured runs.

    Attributes
    ----------
    measured : numpy.ndarray, shape (N, 6)
        Measured poses (kinematic frames).
    commanded : numpy.ndarray, shape (N, 6)
        Commanded poses at the same instants.
    commanded_lengths_mm : numpy.ndarray, shape (N, 6)
        ``command_lengths(robot, commanded)``.
    covariance : numpy.ndarray or None, shape (N, 6, 6)
        Pose covariances, when every run has them.
    runs : tuple of str
    """

    measured: np.ndarray
    commanded: np.ndarray
    commanded_lengths_mm: np.ndarray
    covariance: np.ndarray | None
    runs: tuple[str, ...]


def calibration_data(robot: StewartPlatform, runs: list) -> CalibrationData:
    """Collect valid measured/commanded pairs (and covariances) from campaign runs.

    Parameters
    ----------
    robot : StewartPlatform
        The controller's nominal robot (turns commanded poses into leg commands).
    runs : list of metrology.RunData
        Runs with an ``errors`` part (and ``poses`` for the covariance).

    Returns
    -------
    CalibrationData
    """
    measured, commanded, covariance = [], [], []
    have_cov = True
    for run in runs:
        errors = getattr(run, "errors", None)
        if errors is None:
            raise CalibrationError(f"run {run.name}: has no errors part (derive its poses first)")
        valid = np.asarray(errors.valid, dtype=bool) & np.all(np.isfinite(errors.measured), axis=1)
        valid &= np.all(np.isfinite(errors.commanded), axis=1)
        if not valid.any():
            raise CalibrationError(f"run {run.name}: no valid measured pose")
        measured.append(np.asarray(errors.measured)[valid])
        commanded.append(np.asarray(errors.commanded)[valid])
        poses = getattr(run, "poses", None)
        cov = None if poses is None else poses.covariance
        if cov is not None and cov.shape[0] == valid.shape[0]:
            covariance.append(np.asarray(cov)[valid])
        else:
            have_cov = False
    commanded_all = np.concatenate(commanded)
    lengths = _commanded_lengths(robot, commanded_all)
    return CalibrationData(measured=np.concatenate(measured), commanded=commanded_all,
                           commanded_lengths_mm=lengths,
                           covariance=np.concatenate(covariance) if have_cov else None,
                           runs=tuple(run.name for run in runs))


def _commanded_lengths(robot: StewartPlatform, commanded: np.ndarray) -> np.ndarray:
    """Leg lengths the controller commanded; refuse poses outside the robot's stroke."""
    lengths = kinematics.command_lengths(robot, commanded)
    geometric = lengths + np.asarray(robot.length_offset_mm, dtype=float).reshape(6)
    outside = (geometric < robot.min_length_mm - 1.0) | (geometric > robot.max_length_mm + 1.0)
    if outside.any():
        row, leg = (int(v) for v in np.argwhere(outside)[0])
        raise CalibrationError(
            f"robot {robot.name!r} does not match the campaign: commanded pose {row} needs leg "
            f"{leg + 1} = {geometric[row, leg]:.1f} mm, outside its stroke "
            f"[{robot.min_length_mm[leg]:g}, {robot.max_length_mm[leg]:g}] mm")
    return lengths


@dataclass(frozen=True)
class PositionData:
    """Position-only calibration input: one point's measured positions and the commands.

    Attributes
    ----------
    positions : numpy.ndarray, shape (N, 3)
        Measured positions of the run's single target (robot base frame, mm).
    commanded : numpy.ndarray, shape (N, 6)
        Commanded poses at the measurement times (shared clock).
    commanded_lengths_mm : numpy.ndarray, shape (N, 6)
    covariance : numpy.ndarray or None, shape (N, 3, 3)
        From the export's per-axis sigmas, when every run has them.
    runs : tuple of str
    target_ids : tuple of str
        The measured point of each run.
    """

    positions: np.ndarray
    commanded: np.ndarray
    commanded_lengths_mm: np.ndarray
    covariance: np.ndarray | None
    runs: tuple[str, ...]
    target_ids: tuple[str, ...]


def position_data(robot: StewartPlatform, runs: list) -> PositionData:
    """Collect one point's measured positions and the commanded poses from campaign runs.

    Each run must hold ``targets`` of exactly one target (e.g. an ingested 3-DoF
    tracker export with one SMR) and ``commands``; the commands are interpolated at
    the measurement times (shared clock).

    Parameters
    ----------
    robot : StewartPlatform
    runs : list of metrology.RunData

    Returns
    -------
    PositionData
    """
    positions, commanded, covariance, ids = [], [], [], []
    have_cov = True
    for run in runs:
        table, commands = getattr(run, "targets", None), getattr(run, "commands", None)
        if table is None or commands is None:
            missing = "targets" if table is None else "commands"
            raise CalibrationError(f"run {run.name}: has no {missing} (position-only calibration needs the "
                                   f"measured positions of one target and the commands)")
        names = table.target_ids
        if len(names) != 1:
            raise CalibrationError(f"run {run.name}: position-only calibration needs the positions of one "
                                   f"point; the run holds {len(names)} targets ({', '.join(names[:5])}"
                                   f"{', ...' if len(names) > 5 else ''})")
        frame = table.data
        xyz = frame[["x_mm", "y_mm", "z_mm"]].to_numpy(dtype=float)
        sigma = frame[["sigma_x_mm", "sigma_y_mm", "sigma_z_mm"]].to_numpy(dtype=float)
        at = metrology.commanded_at(commands, frame["time_s"].to_numpy(dtype=float))
        valid = np.isfinite(xyz).all(axis=1) & np.isfinite(at).all(axis=1)
        if not valid.any():
            raise CalibrationError(f"run {run.name}: no measured position inside the commanded span")
        positions.append(xyz[valid])
        commanded.append(at[valid])
        ids.append(names[0])
        if np.isfinite(sigma[valid]).all() and (sigma[valid] > 0).all():
            covariance.append(np.einsum("ni,ij->nij", sigma[valid] ** 2, np.eye(3)))
        else:
            have_cov = False
    commanded_all = np.concatenate(commanded)
    return PositionData(positions=np.concatenate(positions), commanded=commanded_all,
                        commanded_lengths_mm=_commanded_lengths(robot, commanded_all),
                        covariance=np.concatenate(covariance) if have_cov else None,
                        runs=tuple(run.name for run in runs), target_ids=tuple(ids))


@dataclass(frozen=True)
class CampaignCalibration:
    """Outcome of :func:`calibrate_campaign`.

    Attributes
    ----------
    result : kinematics.CalibrationResult
    validation : kinematics.CalibrationValidation or None
        Held-out runs, when given.
    suggestion : kinematics.PoseSuggestion or None
    runs, validation_runs : tuple of str
    """

    result: object
    validation: object | None
    suggestion: object | None
    runs: tuple[str, ...]
    validation_runs: tuple[str, ...]

    def summary(self) -> dict:
        """JSON-serialisable summary (calibration, validation, suggested poses)."""
        out = self.result.summary()
        out["runs"] = list(self.runs)
        out["validation_runs"] = list(self.validation_runs)
        out["validation"] = None if self.validation is None else self.validation.as_dict()
        if self.suggestion is not None:
            s = self.suggestion
            out["suggested_poses"] = {
                "criterion": s.criterion, "columns": list(POSE_COLUMNS), "poses": s.poses.tolist(),
                "min_singular_before": s.min_singular_before, "min_singular_after": s.min_singular_after,
                "condition_before": s.condition_before, "condition_after": s.condition_after}
        return out

    def write(self, robot_toml: str | Path, summary_json: str | Path | None = None) -> None:
        """Write the calibrated robot TOML and (optionally) the JSON summary, atomically."""
        if summary_json is not None:
            with atomic_path(summary_json) as tmp:
                tmp.write_text(json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")
        self.result.write(robot_toml)

    def store(self, campaign_path: str | Path, name: str) -> str:
        """Store the calibration in the campaign under ``/calibration/<name>``.

        Datasets ``parameters_mm``, ``standard_uncertainty_mm`` (NaN: not
        identifiable), ``identifiable``, ``estimated`` (False: fixed at nominal),
        ``singular_values``, ``length_offset_mm`` (and ``smr_offset_mm`` for a
        position-only calibration); attributes ``summary`` (:meth:`summary`, JSON:
        its ``warnings`` list holds one line per caveat — not converged, parameters
        fixed at nominal, ill-conditioned) and ``robot_toml``.

        Parameters
        ----------
        campaign_path : str or Path
        name : str
            Group name (no '/').

        Returns
        -------
        str
            The group path.
        """
        if not name or "/" in name:
            raise CompensationError(f"calibration name: expected a group name without '/', got {name!r}")
        result = self.result
        group = f"/calibration/{name}"
        datasets = {
            "parameters_mm": (result.parameters, "mm"),
            "standard_uncertainty_mm": (result.standard_uncertainty, "mm"),
            "identifiable": (result.identifiability.identifiable, "1"),
            "estimated": (result.identifiability.estimated, "1"),
            "singular_values": (result.identifiability.singular_values, "1"),
            "length_offset_mm": (result.robot.length_offset_mm, "mm"),
        }
        if result.smr_offset_mm is not None:
            datasets["smr_offset_mm"] = (result.smr_offset_mm, "mm")
        metrology.Campaign(campaign_path).write_group(
            group, datasets, attrs={"summary": self.summary(), "robot_toml": result.robot.to_toml()})
        return group


def _robot_matches_campaign(robot: StewartPlatform, robot_path: Path, metadata: dict,
                            campaign_path: Path) -> None:
    stored = metadata.get("robot_toml")
    if not stored:
        return
    try:
        reference = StewartPlatform.from_dict(tomllib.loads(str(stored)))
    except (tomllib.TOMLDecodeError, MetroError) as exc:
        raise CompensationError(f"{campaign_path}: /metadata robot_toml is not a readable robot "
                                f"({exc})") from None
    for field_name in ("base_joints_mm", "platform_joints_mm"):
        if not np.allclose(getattr(reference, field_name), getattr(robot, field_name), atol=1e-6):
            worst = float(np.max(np.abs(getattr(reference, field_name) - getattr(robot, field_name))))
            raise CompensationError(
                f"{robot_path}: does not match the robot of {campaign_path} (/metadata robot_toml): "
                f"{field_name} differs by up to {worst:.3g} mm")


def calibrate_campaign(campaign_path: str | Path, runs: list[str], robot_path: str | Path,
                       validate_runs: list[str] | None = None, config: object | None = None,
                       suggest: int = 0, seed: int = 0, positions: bool = False) -> CampaignCalibration:
    """Calibrate the robot from campaign runs and validate on held-out runs.

    Parameters
    ----------
    campaign_path : str or Path
        Campaign HDF5 file.
    runs : list of str
        Runs used for the identification.
    robot_path : str or Path
        Nominal robot TOML (the controller's model).
    validate_runs : list of str, optional
        Held-out runs: pose error before/after calibration.
    config : kinematics.CalibrationConfig, optional
    suggest : int
        Number of extra poses to suggest (greedy D-optimal over reachable candidates).
    seed : int
        Seeds the candidate poses of the suggestion.
    positions : bool
        Position-only: calibrate from the measured positions of each run's single
        target (a 3-DoF tracker's SMR, robot base frame) and identify its offset on
        the platform (:func:`kinematics.calibrate_positions`).

    Returns
    -------
    CampaignCalibration
    """
    campaign_path, robot_path = Path(campaign_path), Path(robot_path)
    robot = StewartPlatform.from_toml(robot_path)
    campaign = metrology.Campaign(campaign_path)
    available = campaign.run_names()
    validate_runs = list(validate_runs or [])
    for name in [*runs, *validate_runs]:
        if name not in available:
            raise CompensationError(f"{campaign_path}: no run {name!r} (runs: {', '.join(available)})")
    if not runs:
        raise CompensationError(f"{campaign_path}: calibration needs at least one run")
    overlap = sorted(set(runs) & set(validate_runs))
    if overlap:
        raise CompensationError(f"validation runs {', '.join(overlap)}: also used for calibration")
    _robot_matches_campaign(robot, robot_path, campaign.metadata(), campaign_path)
    if positions and suggest > 0:
        raise CompensationError("suggested poses: not available for a position-only calibration")
    if positions:
        pdata = position_data(robot, [campaign.read_run(n) for n in runs])
        result = kinematics.calibrate_positions(robot, pdata.positions, pdata.commanded_lengths_mm,
                                                pdata.covariance, config, commanded_poses=pdata.commanded)
    else:
        data = calibration_data(robot, [campaign.read_run(n) for n in runs])
        result = kinematics.calibrate(robot, data.measured, data.commanded_lengths_mm, data.covariance,
                                      config)
    if result.rms_residual_before_mm > 50.0:
        what = "leg" if result.measurement == "pose" else "position"
        raise CompensationError(f"{robot_path}: does not match the campaign: RMS {what} residual "
                                f"{result.rms_residual_before_mm:.1f} mm at the nominal geometry")
    validation = None
    if validate_runs and positions:
        held_p = position_data(robot, [campaign.read_run(n) for n in validate_runs])
        validation = kinematics.validate_positions(result, held_p.commanded, held_p.positions)
    elif validate_runs:
        held = calibration_data(robot, [campaign.read_run(n) for n in validate_runs])
        validation = kinematics.validate_calibration(robot, result.robot, held.commanded, held.measured)
    suggestion = None
    if suggest > 0:
        candidates = kinematics.sample_reachable_poses(robot, max(20 * suggest, 500),
                                                       np.random.default_rng(seed))
        sigma = None
        if data.covariance is not None:
            sigma = np.sqrt(np.median(np.diagonal(data.covariance, axis1=1, axis2=2), axis=0))
        suggestion = kinematics.suggest_poses(robot, data.commanded, candidates, suggest, pose_sigma=sigma)
    return CampaignCalibration(result=result, validation=validation, suggestion=suggestion,
                               runs=tuple(runs), validation_runs=tuple(validate_runs))
