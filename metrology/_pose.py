"""Pose series of the platform in the base kinematic frame, derived from target tables."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:
    from kinematics import StewartPlatform

    from ._io import TargetTable
    from ._uncertainty import InstrumentModel

# Flag bits of PoseSeries.flags; a frame with a bit of INVALID_FLAGS set has NaN poses.
FLAG_BASE_TOO_FEW = 1 << 0
FLAG_PLATFORM_TOO_FEW = 1 << 1
FLAG_BASE_DEGENERATE = 1 << 2
FLAG_PLATFORM_DEGENERATE = 1 << 3
FLAG_BASE_NO_X_TARGET = 1 << 4
FLAG_PLATFORM_NO_X_TARGET = 1 << 5
FLAG_BASE_GATE = 1 << 6
FLAG_PLATFORM_GATE = 1 << 7
FLAG_BASE_NOT_CONVERGED = 1 << 8
FLAG_PLATFORM_NOT_CONVERGED = 1 << 9
FLAG_BASE_UNCHECKED = 1 << 10
FLAG_PLATFORM_UNCHECKED = 1 << 11

FLAG_REASONS: dict[int, str] = {
    FLAG_BASE_TOO_FEW: "fewer than 3 base targets: no base frame",
    FLAG_PLATFORM_TOO_FEW: "fewer than 3 platform targets: no platform frame",
    FLAG_BASE_DEGENERATE: "base targets collinear or coincident: no base frame",
    FLAG_PLATFORM_DEGENERATE: "platform targets collinear or coincident: no platform frame",
    FLAG_BASE_NO_X_TARGET: "first listed base target missing: base x axis undefined",
    FLAG_PLATFORM_NO_X_TARGET: "first listed platform target missing: platform x axis undefined",
    FLAG_BASE_GATE: "a base target lies beyond the residual gate (k sigma) off the fitted circle",
    FLAG_PLATFORM_GATE: "a platform target lies beyond the residual gate (k sigma) off the fitted circle",
    FLAG_BASE_NOT_CONVERGED: "base circle fit did not converge",
    FLAG_PLATFORM_NOT_CONVERGED: "platform circle fit did not converge",
    FLAG_BASE_UNCHECKED: "only 3 base targets: exact fit, no residual check (pose kept)",
    FLAG_PLATFORM_UNCHECKED: "only 3 platform targets: exact fit, no residual check (pose kept)",
}
# Frames with one of these bits have no pose (NaN); the other bits keep the pose but mark it.
INVALID_FLAGS = (FLAG_BASE_TOO_FEW | FLAG_PLATFORM_TOO_FEW | FLAG_BASE_DEGENERATE
                 | FLAG_PLATFORM_DEGENERATE | FLAG_BASE_NO_X_TARGET | FLAG_PLATFORM_NO_X_TARGET)
# Bits that make a frame unfit for use although a pose was computed.
SUSPECT_FLAGS = FLAG_BASE_GATE | FLAG_PLATFORM_GATE | FLAG_BASE_NOT_CONVERGED | FLAG_PLATFORM_NOT_CONVERGED


@dataclass(frozen=True, eq=False)
class PoseSeries:
    """Platform poses in the base kinematic frame, one per measured frame.

    Attributes
    ----------
    frame : numpy.ndarray, shape (F,), int64
        Frame numbers.
    time_s : numpy.ndarray, shape (F,)
        Frame times in seconds.
    poses : numpy.ndarray, shape (F, 6)
        ``platform2base`` poses (mm, deg); NaN for frames with an invalid flag.
    covariance : numpy.ndarray, shape (F, 6, 6), or None
        Pose covariance in mm and deg (``None`` when not computed).
    expanded_uncertainty : numpy.ndarray, shape (F, 6), or None
        Expanded uncertainty ``U = k u`` per DOF, ``k = coverage_factor``.
    flags : numpy.ndarray, shape (F,), uint32
        Bitmask of :data:`FLAG_REASONS`; 0 is a clean frame.
    flag_reasons : dict of int to str
        Meaning of every flag bit.
    coverage_factor : float
        ``k`` used for ``expanded_uncertainty`` (2).
    uncertainty_method : str
        ``"linear"``, ``"mc"`` or ``"none"``.
    warnings : list of str
        Per-run summaries of flagged frames, naming targets and counts.
    parameters : dict
        JSON-serialisable parameters used (target IDs, gate, instrument model, ...).
    """

    frame: np.ndarray
    time_s: np.ndarray
    poses: np.ndarray
    covariance: np.ndarray | None = None
    expanded_uncertainty: np.ndarray | None = None
    flags: np.ndarray | None = None
    flag_reasons: dict[int, str] = field(default_factory=lambda: dict(FLAG_REASONS))
    coverage_factor: float = 2.0
    uncertainty_method: str = "none"
    warnings: list[str] = field(default_factory=list)
    parameters: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "frame", np.asarray(self.frame, dtype=np.int64).reshape(-1))
        set_(self, "time_s", np.asarray(self.time_s, dtype=float).reshape(-1))
        set_(self, "poses", np.asarray(self.poses, dtype=float).reshape(-1, 6))
        n = self.frame.shape[0]
        if self.flags is None:
            set_(self, "flags", np.zeros(n, dtype=np.uint32))
        else:
            set_(self, "flags", np.asarray(self.flags, dtype=np.uint32).reshape(-1))
        if self.covariance is not None:
            set_(self, "covariance", np.asarray(self.covariance, dtype=float).reshape(-1, 6, 6))
        if self.expanded_uncertainty is not None:
            set_(self, "expanded_uncertainty",
                 np.asarray(self.expanded_uncertainty, dtype=float).reshape(-1, 6))
        shapes = [self.time_s.shape[0], self.poses.shape[0], self.flags.shape[0]]
        if self.covariance is not None:
            shapes.append(self.covariance.shape[0])
        if self.expanded_uncertainty is not None:
            shapes.append(self.expanded_uncertainty.shape[0])
        if any(s != n for s in shapes):
            from ._errors import MetrologyError

            raise MetrologyError(f"pose series: inconsistent lengths {[n, *shapes]}")

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @property
    def valid(self) -> np.ndarray:
        """Frames with a usable pose (no invalid or suspect flag), shape (F,), bool."""
        return (self.flags & np.uint32(INVALID_FLAGS | SUSPECT_FLAGS)) == 0

    @property
    def standard_uncertainty(self) -> np.ndarray | None:
        """Standard uncertainty per DOF ``sqrt(diag(covariance))``, shape (F, 6), or None."""
        if self.covariance is None:
            return None
        return np.sqrt(np.maximum(np.diagonal(self.covariance, axis1=1, axis2=2), 0.0))


def derive_poses(
    table: TargetTable,
    base_ids: Sequence[str],
    platform_ids: Sequence[str],
    robot: StewartPlatform | None = None,
    uncertainty: Literal["linear", "mc", "none"] = "linear",
    instrument: InstrumentModel | None = None,
    gate_k: float = 3.0,
    mc_samples: int = 2000,
    rng: np.random.Generator | int | None = None,
) -> PoseSeries:
    """Derive the platform pose series from a target table (pure: no I/O).

    Per frame: a 3D circle through the base targets and one through the platform
    targets (METHODS.md section 1) give ``base2cam`` and ``platform2cam``;
    ``platform2base = base_target2kinematic . inv(base2cam) . platform2cam .
    inv(platform_target2kinematic)``. Frames with fewer than 3 targets of a group,
    collinear targets, or a missing first-listed target get an invalid flag and NaN
    poses; frames failing the residual gate keep their pose but are flagged.

    Parameters
    ----------
    table : TargetTable
        Target coordinates in the camera frame.
    base_ids, platform_ids : sequence of str
        Target IDs of the base and platform rings, counter-clockwise seen from +z;
        the first ID of each defines the frame's x axis.
    robot : StewartPlatform, optional
        Supplies ``base_target2kinematic`` and ``platform_target2kinematic``;
        without it the target frames are the kinematic frames.
    uncertainty : {"linear", "mc", "none"}
        First-order propagation (analytic Jacobian of the whole chain), Monte Carlo
        (JCGM 101) or none.
    instrument : InstrumentModel, optional
        Target uncertainty where the table has no sigma (default 5 um + 10 um/m).
    gate_k : float
        Residual gate: a target farther than ``gate_k`` sigma from its fitted circle
        flags the frame.
    mc_samples : int
        Monte Carlo draws per frame (``uncertainty="mc"``).
    rng : numpy.random.Generator or int, optional
        Seed or generator for the Monte Carlo draws.

    Returns
    -------
    PoseSeries
    """
    from ._frames import pose_chain

    return pose_chain(table, base_ids, platform_ids, robot=robot, uncertainty=uncertainty,
                      instrument=instrument, gate_k=gate_k, mc_samples=mc_samples, rng=rng)
