"""Pose series of the platform in the base kinematic frame, derived from target tables."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from ._exceptions import MetrologyError

if TYPE_CHECKING:
    from metro.kinematics import StewartPlatform, TargetLayout

    from ._io import TargetTable
    from ._uncertainty import CovarianceParts, InstrumentModel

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
    FLAG_BASE_GATE: "a base target lies beyond the residual gate (k sigma) off the fitted circle or layout",
    FLAG_PLATFORM_GATE: ("a platform target lies beyond the residual gate (k sigma) off the fitted circle "
                         "or layout"),
    FLAG_BASE_NOT_CONVERGED: "base circle fit did not converge",
    FLAG_PLATFORM_NOT_CONVERGED: "platform circle fit did not converge",
    FLAG_BASE_UNCHECKED: "only 3 base targets: exact fit, no residual check (pose kept)",
    FLAG_PLATFORM_UNCHECKED: "only 3 platform targets: exact fit, no residual check (pose kept)",
}
# Frames with one of these bits have no pose (NaN); the other bits keep the pose but mark it.
# frames (spread over the run) on which the instrument terms' parts of the pose covariance are computed
PARTS_SAMPLE_FRAMES = 256
INVALID_FLAGS = (FLAG_BASE_TOO_FEW | FLAG_PLATFORM_TOO_FEW | FLAG_BASE_DEGENERATE
                 | FLAG_PLATFORM_DEGENERATE | FLAG_BASE_NO_X_TARGET | FLAG_PLATFORM_NO_X_TARGET)
# Bits that make a frame unfit for use although a pose was computed.
SUSPECT_FLAGS = FLAG_BASE_GATE | FLAG_PLATFORM_GATE | FLAG_BASE_NOT_CONVERGED | FLAG_PLATFORM_NOT_CONVERGED


@dataclass(frozen=True)
class PoseOptions:
    """How poses are derived from a run's targets (the maths options; no I/O).

    Attributes
    ----------
    base_ids, platform_ids : tuple of str or None
        Target ids of each ring, counter-clockwise, the first on +x; None: from the
        layout stored with the run or the campaign.
    uncertainty : {"linear", "mc", "none"}
    gate_k : float
        Residual gate (k sigma).
    mc_samples : int
        Monte Carlo draws per frame (``uncertainty="mc"``).
    seed : int or None
        Seed of the Monte Carlo draws (default 0: the same uncertainties every time;
        None draws fresh entropy).
    align : str or float
        Clock alignment for the errors (:func:`metrology.compute_pose_errors`).
    use_export_sigmas : bool
        Use the sigmas of the export where it has them (False: the instrument model
        for every coordinate).
    frame_method : {"circle", "rigid"} or None
        How each group's target frame is built (:func:`derive_poses`); None: what the
        layout allows.
    measured_only : bool
        Use only the samples the export states as measured (``TargetTable.measured_only``):
        gap-filled, virtual and edited samples are left out and counted.
    """

    base_ids: tuple[str, ...] | None = None
    platform_ids: tuple[str, ...] | None = None
    uncertainty: Literal["linear", "mc", "none"] = "linear"
    gate_k: float = 3.0
    mc_samples: int = 1000
    seed: int | None = 0
    align: str | float = "shared-clock"
    use_export_sigmas: bool = True
    frame_method: Literal["circle", "rigid"] | None = None
    measured_only: bool = False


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

    def summary(self) -> dict:
        """Summarise counts and the median expanded uncertainty of the valid frames.

        Returns
        -------
        dict
            ``frames``, ``valid``, ``flag_counts`` (bit -> frames), ``uncertainty_method`` and
            ``median_expanded_uncertainty`` (dict per pose column, or None).
        """
        from metro.core import POSE_COLUMNS

        bits = [1 << b for b in range(32) if np.any(self.flags & np.uint32(1 << b))]
        median = None
        if self.expanded_uncertainty is not None and self.valid.any():
            values = np.nanmedian(self.expanded_uncertainty[self.valid], axis=0)
            median = {name: float(v) for name, v in zip(POSE_COLUMNS, values, strict=True)}
        return {"frames": len(self), "valid": int(self.valid.sum()),
                "flag_counts": {bit: int(np.count_nonzero(self.flags & np.uint32(bit))) for bit in bits},
                "uncertainty_method": self.uncertainty_method, "median_expanded_uncertainty": median}


def _check_ids(ids: Sequence[str], group: str) -> list[str]:
    ids = [str(t).strip() for t in ids]
    if len(ids) < 3:
        raise MetrologyError(f"{group} targets: need at least 3 ids, got {len(ids)} ({','.join(ids)})")
    duplicates = sorted({t for t in ids if ids.count(t) > 1})
    if duplicates:
        raise MetrologyError(f"{group} targets: id {duplicates[0]!r} listed twice")
    return ids


def derive_poses(
    table: TargetTable,
    base_ids: Sequence[str],
    platform_ids: Sequence[str],
    robot: StewartPlatform | None = None,
    uncertainty: Literal["linear", "mc", "none"] = PoseOptions.uncertainty,
    instrument: InstrumentModel | None = None,
    gate_k: float = PoseOptions.gate_k,
    mc_samples: int = PoseOptions.mc_samples,
    rng: np.random.Generator | int | None = None,
    chunk_frames: int = 8192,
    layout: TargetLayout | None = None,
    frame_method: Literal["circle", "rigid"] | None = None,
) -> PoseSeries:
    """Derive the platform pose series from a target table (pure: no I/O).

    Per frame: a 3D circle through the base targets and one through the platform
    targets (METHODS.md section 1), or a least-squares rigid fit of each group's
    nominal layout positions to its measured targets (:mod:`metrology._rigid`:
    Kabsch 1976, Umeyama 1991), give ``base2cam`` and ``platform2cam``;
    ``platform2base = base_target2kinematic . inv(base2cam) . platform2cam .
    inv(platform_target2kinematic)``. Frames with fewer than 3 targets of a group,
    collinear targets, or a missing first-listed target get an invalid flag and NaN
    poses; frames failing the residual gate keep their pose but are flagged
    (:attr:`PoseSeries.valid` is False for them).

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
        Target uncertainty where the table has no sigma (default 5 um + 10 um/m,
        standard uncertainty).
    gate_k : float
        Residual gate: a target farther than ``gate_k`` sigma from its fitted circle
        flags the frame, and the warnings name it.
    mc_samples : int
        Monte Carlo draws per frame (``uncertainty="mc"``).
    rng : numpy.random.Generator or int, optional
        Seed or generator for the Monte Carlo draws.
    chunk_frames : int
        Frames processed per vectorised block (bounds memory, keeps data in cache).
    layout : kinematics.TargetLayout, optional
        Nominal target positions. When given, a frame failing the gate names the
        target whose distances to the others deviate most from the nominal ones
        (an outlier among 4 targets spreads over the circle residuals). Required by
        ``frame_method="rigid"`` (the nominal positions are fitted).
    frame_method : {"circle", "rigid"}, optional
        ``"circle"``: circle fits (>= 3 targets on a circle, the first listed on +x);
        ``"rigid"``: rigid fits of the layout (any >= 3 non-collinear targets; the
        target frames are the layout's). Default: ``"circle"`` when every group's
        nominal positions lie on a circle (or no layout is given), else ``"rigid"``.

    Returns
    -------
    PoseSeries
        ``covariance`` and ``expanded_uncertainty`` (k = 2) unless ``uncertainty="none"``.
    """
    from ._uncertainty import InstrumentModel, expanded_uncertainty

    base_ids, platform_ids = _check_request(table, base_ids, platform_ids, uncertainty, gate_k)
    instrument = instrument or InstrumentModel()
    method = _frame_method(frame_method, layout, base_ids, platform_ids)
    nominal = None
    if method == "rigid":
        nominal = (layout.positions_for(base_ids), layout.positions_for(platform_ids))
    frame_numbers, time_s, xyz_columns, sigma_columns = table._frame_columns([*base_ids, *platform_ids])
    targets = _RunTargets(xyz_columns, sigma_columns, len(base_ids))
    generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    chain = _ChainSetup(*_target_frames(robot), uncertainty, instrument, gate_k, mc_samples, generator,
                        max(1, chunk_frames), nominal)
    poses, covariance, flags, worst_target, worst_ratio, sigma_sources, parts = _derive_numpy(targets, chain)
    if parts is not None:
        _split_parts(parts, targets, chain)
    if layout is not None:
        _name_culprits(worst_target, targets, layout, (base_ids, platform_ids))
    invalid = (flags & np.uint32(INVALID_FLAGS)) != 0
    poses[invalid] = np.nan
    expanded = None
    if covariance is not None:
        covariance[invalid] = np.nan
        expanded = expanded_uncertainty(covariance)
    named_by = "distances vs the layout" if layout is not None else "largest circle residual"
    warnings = _summarise(flags, frame_numbers, worst_target, worst_ratio, (base_ids, platform_ids), gate_k,
                          named_by, "fitted circle" if method == "circle" else "fitted layout position")
    parameters = _parameters(base_ids, platform_ids, method, chain, sigma_sources, robot, parts, rng)
    return PoseSeries(frame=frame_numbers, time_s=time_s, poses=poses, covariance=covariance,
                      expanded_uncertainty=expanded, flags=flags, flag_reasons=dict(FLAG_REASONS),
                      coverage_factor=2.0, uncertainty_method=uncertainty, warnings=warnings,
                      parameters=parameters)


def _target_frames(robot: StewartPlatform | None) -> tuple[np.ndarray, np.ndarray]:
    """``base_target2kinematic`` and ``platform_target2kinematic`` (4, 4); identities without a robot."""
    return robot.target_frames() if robot is not None else (np.eye(4), np.eye(4))


def _check_request(table: TargetTable, base_ids: Sequence[str], platform_ids: Sequence[str], uncertainty: str,
                   gate_k: float) -> tuple[list[str], list[str]]:
    """Validate the options and the target lists against the table; the cleaned lists."""
    if uncertainty not in ("linear", "mc", "none"):
        raise MetrologyError(f"uncertainty: expected linear, mc or none, got {uncertainty!r}")
    if not gate_k > 0:
        raise MetrologyError(f"gate_k: must be > 0, got {gate_k}")
    base_ids = _check_ids(base_ids, "base")
    platform_ids = _check_ids(platform_ids, "platform")
    shared = sorted(set(base_ids) & set(platform_ids))
    if shared:
        raise MetrologyError(f"target {shared[0]!r} is listed for both the base and the platform")
    present = set(table.target_ids)
    absent = [t for t in (*base_ids, *platform_ids) if t not in present]
    if absent:
        known = ", ".join(sorted(present)[:20]) or "none"
        raise MetrologyError(f"target {absent[0]!r} does not occur in the table (targets: {known})")
    return base_ids, platform_ids


@dataclass(frozen=True, eq=False)
class _RunTargets:
    """A run's target coordinates and sigmas, frame-major; blocks are gathered in component layout.

    ``xyz`` and ``sigma`` hold three (F, n) arrays each (x, y, z), usually views of the
    table's columns: the run is never copied whole, each block is copied once into the
    (3, n, C) layout the pose maths computes in (frame axis last, contiguous).
    """

    xyz: list
    sigma: list
    n_base: int

    @property
    def n_frames(self) -> int:
        return int(self.xyz[0].shape[0])

    def groups(self) -> tuple[slice, slice]:
        """Columns of the base targets, then of the platform targets."""
        return slice(0, self.n_base), slice(self.n_base, None)

    def block(self, frames: slice | np.ndarray, group: slice) -> tuple[np.ndarray, np.ndarray]:
        """Points and exported sigmas of one group in ``frames``, each (3, n_g, C)."""
        return tuple(_components(columns, frames, group) for columns in (self.xyz, self.sigma))

    def points(self, frames: np.ndarray, group: slice) -> np.ndarray:
        """Points of one group in ``frames``, (C, n_g, 3)."""
        return np.stack([column[frames, group] for column in self.xyz], axis=-1)

    def take(self, frames: np.ndarray) -> _RunTargets:
        """Keep the targets of the given frames only."""
        return _RunTargets([c[frames] for c in self.xyz], [c[frames] for c in self.sigma], self.n_base)


def _components(columns: list, frames: slice | np.ndarray, group: slice) -> np.ndarray:
    """Three (F, n) columns' ``frames`` x ``group`` block in component layout, (3, n_g, C)."""
    first = columns[0][frames, group]
    out = np.empty((3, first.shape[1], first.shape[0]))
    out[0] = first.T
    out[1] = columns[1][frames, group].T
    out[2] = columns[2][frames, group].T
    return out


@dataclass(frozen=True, eq=False)
class _ChainSetup:
    """What every block of the pose chain uses besides its targets (:func:`_derive_numpy`).

    ``nominal``: None for circle frames, else the (n_g, 3) layout positions of each group
    (rigid frames).
    """

    base_k: np.ndarray
    platform_k: np.ndarray
    uncertainty: str
    instrument: InstrumentModel
    gate_k: float
    mc_samples: int
    generator: np.random.Generator
    chunk_frames: int
    nominal: tuple[np.ndarray, np.ndarray] | None


def _split_parts(parts: CovarianceParts, targets: _RunTargets, chain: _ChainSetup) -> None:
    """Add the instrument terms' parts of the covariance, from frames spread over the run.

    Two more propagations per frame, so on at most :data:`PARTS_SAMPLE_FRAMES` frames: their
    mean shares, not per-frame values.
    """
    sample = np.unique(np.linspace(0, targets.n_frames - 1,
                                   min(PARTS_SAMPLE_FRAMES, targets.n_frames)).round().astype(int))
    parts.adopt_split(_derive_numpy(targets.take(sample), chain, split=True)[-1], int(sample.size))


def _name_culprits(worst_target: np.ndarray, targets: _RunTargets, layout: TargetLayout,
                   ids: tuple[list[str], list[str]]) -> None:
    """Name, in gated frames, the target whose distances to the others deviate most from the layout."""
    for g, (group, group_ids) in enumerate(zip(targets.groups(), ids, strict=True)):
        flagged = np.flatnonzero(worst_target[g] >= 0)
        if flagged.size:
            worst_target[g, flagged] = _distance_culprit(targets.points(flagged, group),
                                                         layout.positions_for(group_ids))


def _parameters(base_ids: list[str], platform_ids: list[str], method: str, chain: _ChainSetup,
                sigma_sources: np.ndarray, robot: StewartPlatform | None, parts: CovarianceParts | None,
                rng) -> dict:
    """Collect the JSON-serialisable parameters of a pose series (:attr:`PoseSeries.parameters`)."""
    parameters = {
        "base_ids": base_ids, "platform_ids": platform_ids, "frame_method": method,
        "gate_k": float(chain.gate_k), "uncertainty": chain.uncertainty,
        "instrument": chain.instrument.assumption(),
        "sigma_coordinates_from_export": int(sigma_sources[0]),
        "sigma_coordinates_from_instrument": int(sigma_sources[1]),
        "base_target2kinematic": [float(v) for v in (robot.base_target2kinematic if robot else np.zeros(6))],
        "platform_target2kinematic": [float(v) for v in
                                      (robot.platform_target2kinematic if robot else np.zeros(6))],
    }
    if parts is not None:
        parameters["covariance_parts"] = parts.summary(chain.instrument)
    if chain.uncertainty == "mc":
        parameters["mc_samples"] = int(chain.mc_samples)
        if isinstance(rng, (int, np.integer)):
            parameters["seed"] = int(rng)
    return parameters


def _frame_method(requested, layout, base_ids: list[str], platform_ids: list[str]) -> str:
    """Resolve the frame method: the requested one, else what the layout allows."""
    from ._rigid import on_circle

    if requested not in (None, "circle", "rigid"):
        raise MetrologyError(f"frame_method: expected circle or rigid, got {requested!r}")
    covered = layout is not None and set(base_ids) | set(platform_ids) <= set(layout.target_ids)
    if requested == "rigid":
        if layout is None:
            raise MetrologyError("frame_method rigid: needs the target layout (nominal positions)")
        if not covered:
            missing = sorted((set(base_ids) | set(platform_ids)) - set(layout.target_ids))
            raise MetrologyError(f"frame_method rigid: target {missing[0]!r} has no nominal position "
                                 "in the layout")
        return "rigid"
    if requested == "circle" or not covered:
        return "circle"
    circular = all(on_circle(layout.positions_for(ids)) for ids in (base_ids, platform_ids))
    return "circle" if circular else "rigid"


def _flag_bits(g: int, count, ok, degenerate, converged, first_present) -> np.ndarray:
    """Flag bits of ring ``g`` from its per-frame fit outcome, (F,) uint32."""
    bits = _GROUP_BITS[g]
    flags = np.where(count < 3, bits["too_few"], 0).astype(np.uint32)
    flags |= np.where(degenerate, bits["degenerate"], 0).astype(np.uint32)
    flags |= np.where(ok & ~first_present, bits["no_x"], 0).astype(np.uint32)
    flags |= np.where(ok & ~converged, bits["not_converged"], 0).astype(np.uint32)
    flags |= np.where(ok & (count == 3), bits["unchecked"], 0).astype(np.uint32)
    return flags


@dataclass(frozen=True, eq=False)
class _ChainResult:
    """The per-frame outputs of the pose chain, filled block by block (:func:`_derive_numpy`)."""

    poses: np.ndarray  # (F, 6), NaN where no pose
    covariance: np.ndarray | None  # (F, 6, 6)
    flags: np.ndarray  # (F,) uint32
    worst_target: np.ndarray  # (2, F): per ring, the target beyond the gate (-1 none)
    worst_ratio: np.ndarray  # (2, F): its residual in sigmas
    sigma_sources: np.ndarray  # [from export, from instrument] coordinate counts
    parts: CovarianceParts | None

    @classmethod
    def empty(cls, n_frames: int, uncertainty: str) -> _ChainResult:
        from ._uncertainty import CovarianceParts

        return cls(poses=np.empty((n_frames, 6)),  # every block writes its rows
                   covariance=None if uncertainty == "none" else np.empty((n_frames, 6, 6)),
                   flags=np.zeros(n_frames, dtype=np.uint32), worst_target=np.full((2, n_frames), -1),
                   worst_ratio=np.full((2, n_frames), np.nan), sigma_sources=np.zeros(2, dtype=np.int64),
                   parts=CovarianceParts.empty() if uncertainty == "linear" else None)


@dataclass(frozen=True, eq=False)
class _GroupBlock:
    """One group's targets, sigmas and fitted frame in one block of frames (component layout)."""

    points: np.ndarray  # (3, n, C)
    sigma: np.ndarray  # (3, n, C), per coordinate
    from_instrument: np.ndarray  # (3, n, C) bool: sigma from the instrument statement
    fit: object  # RingFit or RigidGroupFit
    frame: object  # RingFrame or the rigid fit's frame
    chi: np.ndarray  # (C,): sum of (fit residual / sigma)^2
    dof: np.ndarray  # (C,): residual degrees of freedom


def _derive_numpy(targets: _RunTargets, setup: _ChainSetup, split: bool = False) -> tuple:
    """Run the pose chain vectorised, in blocks of ``setup.chunk_frames`` frames.

    ``split``: also propagate the instrument statement's terms (:func:`_add_parts`) into the
    returned :class:`CovarianceParts` (linear propagation); else it holds the fit residuals only.

    Returns
    -------
    tuple
        ``poses, covariance, flags, worst_target, worst_ratio, sigma_sources, parts``
        (:class:`_ChainResult`).
    """
    result = _ChainResult.empty(targets.n_frames, setup.uncertainty)
    for start in range(0, targets.n_frames, setup.chunk_frames):  # blocks of frames, vectorised inside
        frames = slice(start, min(start + setup.chunk_frames, targets.n_frames))
        rings = [_fit_group(g, *targets.block(frames, group), setup, result, frames, split)
                 for g, group in enumerate(targets.groups())]
        _pose_block(rings, setup, result, frames, split)
    return (result.poses, result.covariance, result.flags, result.worst_target, result.worst_ratio,
            result.sigma_sources, result.parts)


def _fit_group(g: int, points: np.ndarray, exported_sigma: np.ndarray, setup: _ChainSetup,
               result: _ChainResult, frames: slice, split: bool) -> _GroupBlock:
    """Fit group ``g``'s frames in one block; flag and gate them into ``result``."""
    from ._circle import fit_rings, residual_gate
    from ._frames import ring_frame
    from ._rigid import fit_rigid, gate_ratios
    from ._uncertainty import target_sigma

    sigma, from_instrument = target_sigma(points, exported_sigma, setup.instrument)
    measured = np.isfinite(points).all(axis=0)
    result.sigma_sources[0] += int((~from_instrument & measured).sum())
    result.sigma_sources[1] += int((from_instrument & measured).sum())
    gate_sigma = np.sqrt((sigma**2).mean(axis=0))
    bits = _GROUP_BITS[g]
    if setup.nominal is None:
        fit = fit_rings(points, measured)
        frame = ring_frame(fit, points)
        result.flags[frames] |= _flag_bits(g, fit.count, fit.ok, fit.degenerate, fit.converged,
                                           frame.first_present)
        residual = np.sqrt(fit.normal_res**2 + fit.radial_res**2)  # -> (n, C)
        chi = np.nansum((residual / gate_sigma) ** 2, axis=0)
        dof = np.where(fit.ok & (fit.count > 3), 2 * fit.count - 6, 0)  # circle: 6 parameters
    else:  # closed form, no x target needed; 3 targets leave 3 residual dof
        fit = fit_rigid(points, measured, setup.nominal[g])
        frame = fit.frame
        result.flags[frames] |= np.where(fit.count < 3, bits["too_few"], 0).astype(np.uint32)
        result.flags[frames] |= np.where(fit.degenerate, bits["degenerate"], 0).astype(np.uint32)
        chi = np.nansum((fit.residual_mm / gate_sigma) ** 2, axis=0)
        dof = np.where(~fit.degenerate & (fit.count > 2), 3 * fit.count - 6, 0)  # rigid: 6
        residual = gate_ratios(fit, gate_sigma)  # normal-equivalent: already in sigmas
        gate_sigma = np.ones_like(gate_sigma)
    flagged, worst, ratio = residual_gate(residual.T, gate_sigma.T, setup.gate_k)
    result.flags[frames] |= np.where(flagged, bits["gate"], 0).astype(np.uint32)
    result.worst_target[g, frames] = np.where(flagged, worst, -1)
    result.worst_ratio[g, frames] = ratio
    if split and result.parts is not None:
        result.parts.add_distances(points, from_instrument & measured[None])
    return _GroupBlock(points, sigma, from_instrument, fit, frame, chi, dof)


def _pose_block(rings: list[_GroupBlock], setup: _ChainSetup, result: _ChainResult, frames: slice,
                split: bool) -> None:
    """Compose one block's poses from both groups' frames and propagate their covariance into ``result``."""
    from ._frames import compose, pose_jacobians
    from ._rigid import rigid_frame_jacobian
    from ._uncertainty import monte_carlo_covariance

    base, platform = rings
    chain = compose(base.frame, platform.frame, setup.base_k, setup.platform_k)
    block = np.concatenate([chain.position_mm, chain.angles_deg])  # -> (6, C)
    good = base.frame.ok & platform.frame.ok
    result.poses[frames] = np.where(good, block, np.nan).T
    if setup.uncertainty == "linear":
        if setup.nominal is None:
            propagate = functools.partial(_propagate_circles, chain, (base.fit, base.frame, base.points),
                                          (platform.fit, platform.frame, platform.points))
        else:
            jacobians = pose_jacobians(chain, rigid_frame_jacobian(base.fit),
                                       rigid_frame_jacobian(platform.fit))
            propagate = functools.partial(_propagate_rigid, list(jacobians))
        propagate(base.sigma, platform.sigma, out=result.covariance[frames])
        use = good & ((result.flags[frames] & np.uint32(SUSPECT_FLAGS)) == 0)
        if split:
            _add_parts(result.parts, result.covariance[frames], propagate,
                       (base.points, base.sigma, base.from_instrument),
                       (platform.points, platform.sigma, platform.from_instrument), setup.instrument, use)
        result.parts.add_residuals(base.chi + platform.chi, base.dof + platform.dof, use)
    elif setup.uncertainty == "mc":
        rect = setup.instrument.kind == "bound"
        result.covariance[frames] = monte_carlo_covariance(
            base.points, platform.points, base.sigma, platform.sigma, base.from_instrument & rect,
            platform.from_instrument & rect, setup.base_k, setup.platform_k, block, setup.mc_samples,
            setup.generator, nominal=setup.nominal)


def _propagate_circles(chain, base, platform, sigma_b, sigma_p, out=None) -> np.ndarray:
    """Pose covariance of circle frames from per-coordinate sigmas of both rings, (C, 6, 6) (into ``out``)."""
    from ._frames import pose_covariance

    return pose_covariance(chain, [(*base, sigma_b), (*platform, sigma_p)], out=out)


def _propagate_rigid(jacobians, sigma_b, sigma_p, out=None) -> np.ndarray:
    """Pose covariance of rigid frames from per-coordinate sigmas of both groups, (C, 6, 6) (into ``out``)."""
    from ._uncertainty import covariance_from_jacobian

    covariance = covariance_from_jacobian(jacobians, [sigma_b, sigma_p])
    if out is None:
        return covariance
    out[...] = covariance
    return out


def _add_parts(parts, total, propagate, base, platform, instrument, use) -> None:
    """Add one block's covariance and the instrument terms' parts of it (:func:`split_target_sigma`)."""
    from ._uncertainty import split_target_sigma

    (pb, _, ib), (pp, _, ip) = base, platform
    if not (ib.any() or ip.any()):
        parts.add(total, 0.0, 0.0, 0.0, use)
        return
    exported = bool((~ib & np.isfinite(pb)).any() or (~ip & np.isfinite(pp)).any())
    (cb, db, xb), (cp, dp, xp) = (split_target_sigma(p, i, instrument) for p, i in ((pb, ib), (pp, ip)))
    constant = propagate(cb, cp)
    if instrument.per_metre_mm == 0:
        parts.add(total, constant, 0.0, 0.0, use)
        return
    distance = propagate(db, dp)
    # the linear sum's cross term: propagated where export sigmas are the rest, else the remainder
    cross = propagate(xb, xp) if exported else total - constant - distance
    parts.add(total, constant, distance, cross, use)


def _distance_culprit(points_mm: np.ndarray, nominal_mm: np.ndarray) -> np.ndarray:
    """Target whose distances to the others deviate most from the nominal layout, (k,)."""
    measured = np.linalg.norm(points_mm[:, :, None] - points_mm[:, None, :], axis=-1)  # -> (k, n, n)
    expected = np.linalg.norm(nominal_mm[:, None] - nominal_mm[None, :], axis=-1)
    deviation = np.nansum(np.abs(measured - expected[None]), axis=2)
    return np.argmax(deviation, axis=1)


_GROUP_BITS = (
    {"too_few": FLAG_BASE_TOO_FEW, "degenerate": FLAG_BASE_DEGENERATE, "no_x": FLAG_BASE_NO_X_TARGET,
     "gate": FLAG_BASE_GATE, "not_converged": FLAG_BASE_NOT_CONVERGED, "unchecked": FLAG_BASE_UNCHECKED},
    {"too_few": FLAG_PLATFORM_TOO_FEW, "degenerate": FLAG_PLATFORM_DEGENERATE,
     "no_x": FLAG_PLATFORM_NO_X_TARGET, "gate": FLAG_PLATFORM_GATE,
     "not_converged": FLAG_PLATFORM_NOT_CONVERGED, "unchecked": FLAG_PLATFORM_UNCHECKED},
)


def _summarise(flags: np.ndarray, frame: np.ndarray, worst_target: np.ndarray, worst_ratio: np.ndarray,
               ids: tuple[list[str], list[str]], gate_k: float, named_by: str,
               fitted: str = "fitted circle") -> list[str]:
    """One line per flag bit that occurs, and per ring beyond the gate with its suspects."""
    lines = []
    total = flags.shape[0]
    for bit, reason in FLAG_REASONS.items():
        hit = (flags & np.uint32(bit)) != 0
        count = int(hit.sum())
        if count:
            first = int(frame[np.argmax(hit)])
            lines.append(f"{count} of {total} frames: {reason} (first: frame {first})")
    for g, group in enumerate(("base", "platform")):
        flagged = worst_target[g] >= 0
        if not flagged.any():
            continue
        counts = np.bincount(worst_target[g][flagged], minlength=len(ids[g]))
        first = int(np.argmax(flagged))
        suspects = ", ".join(f"{ids[g][i]} in {int(counts[i])}" for i in np.flatnonzero(counts))
        lines.append(f"{group} ring beyond the {gate_k:g} sigma gate in {int(flagged.sum())} frames "
                     f"(first: frame {int(frame[first])}, {worst_ratio[g][first]:.1f} sigma off the {fitted}"
                     f"); suspect target ({named_by}): {suspects}")
    return lines
