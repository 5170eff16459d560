"""Derive a run's poses (and errors against its commands): from a table in memory or a campaign run."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import tomllib

from metro.kinematics import StewartPlatform, TargetLayout, parse_toml
from metro.metrology import (
    Campaign,
    CampaignError,
    InstrumentModel,
    MetrologyError,
    PoseOptions,
    compute_pose_errors,
    derive_poses,
    instrument_from_assumption,
    parse_alignment,
)

from ._exceptions import PosesExistError
from ._provenance import pose_provenance

if TYPE_CHECKING:
    from metro.kinematics import Trajectory
    from metro.metrology import PoseErrorSeries, PoseSeries, TargetTable


@dataclass(frozen=True, eq=False)
class PoseRunResult:
    """What :func:`pose_run` (or ``ingest_run(pose=...)``) computed and stored.

    Attributes
    ----------
    run : str
    poses : PoseSeries
    errors : PoseErrorSeries or None
        When the run has commanded poses.
    notes : tuple of str
        Caveats about the result as a whole (for instance poses left in the target
        frames because no robot description was known).
    """

    run: str
    poses: PoseSeries
    errors: PoseErrorSeries | None
    notes: tuple[str, ...] = ()


def _layout_from_text(text: str, where: str) -> TargetLayout:
    try:
        return TargetLayout.from_dict(parse_toml(text))  # (the text ingest parsed: not parsed again)
    except tomllib.TOMLDecodeError as exc:
        raise MetrologyError(f"{where}: stored layout is not valid TOML ({exc})") from None


def _robot_from_text(text: str, where: str) -> StewartPlatform:
    try:
        return StewartPlatform.from_dict(parse_toml(text))
    except tomllib.TOMLDecodeError as exc:
        raise MetrologyError(f"{where}: stored robot description is not valid TOML ({exc})") from None


def _without_sigmas(targets: TargetTable) -> TargetTable:
    """Return the table with its export sigmas blanked (the instrument model then gives every sigma)."""
    data = targets.data.copy()
    data[["sigma_x_mm", "sigma_y_mm", "sigma_z_mm"]] = np.nan
    return dataclasses.replace(targets, data=data)


def pose_targets(targets: TargetTable, commands: Trajectory | None, run: str, run_attrs: Mapping[str, Any],
                 metadata: Mapping[str, Any], where: str, options: PoseOptions,
                 robot: str | os.PathLike[str] | StewartPlatform | None = None,
                 instrument: InstrumentModel | None = None) -> tuple[PoseRunResult, dict[str, Any]]:
    """Derive the poses and errors of one run's target table; return them and their provenance.

    Pure: reads only the robot file when one is named. The ids, robot and instrument
    come from the arguments, else the run's attributes (``layout_toml``,
    ``robot_toml``), else the campaign metadata (and its ``uncertainty_assumption``).

    Parameters
    ----------
    targets : metrology.TargetTable
    commands : kinematics.Trajectory or None
        Commanded poses: the errors are computed against them.
    run : str
    run_attrs, metadata : mapping
        The run's attributes and the campaign metadata.
    where : str
        Prefix of messages (``"<campaign>: run 'r'"``).
    options : metrology.PoseOptions
    robot : path-like or StewartPlatform, optional
    instrument : metrology.InstrumentModel, optional

    Returns
    -------
    tuple
        The :class:`PoseRunResult` and the ``pose_provenance`` record.
    """
    base_ids, platform_ids = options.base_ids, options.platform_ids
    layout_text = run_attrs.get("layout_toml") or metadata.get("layout_toml")
    layout = _layout_from_text(str(layout_text), where) if layout_text else None
    if base_ids is None or platform_ids is None:
        if layout is None:
            raise MetrologyError(f"{where}: no --base-targets/--platform-targets given and no layout "
                                 "stored in the campaign (ingest with --layout)")
        base_ids = tuple(layout.base_ids) if base_ids is None else base_ids
        platform_ids = tuple(layout.platform_ids) if platform_ids is None else platform_ids
    if layout is not None and not set(base_ids) | set(platform_ids) <= set(layout.target_ids):
        layout = None  # ids outside the layout: no nominal distances to compare with
    if robot is None:
        text = run_attrs.get("robot_toml") or metadata.get("robot_toml")
        robot_obj = _robot_from_text(str(text), where) if text else None
    elif isinstance(robot, StewartPlatform):
        robot_obj = robot
    else:
        robot_obj = StewartPlatform.from_toml(robot)
    instrument = instrument or instrument_from_assumption(metadata.get("uncertainty_assumption"))
    excluded: dict[str, int] | None = None
    if options.measured_only:
        try:
            targets, excluded = targets.measured_only()
        except MetrologyError as exc:
            raise MetrologyError(f"{where}: measured-only poses asked for, but {exc}") from None
    table = targets if options.use_export_sigmas else _without_sigmas(targets)
    series = derive_poses(table, list(base_ids), list(platform_ids), robot=robot_obj,
                          uncertainty=options.uncertainty, instrument=instrument, gate_k=options.gate_k,
                          mc_samples=options.mc_samples, rng=options.seed, layout=layout,
                          frame_method=options.frame_method)
    errors = compute_pose_errors(series, commands, options.align) if commands is not None else None
    notes: tuple[str, ...] = ()
    if robot_obj is None and errors is not None:
        # Commanded poses live in the kinematic frames; without the robot's fixed
        # target-to-kinematic transforms the errors carry that frame offset.
        notes = (f"{where}: no robot description (ingest or pose with --robot): poses are in the "
                 "target frames, so the errors include any offset between target and kinematic "
                 "frames",)
    provenance = pose_provenance(series.parameters, options.align, options.seed)
    if excluded is not None:
        total = sum(excluded.values())
        detail = ", ".join(f"{name} {count}" for name, count in excluded.items()) or "none"
        notes = (*notes, f"{where}: measured samples only: {total} target sample(s) left out ({detail})")
        provenance["parameters"]["measured_only"] = {"excluded_samples": excluded, "excluded_total": total}
    return PoseRunResult(run=run, poses=series, errors=errors, notes=notes), provenance


def pose_run(
    campaign: str | os.PathLike[str],
    run: str,
    *,
    base_ids: Sequence[str] | None = None,
    platform_ids: Sequence[str] | None = None,
    uncertainty: Literal["linear", "mc", "none"] = PoseOptions.uncertainty,
    robot: str | os.PathLike[str] | StewartPlatform | None = None,
    instrument: InstrumentModel | None = None,
    gate_k: float = PoseOptions.gate_k,
    mc_samples: int = PoseOptions.mc_samples,
    seed: int | None = PoseOptions.seed,
    align: str | float = PoseOptions.align,
    compression: str = "auto",
    frame_method: Literal["circle", "rigid"] | None = None,
    replace: bool = False,
    measured_only: bool = False,
) -> PoseRunResult:
    """Derive a run's poses (and errors against its commands) and store them.

    Target ids come from the arguments, else from the layout stored with the run
    or the campaign; the robot (target-to-kinematic transforms) likewise; the
    instrument model from the campaign's recorded assumption. A run that already
    has poses keeps them unless ``replace`` (as :func:`ingest_run` keeps a run): the
    check is made before the work and again under the campaign's write lock, with
    the write, so two processes posing one run cannot both replace it unasked.

    Parameters
    ----------
    campaign : path-like
    run : str
    base_ids, platform_ids : sequence of str, optional
    uncertainty : {"linear", "mc", "none"}
    robot : path-like or StewartPlatform, optional
    instrument : InstrumentModel, optional
    gate_k : float
    mc_samples : int
    seed : int, optional
        Seed of the Monte Carlo draws (None: fresh entropy).
    align : str or float
        Clock alignment for the errors (:func:`metrology.compute_pose_errors`).
    compression : str
        HDF5 filter of the stored series (:class:`metrology.Campaign`).
    frame_method : {"circle", "rigid"}, optional
        Target frames (:func:`metrology.derive_poses`); default: what the stored layout allows.
    replace : bool
        Derive the poses again when the run already has them (they are replaced).
    measured_only : bool
        Use only the target samples the export states as measured (QTM Type columns);
        the samples left out are counted in the result's notes and the pose provenance.

    Returns
    -------
    PoseRunResult

    Raises
    ------
    PosesExistError
        The run already has poses and ``replace`` is false; nothing was changed.
    """
    parse_alignment(align)  # refuse a bad spec before the work
    store = Campaign(campaign, compression=compression)
    data = store.read_run(run, parts=("targets", "commands"))  # the one open of the campaign
    _refuse_posed(store, campaign, run, replace)  # from the listing read with the run
    if data.targets is None:
        source = ((data.attrs.get("pose_provenance") or {}).get("parameters") or {}).get("pose_source")
        if source == "instrument":
            raise CampaignError(f"{store.path}: run {run!r} holds the instrument's body poses, no targets to "
                                "fit (register them to the robot instead)")
        raise CampaignError(f"{store.path}: run {run!r} has no targets (ingest it first)")
    options = PoseOptions(base_ids=None if base_ids is None else tuple(base_ids),
                          platform_ids=None if platform_ids is None else tuple(platform_ids),
                          uncertainty=uncertainty, gate_k=gate_k, mc_samples=mc_samples, seed=seed,
                          align=align, frame_method=frame_method, measured_only=measured_only)
    result, provenance = pose_targets(data.targets, data.commands, run, data.attrs, store.metadata(),
                                      f"{store.path}: run {run!r}", options, robot=robot,
                                      instrument=instrument)
    # checked again under the lock, with the commit: two processes posing one run cannot both replace it
    store.write_run(run, poses=result.poses, errors=result.errors, attrs={"pose_provenance": provenance},
                    check=lambda current: _refuse_posed(current, campaign, run, replace))
    return result


def _refuse_posed(store: Any, shown: str | os.PathLike[str], run: str, replace: bool) -> None:
    """Refuse to derive the poses of a run (of targets) that has them, unless ``replace``.

    A run of instrument body poses has no targets: :func:`pose_run` says so itself.
    """
    if not replace and store.has_run(run) and {"poses", "targets"} <= set(store.run_parts(run)):
        raise PosesExistError(str(shown), run)
