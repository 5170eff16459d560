"""Experiment design for the calibration: reachable candidate poses, greedy optimal choices.

The 42-parameter identification (:mod:`kinematics._identification`) is only as good as
the poses it sees; :func:`suggest_poses` picks the extra poses that best improve the
conditioning of its Jacobian (D-optimal or largest smallest singular value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._identification import (
    N_PARAMETERS,
    CalibrationError,
    _gram,
    _residuals_and_jacobian,
    _whitening,
    command_lengths,
)
from ._poses import check_poses
from ._robot import StewartPlatform


def sample_reachable_poses(robot: StewartPlatform, count: int, rng: np.random.Generator,
                           translation_mm: float = 50.0, rotation_deg: float = 5.0) -> np.ndarray:
    """Random poses around home whose leg lengths are within the stroke.

    Parameters
    ----------
    robot : StewartPlatform
    count : int
        Number of poses wanted.
    rng : numpy.random.Generator
    translation_mm, rotation_deg : float
        Half-widths of the uniform box around ``robot.home_pose``.

    Returns
    -------
    numpy.ndarray, shape (count, 6)
    """
    half = np.array([translation_mm] * 3 + [rotation_deg] * 3)
    found: list[np.ndarray] = []
    total = 0
    for _ in range(100):
        trial = robot.home_pose + rng.uniform(-1.0, 1.0, (2 * count, 6)) * half
        ok = trial[robot.within_stroke(command_lengths(robot, trial))]
        found.append(ok)
        total += ok.shape[0]
        if total >= count:
            return np.concatenate(found)[:count]
    raise CalibrationError(f"could not find {count} reachable poses within +-{translation_mm} mm, "
                           f"+-{rotation_deg} deg of home")


def workspace_poses(robot: StewartPlatform) -> np.ndarray:
    """Return the fixed pose set that stands for the robot's workspace in calibration decisions.

    300 reachable poses, uniform within +-50 mm and +-5 deg of home (seed 0), the
    box of :func:`sample_reachable_poses`.

    Parameters
    ----------
    robot : StewartPlatform

    Returns
    -------
    numpy.ndarray, shape (300, 6)
    """
    return sample_reachable_poses(robot, 300, np.random.default_rng(0))


@dataclass(frozen=True)
class PoseSuggestion:
    """Extra poses that improve the conditioning of the identification.

    Attributes
    ----------
    poses : numpy.ndarray, shape (K, 6)
        Chosen candidates, in the order chosen.
    criterion : str
        ``"d-optimal"`` (log-determinant of the information) or ``"min-singular"``.
    min_singular_before, min_singular_after : float
        Smallest singular value of the (column-scaled, whitened) Jacobian.
    condition_before, condition_after : float
    """

    poses: np.ndarray
    criterion: str
    min_singular_before: float
    min_singular_after: float
    condition_before: float
    condition_after: float


def suggest_poses(robot: StewartPlatform, poses: ArrayLike, candidates: ArrayLike, count: int,
                  criterion: str = "d-optimal", pose_sigma: ArrayLike | None = None
                  ) -> PoseSuggestion:
    """Greedy choice of ``count`` candidate poses that best improve identifiability.

    Parameters
    ----------
    robot : StewartPlatform
        Robot (nominal or calibrated) at which the Jacobian is evaluated.
    poses : array_like, shape (N, 6)
        Poses already measured.
    candidates : array_like, shape (C, 6)
        Reachable candidate poses (e.g. :func:`sample_reachable_poses`).
    count : int
        Number of poses to add.
    criterion : {"d-optimal", "min-singular"}
    pose_sigma : array_like, shape (6,), optional
        Standard uncertainty of a measured pose per DOF (mm, deg), used to weight
        every pose; unweighted when omitted.

    Returns
    -------
    PoseSuggestion
    """
    if criterion not in ("d-optimal", "min-singular"):
        raise CalibrationError(f"criterion: expected 'd-optimal' or 'min-singular', got {criterion!r}")
    poses = check_poses(poses, "poses")
    candidates = check_poses(candidates, "candidates")
    if not 0 < count <= candidates.shape[0]:
        raise CalibrationError(f"count: expected 1..{candidates.shape[0]}, got {count}")

    def blocks(p: np.ndarray) -> np.ndarray:
        lengths = command_lengths(robot, p)
        _, jac = _residuals_and_jacobian(robot, p, lengths, np.zeros(N_PARAMETERS))
        cov = None if pose_sigma is None else np.broadcast_to(
            np.diag(np.asarray(pose_sigma, dtype=float) ** 2), p.shape[:1] + (6, 6))
        white = _whitening(robot, p, cov, 0.0)
        return jac if white is None else np.einsum("nij,njk->nik", white, jac)  # -> (N, 6, 42)

    data = blocks(poses).reshape(-1, N_PARAMETERS)
    norms = np.linalg.norm(data, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    info = _gram(data / norms)
    cand = blocks(candidates) / norms  # -> (C, 6, 42)

    def spectrum(matrix: np.ndarray) -> tuple[float, float]:
        singular = np.sqrt(np.clip(np.linalg.eigvalsh(matrix), 0.0, None))  # ascending
        cond = float(singular[-1] / singular[0]) if singular[0] > 0 else math.inf
        return float(singular[0]), cond

    s_min0, cond0 = spectrum(info)
    available = np.ones(candidates.shape[0], dtype=bool)
    chosen: list[int] = []
    ridge = 1e-9 * np.trace(info) / N_PARAMETERS
    for _ in range(count):
        if criterion == "d-optimal":
            inv = np.linalg.inv(info + ridge * np.eye(N_PARAMETERS))
            gain = np.linalg.slogdet(np.eye(6) + np.einsum("cij,jk,clk->cil", cand, inv, cand))[1]
        else:
            updated = info[None] + np.einsum("cji,cjk->cik", cand, cand)  # -> (C, 42, 42)
            gain = np.linalg.eigvalsh(updated)[:, 0]
        gain = np.where(available, gain, -np.inf)
        best = int(np.argmax(gain))
        chosen.append(best)
        available[best] = False
        info = info + _gram(cand[best])
    s_min1, cond1 = spectrum(info)
    return PoseSuggestion(poses=candidates[chosen], criterion=criterion,
                          min_singular_before=s_min0, min_singular_after=s_min1,
                          condition_before=cond0, condition_after=cond1)
