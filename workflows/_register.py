"""Register a run's instrument poses to the robot: fit the fixed transforms, store platform2base."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from metro.core import matrices_from_poses, poses_from_matrices
from metro.metrology import (
    Campaign,
    CampaignError,
    MetrologyError,
    commanded_at,
    compute_pose_errors,
    expanded_uncertainty,
    parse_alignment,
    register_to_robot,
)

from ._pose import PoseRunResult
from ._provenance import pose_provenance

if TYPE_CHECKING:
    from metro.metrology import Registration


@dataclass(frozen=True, eq=False)
class RegisterRunResult:
    """What :func:`register_run` computed and stored.

    Attributes
    ----------
    pose : PoseRunResult
        The registered ``platform2base`` poses and their errors against the commands.
    registration : metrology.Registration
        Both transforms with their uncertainty, and the residual.
    """

    pose: PoseRunResult
    registration: Registration


def register_run(campaign: str | os.PathLike[str], run: str, *, align: str | float = "shared-clock",
                 compression: str = "auto") -> RegisterRunResult:
    """Register a run's ``platform2instrument`` poses to the robot by its commanded poses; store the result.

    Estimates ``instrument2base`` and ``body2platform`` over all frames
    (:func:`metrology.register_to_robot`), replaces the run's poses by the registered
    ``platform2base`` and its errors by those against the commands; the registration
    (both transforms, their standard uncertainties, the residual RMS) goes into the
    run's ``pose_provenance``.

    Parameters
    ----------
    campaign : path-like
    run : str
    align : str or float
        Clock alignment of measured and commanded poses (:func:`metrology.compute_pose_errors`).
    compression : str

    Returns
    -------
    RegisterRunResult

    Raises
    ------
    CampaignError, MetrologyError
        The run has targets (base targets give its poses against the base), no
        instrument poses, poses already against a base body, or no commands.
    """
    mode, offset = parse_alignment(align)
    if mode == "xcorr":
        raise MetrologyError(f"run {run!r}: registration needs a known clock alignment (shared clock or an "
                             "offset), not a cross-correlation against commands in another frame")
    store = Campaign(campaign, compression=compression)
    where = f"{store.path}: run {run!r}"
    data = store.read_run(run, parts=("targets", "poses", "commands"))
    if data.targets is not None:
        raise CampaignError(f"{where}: the run has targets, whose base targets give its poses against the "
                            "base; registration applies to instrument poses without a base body")
    if data.poses is None:
        raise CampaignError(f"{where}: no poses to register (ingest the instrument's body poses first)")
    previous = (data.attrs.get("pose_provenance") or {}).get("parameters") or {}
    kind = previous.get("pose_kind")
    if kind != "platform2instrument" or previous.get("registration"):
        raise CampaignError(f"{where}: its poses are {kind or 'of unknown kind'}"
                            f"{' (already registered)' if previous.get('registration') else ''}; "
                            "registration applies to platform2instrument poses")
    if data.commands is None:
        raise CampaignError(f"{where}: no commanded poses to register against (ingest with commands)")
    series = data.poses
    measured = np.where(series.valid[:, None], series.poses, np.nan)
    commanded = commanded_at(data.commands, series.time_s + (offset or 0.0))
    try:
        registration = register_to_robot(measured, commanded)
    except MetrologyError as exc:
        raise MetrologyError(f"{where}: {exc}") from None
    registered = registration.registered
    flags = series.flags.copy()
    covariance = None
    if series.covariance is not None:
        covariance = _registered_covariance(series.poses, series.covariance, registration.instrument2base,
                                            registration.body2platform)
    note = ("per-frame covariance propagated through the registration with the transforms held fixed; "
            if covariance is not None else "no per-frame covariance; ")
    parameters = {**previous, "pose_kind": "platform2base", "registration": registration.summary(),
                  "uncertainty_note": note + "the transforms' own uncertainty is in 'registration'"}
    warnings = list(series.warnings)
    lost = int((series.valid & ~np.isfinite(registered).all(axis=1)).sum())
    if lost:
        warnings.append(f"{lost} frame(s) outside the commanded span: not registered")
    poses = dataclasses.replace(
        series, poses=registered, covariance=covariance,
        expanded_uncertainty=None if covariance is None else expanded_uncertainty(covariance),
        uncertainty_method=series.uncertainty_method if covariance is not None else "none", flags=flags,
        warnings=warnings, parameters=parameters)
    errors = compute_pose_errors(poses, data.commands, align)
    provenance = pose_provenance(parameters, align, None)
    store.write_run(run, poses=poses, errors=errors, attrs={"pose_provenance": provenance})
    return RegisterRunResult(pose=PoseRunResult(run=run, poses=poses, errors=errors),
                             registration=registration)


def _registered_covariance(poses: np.ndarray, covariance: np.ndarray, instrument2base: np.ndarray,
                           body2platform: np.ndarray) -> np.ndarray:
    """Propagate per-frame pose covariances through ``Y . M . X^-1`` (first order, transforms fixed).

    Parameters
    ----------
    poses : numpy.ndarray, shape (F, 6)
        Instrument poses M (mm, deg).
    covariance : numpy.ndarray, shape (F, 6, 6)
    instrument2base, body2platform : numpy.ndarray, shape (6,)
        The registration's Y and X.

    Returns
    -------
    numpy.ndarray, shape (F, 6, 6)
        Covariance of the registered poses (NaN where the pose or its covariance is not finite).
    """
    y = matrices_from_poses(np.asarray(instrument2base)[None])[0]
    x_inv = np.linalg.inv(matrices_from_poses(np.asarray(body2platform)[None])[0])
    ok = np.all(np.isfinite(poses), axis=1) & np.all(np.isfinite(covariance.reshape(len(poses), -1)), axis=1)
    out = np.full(covariance.shape, np.nan)
    if not ok.any():
        return out
    p = poses[ok]
    jac = np.empty((p.shape[0], 6, 6))
    for k, h in enumerate((1e-3, 1e-3, 1e-3, 1e-5, 1e-5, 1e-5)):  # 6 perturbations, vectorised over frames
        step = np.zeros(6)
        step[k] = h
        diff = (poses_from_matrices(y @ matrices_from_poses(p + step) @ x_inv)
                - poses_from_matrices(y @ matrices_from_poses(p - step) @ x_inv))
        diff[:, 3:] = (diff[:, 3:] + 180.0) % 360.0 - 180.0
        jac[:, :, k] = diff / (2.0 * h)
    out[ok] = jac @ covariance[ok] @ jac.transpose(0, 2, 1)
    return out
