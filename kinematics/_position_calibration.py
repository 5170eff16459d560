"""Position-only calibration: the 42 parameters and the SMR offset from one point's positions.

A 3-DoF laser tracker with one reflector (SMR) on the platform measures, per pose
``n``, the point ``x_n = p_n + R_n s`` in the robot base frame, with ``(p_n, R_n)`` the
pose the *real* robot reaches for the commanded leg lengths (forward kinematics of
the calibrated geometry) and ``s`` the SMR offset in the platform frame.  The
residual ``x_meas - x_model`` (3 per pose) is linearised through the implicit
function theorem on the leg constraints ``f(q, theta) = 0``::

    dq/dtheta = -(df/dq)^-1 df/dtheta,   dx/dtheta = [I, d(R s)/d(alpha, beta, gamma)] dq/dtheta,
    dx/ds = R

(``df/dq`` the robot's length Jacobian, ``df/dtheta`` the IK identification
Jacobian).  Positions of one point never fix the platform frame: moving all six
spherical joints and the SMR together rigidly (3 translations, 3 rotations) leaves
every predicted position unchanged, so at most 39 of the 45 parameters are
identifiable and at least 13 poses (3 equations each) are needed.  The subset
selection of :mod:`._identifiability` fixes that gauge (and whatever else the poses
do not excite) at nominal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from metro.core import rotation_matrices

from ._identification import (
    N_PARAMETERS,
    PARAMETER_NAMES,
    CalibrationConfig,
    CalibrationError,
    CalibrationResult,
    CalibrationValidation,
    _check_lengths,
    _residuals_and_jacobian,
    command_lengths,
    fit_subset,
    length_offset_of,
    solve_forward,
    with_parameters,
)
from ._poses import check_poses
from ._robot import StewartPlatform

SMR_NAMES: tuple[str, ...] = ("smr_x_mm", "smr_y_mm", "smr_z_mm")
POSITION_PARAMETER_NAMES: tuple[str, ...] = PARAMETER_NAMES + SMR_NAMES
#: identifiable at most from positions of one point: the platform frame (6) is never reached
MAX_POSITION_RANK = len(POSITION_PARAMETER_NAMES) - 6
MIN_POSITION_POSES = math.ceil(MAX_POSITION_RANK / 3)

_POSITION_GAUGE = (
    f"positions of one point cannot fix the platform frame: moving the six spherical joints and "
    f"the SMR together rigidly (3 translations, 3 rotations) changes no measured position, so at "
    f"most {MAX_POSITION_RANK} of {len(POSITION_PARAMETER_NAMES)} parameters are identifiable and at "
    f"least {MIN_POSITION_POSES} poses (3 equations each) are needed; positions are taken in the "
    f"robot base frame; the parameters the poses cannot identify, or determine only poorly, are "
    f"fixed at nominal (the SMR at its first estimate)")


def _angular_columns(angles_deg: np.ndarray) -> np.ndarray:
    """Space-frame rotation axes (N, 3, 3) per degree of alpha, beta, gamma (R = Rz Ry Rx)."""
    a, b, c = np.deg2rad(angles_deg).T
    cols = np.zeros(angles_deg.shape[:1] + (3, 3))
    cols[:, :, 0] = np.stack([np.cos(c) * np.cos(b), np.sin(c) * np.cos(b), -np.sin(b)], axis=1)
    cols[:, :, 1] = np.stack([-np.sin(c), np.cos(c), np.zeros_like(c)], axis=1)
    cols[:, 2, 2] = 1.0
    del a
    return cols * (np.pi / 180.0)


def position_model(robot: StewartPlatform, lengths_cmd: np.ndarray, params: np.ndarray,
                   smr_mm: np.ndarray, initial: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SMR positions the model predicts, their Jacobian, and the reached poses.

    Parameters
    ----------
    robot : StewartPlatform
        Nominal robot.
    lengths_cmd : numpy.ndarray, shape (N, 6)
        Commanded leg lengths (see :func:`command_lengths`).
    params : numpy.ndarray, shape (45,)
        Corrections ``[da (18), db (18), dl (6), ds (3)]`` (mm).
    smr_mm : numpy.ndarray, shape (3,)
        SMR offset the correction ``ds`` is added to (platform frame, mm).
    initial : numpy.ndarray, shape (N, 6)
        Starting poses of the forward kinematics.

    Returns
    -------
    positions : numpy.ndarray, shape (N, 3)
    jacobian : numpy.ndarray, shape (N, 3, 45)
    poses : numpy.ndarray, shape (N, 6)
    """
    real = with_parameters(robot, params[:N_PARAMETERS])
    poses = solve_forward(real, lengths_cmd + length_offset_of(real), initial)
    rot = rotation_matrices(poses[:, 3:6])  # -> (N, 3, 3)
    smr = smr_mm + params[N_PARAMETERS:]
    offset = np.einsum("nij,j->ni", rot, smr)  # R s -> (N, 3)
    # the IK residual vanishes at the reached pose: dq/dtheta = -(df/dq)^-1 df/dtheta
    d_theta = _residuals_and_jacobian(robot, poses, lengths_cmd, params[:N_PARAMETERS])[1]
    dq = -np.linalg.solve(real.jacobian(poses), d_theta)  # -> (N, 6, 42)
    # dx/dq: identity on p; (axis_k x R s) per degree on the angles
    axes = _angular_columns(poses[:, 3:6])
    dx_dangle = np.cross(np.swapaxes(axes, 1, 2), offset[:, None, :])  # -> (N, 3 angles, 3 xyz)
    dx_dq = np.concatenate([np.broadcast_to(np.eye(3), poses.shape[:1] + (3, 3)),
                            np.swapaxes(dx_dangle, 1, 2)], axis=2)  # -> (N, 3, 6)
    jac = np.concatenate([np.einsum("nij,njk->nik", dx_dq, dq), rot], axis=2)  # -> (N, 3, 45)
    return poses[:, :3] + offset, jac, poses


