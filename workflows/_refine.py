"""``metro refine``: the next command of an iterative-learning loop, from a measured campaign run.

Reads the run (its executed ``commands`` and measured ``poses``/``errors``) through
:class:`metrology.Campaign`, the desired trajectory CSV, computes the next command
with :func:`models.refine_command` and writes, once everything succeeded:

1. ``NEXT.csv``: ``time_s, x_mm ... gamma_deg`` (+ ``l1_mm ... l6_mm`` with a robot),
   with ``#`` header lines naming the lineage (read back by every trajectory reader);
2. ``NEXT.lineage.json``: the same lineage and the iteration summary;
3. ``/refinement/<desired>/iteration_<k>`` in the campaign (``Campaign.write_group``):
   the registered command, the measured error and the lineage attributes
   (``metrology.refinement_history`` reads them back).

Iteration numbers: the desired trajectory is iteration 0.  The iteration a run
executed comes from its ``refinement_iteration`` attribute (declared by a campaign
manifest) or, failing that, from matching its commands against the commands
registered for the same desired trajectory; a run whose commands are neither
counts as iteration 0 (noted in the result).
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import tomllib

from metro import metrology, models
from metro.core import POSE_COLUMNS, MetroError, atomic_path, software_version, utc_timestamp
from metro.kinematics import StewartPlatform, Trajectory
from metro.metrology import Campaign, RunData
from metro.models import ErrorStats, RefineError, RefinementResult

_NAME = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class RefineRunResult:
    """Outcome of :func:`refine_run`.

    Attributes
    ----------
    result : models.RefinementResult
    run : str
    desired_name : str
    executed_iteration : int
    output : Path
    lineage_path : Path
    group : str or None
        Campaign group the command was registered under (None: not registered).
    lineage : dict
    """

    result: object
    run: str
    desired_name: str
    executed_iteration: int
    output: Path
    lineage_path: Path
    group: str | None
    lineage: dict


def desired_name(path: str | os.PathLike[str]) -> str:
    """Group name of a desired trajectory file: its stem, other characters as ``_``."""
    name = _NAME.sub("_", Path(path).stem).strip("_.") or "desired"
    return name


def _on_time_base(time_s: np.ndarray, frame_time_s: np.ndarray, values: np.ndarray,
                  valid: np.ndarray) -> np.ndarray:
    """Measured poses at the desired samples (linear interpolation; NaN without a frame near)."""
    out = np.full((time_s.size, 6), np.nan)
    ok = valid & np.all(np.isfinite(values), axis=1)
    if ok.sum() < 2:
        return out
    ft, fv = frame_time_s[ok], values[ok]
    order = np.argsort(ft)
    ft, fv = ft[order], fv[order]
    step = float(np.median(np.diff(time_s))) if time_s.size > 1 else 1.0
    index = np.clip(np.searchsorted(ft, time_s), 1, ft.size - 1)
    gap = np.minimum(np.abs(ft[index] - time_s), np.abs(ft[index - 1] - time_s))
    near = gap <= 0.5 * step + 1e-9
    inside = (time_s >= ft[0] - 1e-9) & (time_s <= ft[-1] + 1e-9)
    for j in range(6):  # six DOF columns, each vectorised over samples
        out[:, j] = np.interp(time_s, ft, fv[:, j])
    out[~(near & inside)] = np.nan
    return out


def _noise_floor_mm(poses: object, valid: np.ndarray) -> float | None:
    cov = getattr(poses, "covariance", None)
    if cov is None:
        return None
    pos = np.trace(np.asarray(cov)[:, :3, :3], axis1=1, axis2=2)
    pos = pos[valid & np.isfinite(pos)]
    return float(math.sqrt(pos.mean())) if pos.size else None


def _previous_records(camp: object, name: str, desired_sha256: str | None = None) -> dict[int, dict]:
    """Return the registered iterations of one desired trajectory: iteration -> {commanded, attrs}."""
    out: dict[int, dict] = {}
    for step in metrology.refinement_history(camp).get(name, []):
        group = camp.read_group(f"{metrology.REFINEMENT_GROUP}/{name}/iteration_{step.next_iteration}")
        stored = group.attrs.get("desired_sha256")
        if desired_sha256 is not None and stored and stored != desired_sha256:
            raise models.RefineError(
                f"{camp.path}: refinement {name!r} was registered for another desired trajectory "
                f"({group.attrs.get('desired_file')}); name this loop differently "
                "(another desired file name)")
        out[step.next_iteration] = {"commanded": group.datasets["commanded"], "attrs": group.attrs,
                                    "time_s": group.datasets["time_s"]}
    return out


def _executed_iteration(run_data: object, commands: Trajectory, desired: Trajectory,
                        records: dict[int, dict], name: str, notes: list[str]) -> int:
    declared = run_data.attrs.get("refinement_iteration")
    if declared is not None:
        declared_of = run_data.attrs.get("refinement_of")
        if declared_of not in (None, "", name):
            notes.append(f"run declares iteration {declared} of {declared_of!r}, refined here as {name!r}")
        return int(declared)
    for k, rec in sorted(records.items(), reverse=True):
        if rec["commanded"].shape == commands.poses.shape and np.allclose(
                rec["commanded"], commands.poses, rtol=0.0, atol=1e-5):
            return k
    if np.allclose(commands.poses, desired.poses, rtol=0.0, atol=1e-5):
        return 0
    notes.append("the executed command is neither the desired trajectory nor a registered refinement: "
                 "counted as iteration 0")
    return 0


def _write_command_csv(path: Path, result: object, header: list[str]) -> None:
    import pandas as pd

    table = pd.DataFrame(np.column_stack([result.time_s, result.commanded]),
                         columns=["time_s", *POSE_COLUMNS])
    if result.leg_lengths_mm is not None:
        for i in range(6):
            table[f"l{i + 1}_mm"] = result.leg_lengths_mm[:, i]
    body = table.to_csv(index=False, float_format="%.9g", lineterminator="\n")
    with atomic_path(path) as tmp:
        tmp.write_text("".join(f"# {line}\n" for line in header) + body, encoding="utf-8")


def refine_run(campaign: str | os.PathLike[str], run: str, desired_csv: str | os.PathLike[str],
               output: str | os.PathLike[str], *, gain: float = 1.0,
               robot: str | os.PathLike[str] | None = None, config: object | None = None,
               register: bool = True, name: str | None = None) -> RefineRunResult:
    """Compute and write the next command of a refinement loop from a measured run.

    Parameters
    ----------
    campaign : str or Path
        Campaign HDF5 holding ``run`` (commands and poses).
    run : str
        The run that executed the current command.
    desired_csv : str or Path
        The desired trajectory (``time_s, x_mm ... gamma_deg``), the run's time base.
    output : str or Path
        Next command CSV; the lineage JSON goes beside it (``<stem>.lineage.json``).
    gain : float
        Learning gain (ignored when ``config`` is given).
    robot : str or Path, optional
        Nominal robot TOML: stroke check and leg columns.  Without it, the robot
        stored in the campaign (when any) still checks the stroke.
    config : models.RefineConfig, optional
    register : bool
        Register the command under ``/refinement/<desired>/iteration_<k>``.
    name : str, optional
        Name of the loop (the group under ``/refinement``); default
        :func:`desired_name` of ``desired_csv``.

    Returns
    -------
    RefineRunResult
    """
    campaign, desired_csv, output = Path(campaign), Path(desired_csv), Path(output)
    camp = metrology.Campaign(campaign)
    data = _source_run(camp, campaign, run)
    desired = Trajectory.from_csv(desired_csv)
    models.check_time_base(desired.time_s, data.commands.time_s, str(desired_csv), f"{campaign}: run {run!r}")
    config = config or models.RefineConfig(gain=gain)

    nominal = stored_note = None
    if robot is not None:
        nominal = StewartPlatform.from_toml(robot)
    stroke_robot = nominal
    if stroke_robot is None and camp.metadata().get("robot_toml"):
        try:
            stroke_robot = StewartPlatform.from_dict(tomllib.loads(str(camp.metadata()["robot_toml"])))
            stored_note = "stroke checked against the robot stored in the campaign"
        except (tomllib.TOMLDecodeError, MetroError):
            stroke_robot = None
    if stroke_robot is not None:
        stroke_robot.check_reachable(desired.poses, str(desired_csv), row_word="line", row_offset=2)

    measured = _measured_on_time_base(desired.time_s, data)
    floor = _noise_floor_mm(data.poses, data.poses.valid)

    name = (_NAME.sub("_", name).strip("_.") or "desired") if name else desired_name(desired_csv)
    records = _previous_records(camp, name, models.pose_fingerprint(desired.time_s, desired.poses))
    notes: list[str] = []
    executed_iteration = _executed_iteration(data, data.commands, desired, records, name, notes)
    previous = _previous_stats(records.get(executed_iteration))
    result = models.refine_command(desired.time_s, desired.poses, data.commands.poses, measured,
                                   iteration=executed_iteration + 1, config=config, previous=previous,
                                   noise_floor_mm=floor, robot=stroke_robot)
    if nominal is None and result.leg_lengths_mm is not None:
        result = replace(result, leg_lengths_mm=None)  # leg columns only for the robot asked for
    if data.errors is not None and data.errors.alignment == "xcorr":
        notes.append(f"the run's clock offset ({data.errors.offset_s:.6g} s) was estimated by cross-"
                     "correlation, which absorbs real lag: that lag is not learned")
    result.notes.extend(notes + ([stored_note] if stored_note else []))

    lineage = {
        "schema": "metro-refinement", "desired": name, "desired_file": str(desired_csv),
        "desired_sha256": models.pose_fingerprint(desired.time_s, desired.poses),
        "iteration": result.iteration, "source_run": run, "source_iteration": executed_iteration,
        "source_campaign": str(campaign),
        "source_command_sha256": models.pose_fingerprint(data.commands.time_s, data.commands.poses),
        "command_sha256": models.pose_fingerprint(result.time_s, result.commanded),
        "status": result.status, "diverging": result.diverging,
        "created_utc": utc_timestamp(), "software_version": software_version(),
        "summary": result.summary()}
    lineage_path = output.with_name(f"{output.stem}.lineage.json")
    _write_command_csv(output, result, _command_header(result, lineage, desired_csv, campaign, lineage_path))
    with atomic_path(lineage_path) as tmp:
        tmp.write_text(json.dumps(lineage, indent=2, default=float) + "\n", encoding="utf-8")
    group = None
    if register:
        group = f"{metrology.REFINEMENT_GROUP}/{name}/iteration_{result.iteration}"
        attrs = {k: v for k, v in lineage.items() if k not in ("schema",)}
        camp.write_group(group, {"time_s": (result.time_s, "s"),
                                 "commanded": (result.commanded, metrology.POSE_UNIT),
                                 "error": (result.error, metrology.POSE_UNIT)}, attrs=attrs)
    return RefineRunResult(result=result, run=run, desired_name=name, executed_iteration=executed_iteration,
                           output=output, lineage_path=lineage_path, group=group, lineage=lineage)


def _previous_stats(record: dict | None) -> ErrorStats | None:
    """Return the measured error a registered command's record summarises (``None``: no record)."""
    measured_before = None if record is None else (record["attrs"].get("summary") or {}).get("measured")
    if not measured_before:
        return None
    return ErrorStats(
        rms_position_mm=float(measured_before["rms_position_mm"]),
        mean_position_mm=float(measured_before["mean_position_mm"]),
        max_position_mm=float(measured_before["max_position_mm"]),
        rms_dof=np.array([measured_before["rms_dof"][c] for c in POSE_COLUMNS]),
        valid_samples=int(measured_before["valid_samples"]),
        noise_floor_mm=measured_before.get("noise_floor_mm"),
        repeatable_rms_mm=measured_before.get("repeatable_rms_mm"))


