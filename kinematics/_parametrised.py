"""The robot with its 42 geometric parameters applied: commanded leg lengths and reached poses.

The kinematics that calibration, its validation and compensation share (no fitting here,
so the commands that only compensate or simulate need no optimiser): the controller's
commanded lengths ``l_cmd = robot.inverse(q) - length_offset_mm``, a robot with
corrections applied, the forward solution of given lengths, and the poses a calibrated
model says the real robot reaches.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from ._exceptions import CalibrationError
from ._geometric_errors import N_GEOMETRIC_PARAMETERS
from ._poses import check_poses
from ._robot import StewartPlatform


def _leg_columns(leg: int) -> np.ndarray:
    """Return the indices of the 7 parameters of one leg in the 42-vector."""
    return np.array([3 * leg, 3 * leg + 1, 3 * leg + 2,
                     18 + 3 * leg, 18 + 3 * leg + 1, 18 + 3 * leg + 2, 36 + leg])


def length_offset_of(robot: StewartPlatform) -> np.ndarray:
    """Return the robot's actuator zero offsets ``length_offset_mm``.

    Parameters
    ----------
    robot : StewartPlatform

    Returns
    -------
    numpy.ndarray, shape (6,)
    """
    return np.asarray(robot.length_offset_mm, dtype=float).reshape(6)


def command_lengths(robot: StewartPlatform, poses: ArrayLike) -> np.ndarray:
    """Leg lengths a controller using ``robot`` commands for ``poses``.

    ``l_cmd = robot.inverse(q) - robot.length_offset_mm`` (docs/architecture.md).

    Parameters
    ----------
    robot : StewartPlatform
    poses : array_like, shape (N, 6)

    Returns
    -------
    numpy.ndarray, shape (N, 6)
    """
    return robot.inverse(poses) - length_offset_of(robot)


def with_parameters(robot: StewartPlatform, corrections: ArrayLike) -> StewartPlatform:
    """Robot with the 42 corrections applied (joints moved, length offsets added).

    Parameters
    ----------
    robot : StewartPlatform
        Nominal robot.
    corrections : array_like, shape (42,)
        ``[da (18), db (18), dl (6)]`` in mm.

    Returns
    -------
    StewartPlatform
    """
    delta = np.asarray(corrections, dtype=float).reshape(N_GEOMETRIC_PARAMETERS)
    moved = robot.with_joints(robot.base_joints_mm + delta[18:36].reshape(6, 3),
                              robot.platform_joints_mm + delta[:18].reshape(6, 3))
    return dataclasses.replace(moved, length_offset_mm=robot.length_offset_mm + delta[36:])


def solve_forward(robot: StewartPlatform, lengths_mm: ArrayLike, initial: ArrayLike,
                  tolerance_mm: float = 1e-10) -> np.ndarray:
    """Poses whose geometric leg lengths are ``lengths_mm``; raise if any does not converge.

    :meth:`StewartPlatform.forward` from ``initial`` (the commanded pose, close to
    the answer), as used by calibration validation and compensation.

    Parameters
    ----------
    robot : StewartPlatform
    lengths_mm : array_like, shape (N, 6)
        Geometric leg lengths ``|p + R a_i - b_i|``.
    initial : array_like, shape (N, 6) or (6,)
        Starting poses (mm, deg).
    tolerance_mm : float
        Convergence test on the largest leg-length residual.

    Returns
    -------
    numpy.ndarray, shape (N, 6)
    """
    result = robot.forward(lengths_mm, initial=initial, tol_mm=tolerance_mm)
    if not np.all(result.converged):
        bad = int(np.flatnonzero(~result.converged)[0])
        raise CalibrationError(f"forward kinematics: pose {bad} did not converge "
                               f"(leg residual {result.residual_mm[bad]:.3g} mm)")
    return result.poses


def predict_reached_poses(nominal: StewartPlatform, calibrated: StewartPlatform,
                          commanded: ArrayLike) -> np.ndarray:
    """Poses the calibrated model says the real robot reaches for commanded poses.

    The controller (nominal model) commands ``l_cmd = command_lengths(nominal, q)``;
    the real robot reaches ``calibrated.forward(l_cmd + calibrated.length_offset_mm)``.

    Parameters
    ----------
    nominal, calibrated : StewartPlatform
    commanded : array_like, shape (N, 6)

    Returns
    -------
    numpy.ndarray, shape (N, 6)
    """
    commanded = check_poses(commanded, "commanded poses")
    geometric = command_lengths(nominal, commanded) + length_offset_of(calibrated)
    return solve_forward(calibrated, geometric, commanded)