def _check(positions: ArrayLike, lengths: ArrayLike, covariance: ArrayLike | None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    points = np.atleast_2d(np.asarray(positions, dtype=float))
    if points.ndim != 2 or points.shape[1] != 3:
        raise CalibrationError(f"measured positions: expected shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(points), axis=1))[0])
        raise CalibrationError(f"measured positions: row {bad} holds a non-finite value")
    lengths = _check_lengths(lengths, points.shape[0])
    cov = None
    if covariance is not None:
        cov = np.asarray(covariance, dtype=float)
        if cov.shape != (points.shape[0], 3, 3) or not np.all(np.isfinite(cov)):
            raise CalibrationError(f"position covariance: expected finite values of shape "
                                   f"({points.shape[0]}, 3, 3), got {cov.shape}")
    return points, lengths, cov


def calibrate_positions(robot: StewartPlatform, measured_positions: ArrayLike,
                        commanded_lengths_mm: ArrayLike, position_covariance: ArrayLike | None = None,
                        config: CalibrationConfig | None = None, commanded_poses: ArrayLike | None = None,
                        smr_mm: ArrayLike | None = None) -> CalibrationResult:
    """Identify the 42 geometric parameters and the SMR offset from measured positions of one point.

    Parameters
    ----------
    robot : StewartPlatform
        Nominal robot (the controller's model).
    measured_positions : array_like, shape (N, 3)
        Measured SMR positions in the robot base frame (mm).
    commanded_lengths_mm : array_like, shape (N, 6)
        Leg lengths the controller commanded (:func:`command_lengths`).
    position_covariance : array_like, shape (N, 3, 3), optional
        Covariances of the measured positions (mm^2); without them every residual
        weighs the same and uncertainties come from the residual scatter.
    config : CalibrationConfig, optional
    commanded_poses : array_like, shape (N, 6), optional
        Starting poses of the forward kinematics (default: found from the lengths).
    smr_mm : array_like, shape (3,), optional
        First estimate of the SMR offset (platform frame); default: the mean of
        ``R_n^T (x_n - p_n)`` at the nominal poses.

    Returns
    -------
    CalibrationResult
        ``measurement == "position"``; parameters ``[da, db, dl, ds]`` (45), the SMR
        offset ``smr_mm + ds`` in ``smr_offset_mm``.
    """
    config = config or CalibrationConfig()
    points, lengths, cov = _check(measured_positions, commanded_lengths_mm, position_covariance)
    if points.shape[0] < 2:
        raise CalibrationError(f"position-only calibration needs poses, got {points.shape[0]}")
    start = (check_poses(commanded_poses, "commanded poses") if commanded_poses is not None
             else np.tile(robot.home_pose, (points.shape[0], 1)))
    nominal_poses = solve_forward(robot, lengths + length_offset_of(robot), start)
    if smr_mm is None:
        rot = rotation_matrices(nominal_poses[:, 3:6])
        smr0 = np.mean(np.einsum("nji,nj->ni", rot, points - nominal_poses[:, :3]), axis=0)
    else:
        smr0 = np.asarray(smr_mm, dtype=float).reshape(3)
    white = None
    if cov is not None or config.leg_sigma_mm > 0.0:
        full = (np.zeros((points.shape[0], 3, 3)) if cov is None else cov.copy())
        full += np.eye(3) * config.leg_sigma_mm**2
        full += 1e-12 * (np.trace(full, axis1=1, axis2=2)[:, None, None] / 3.0) * np.eye(3)
        try:
            white = np.linalg.inv(np.linalg.cholesky(full))
        except np.linalg.LinAlgError:
            raise CalibrationError("position covariance: not positive definite for some pose") from None
    n_params = len(POSITION_PARAMETER_NAMES)

    def whiten(res: np.ndarray, jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if white is not None:
            res = np.einsum("nij,nj->ni", white, res)
            jac = np.einsum("nij,njk->nik", white, jac)
        return res.reshape(-1), jac.reshape(-1, n_params)

    poses_now = {"initial": nominal_poses}

    def evaluate(params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        predicted, jac, reached = position_model(robot, lengths, params, smr0, poses_now["initial"])
        poses_now["initial"] = reached
        res = points - predicted
        res_w, jac_w = whiten(res, -jac)
        return (res.reshape(-1), res_w, jac_w)

    design_jac = position_model(robot, lengths, np.zeros(n_params), smr0, nominal_poses)[1]
    design_w = whiten(np.zeros(points.shape), design_jac)[1]
    from ._design import workspace_poses

    workspace = workspace_poses(robot)
    workspace_jac = position_model(robot, command_lengths(robot, workspace), np.zeros(n_params), smr0,
                                   workspace)[1].reshape(-1, n_params)
    fit = fit_subset(evaluate, design_w, workspace_jac, POSITION_PARAMETER_NAMES, config,
                     white is not None, (), _POSITION_GAUGE)
    return CalibrationResult.from_fit(robot, fit, white is not None, int(points.shape[0]),
                                      POSITION_PARAMETER_NAMES, "position",
                                      smr0 + fit.parameters[N_PARAMETERS:])


@dataclass(frozen=True)
class PointErrorStats:
    """Statistics of one point's position error ``|measured - model|`` (mm).

    Attributes
    ----------
    position_mae_mm, position_rms_mm, position_max_mm : float
        Mean, RMS and largest distance.
    """

    position_mae_mm: float
    position_rms_mm: float
    position_max_mm: float

    @classmethod
    def from_distances(cls, distance_mm: np.ndarray) -> PointErrorStats:
        """Statistics of (N,) distances in mm."""
        return cls(position_mae_mm=float(np.mean(distance_mm)),
                   position_rms_mm=float(np.sqrt(np.mean(distance_mm**2))),
                   position_max_mm=float(np.max(distance_mm)))

    def as_dict(self) -> dict:
        """JSON-serialisable form."""
        return {"position_mae_mm": self.position_mae_mm, "position_rms_mm": self.position_rms_mm,
                "position_max_mm": self.position_max_mm}


def validate_positions(result: CalibrationResult, commanded: ArrayLike, measured_positions: ArrayLike
                       ) -> CalibrationValidation:
    """Compare held-out measured positions with the nominal and the calibrated model.

    Parameters
    ----------
    result : CalibrationResult
        A position-only calibration (``measurement == "position"``).
    commanded : array_like, shape (N, 6)
        Commanded poses (the nominal controller turns them into leg lengths).
    measured_positions : array_like, shape (N, 3)

    Returns
    -------
    CalibrationValidation
        With :class:`PointErrorStats` before (nominal geometry, the first SMR
        estimate) and after.
    """
    if result.measurement != "position" or result.smr_offset_mm is None:
        raise CalibrationError("validate_positions: expected a position-only calibration")
    commanded = check_poses(commanded, "commanded poses")
    points, lengths, _ = _check(measured_positions, command_lengths(result.nominal, commanded), None)
    zeros = np.zeros(len(POSITION_PARAMETER_NAMES))
    first_smr = result.smr_offset_mm - result.parameters[N_PARAMETERS:]
    before = np.linalg.norm(points - position_model(result.nominal, lengths, zeros, first_smr, commanded)[0],
                            axis=1)
    after = np.linalg.norm(points - position_model(result.nominal, lengths, result.parameters, first_smr,
                                                   commanded)[0], axis=1)
    return CalibrationValidation(before=PointErrorStats.from_distances(before),
                                 after=PointErrorStats.from_distances(after), n_poses=int(points.shape[0]))