def _command_header(result: RefinementResult, lineage: dict, desired_csv: Path, campaign: Path,
                    lineage_path: Path) -> list[str]:
    """Return the comment lines the next command CSV opens with: what it is, whence, its lineage file."""
    return [f"metro refine: iteration {result.iteration} of {lineage['desired']} ({desired_csv.name})",
            f"computed from run {lineage['source_run']} of {campaign.name}, which executed iteration "
            f"{lineage['source_iteration']} (command sha256 {lineage['source_command_sha256'][:16]})",
            f"measured error of that run: RMS {result.stats.rms_position_mm:.4f} mm position, "
            f"status {result.status}; gain {result.config.gain:g}",
            f"lineage: {lineage_path.name}"]


def _source_run(camp: Campaign, campaign: Path, run: str) -> RunData:
    """Return the run's poses, commands and errors; refuse a run that lacks them."""
    if not camp.has_run(run):
        runs = ', '.join(camp.run_names()) or 'none'
        raise RefineError(f"{campaign}: no run {run!r} (runs: {runs})")
    data = camp.read_run(run, parts=("poses", "commands", "errors"))
    if data.commands is None:
        raise RefineError(f"{campaign}: run {run!r} has no commands (ingest it with the command "
                          "that was executed)")
    if data.poses is None:
        raise RefineError(f"{campaign}: run {run!r} has no poses (derive its poses first)")
    return data


def _measured_on_time_base(time_s: np.ndarray, data: RunData) -> np.ndarray:
    """Return the run's measured poses on ``time_s`` (N, 6), NaN where no valid pose is near.

    The pose errors' clock (with their alignment offset) when stored, else the poses' own.
    """
    if data.errors is not None:
        frame_t = data.errors.time_s + data.errors.offset_s
        measured_frames, valid = data.errors.measured, data.errors.valid
    else:
        frame_t, measured_frames, valid = data.poses.time_s, data.poses.poses, data.poses.valid
    return _on_time_base(time_s, frame_t, measured_frames, valid)
