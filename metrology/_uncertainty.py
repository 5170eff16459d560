"""Target uncertainty model and pose covariance propagation (GUM: JCGM 100/101/102).

First order: the analytic Jacobian of the whole chain (circle fits -> frames ->
platform2base -> Euler angles) from :mod:`metrology._frames`, ``C = J S J^T`` with
``S`` the diagonal target covariance. Monte Carlo (JCGM 101): the target
coordinates are drawn from their distributions (normal for standard
uncertainties, rectangular when the instrument figure is read as a bound) and the
chain is rerun for every draw.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ._circle import fit_rings
from ._exceptions import CampaignError, MetrologyError
from ._frames import compose, ring_frame
from ._rigid import rigid_frames

COVERAGE_FACTOR = 2.0


@dataclass(frozen=True)
class InstrumentModel:
    """Per-coordinate target uncertainty from an instrument specification ``a + b L``.

    ``L`` is the target's distance from the camera-frame origin in metres. The
    figure is used as a standard uncertainty (``kind="standard"``) or read as the
    half-width of a rectangular distribution (``kind="bound"``: ``u = value/sqrt(3)``).

    Attributes
    ----------
    constant_mm : float
        ``a`` in mm (default 0.005 mm = 5 um, MoveInspect XR).
    per_metre_mm : float
        ``b`` in mm per metre of distance (default 0.010 mm/m).
    kind : {"standard", "bound"}
        How the figure is read.
    name : str
        Instrument name, recorded with the assumption ("not stated" unless named: the
        default figure is a typical photogrammetry specification, not a claim about the instrument).
    """

    constant_mm: float = 0.005
    per_metre_mm: float = 0.010
    kind: Literal["standard", "bound"] = "standard"
    name: str = "not stated"

    def __post_init__(self) -> None:
        if self.kind not in ("standard", "bound"):
            raise MetrologyError(f"instrument kind: expected 'standard' or 'bound', got {self.kind!r}")
        if not (self.constant_mm >= 0 and self.per_metre_mm >= 0):
            raise MetrologyError("instrument: constant_mm and per_metre_mm must be >= 0")

    @property
    def divisor(self) -> float:
        """1 for a standard uncertainty, sqrt(3) for a rectangular bound."""
        return math.sqrt(3.0) if self.kind == "bound" else 1.0

    def figure_mm(self, xyz_mm: np.ndarray) -> np.ndarray:
        """Specification value ``a + b L`` for points (3, ...) in component layout."""
        distance_m = np.sqrt((np.asarray(xyz_mm) ** 2).sum(axis=0)) / 1000.0
        return self.constant_mm + self.per_metre_mm * distance_m

    def standard_uncertainty_mm(self, xyz_mm: np.ndarray) -> np.ndarray:
        """Per-coordinate standard uncertainty for points (3, ...) -> (...)."""
        return self.figure_mm(xyz_mm) / self.divisor

    def assumption(self) -> dict:
        """JSON-serialisable record of the assumption (stored in the campaign)."""
        return {"source": "export sigmas where present, else instrument specification",
                "instrument": self.name, "constant_mm": self.constant_mm,
                "per_metre_mm": self.per_metre_mm,
                "distance": "target distance from the camera-frame origin",
                "kind": self.kind, "divisor": self.divisor, "coverage_factor": COVERAGE_FACTOR}


def instrument_from_assumption(assumption: Mapping[str, Any] | None) -> InstrumentModel:
    """Rebuild the :class:`InstrumentModel` recorded in a campaign (default if none).

    Parameters
    ----------
    assumption : mapping or None
        The ``uncertainty_assumption`` metadata (:meth:`InstrumentModel.assumption`).

    Returns
    -------
    InstrumentModel
    """
    if not assumption:
        return InstrumentModel()
    try:
        return InstrumentModel(constant_mm=float(assumption["constant_mm"]),
                               per_metre_mm=float(assumption["per_metre_mm"]),
                               kind=str(assumption.get("kind", "standard")),
                               name=str(assumption.get("instrument", InstrumentModel.name)))
    except (KeyError, TypeError, ValueError) as exc:
        raise CampaignError(f"metadata uncertainty_assumption: unreadable ({exc})") from None


def target_sigma(xyz: np.ndarray, exported_sigma: np.ndarray, instrument: InstrumentModel
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per-coordinate standard uncertainties: the export's where present, else the instrument's.

    Parameters
    ----------
    xyz, exported_sigma : numpy.ndarray, shape (3, n, C)
        Points and exported sigmas (NaN where none) in component layout.
    instrument : InstrumentModel
        Fallback specification.

    Returns
    -------
    sigma : numpy.ndarray, shape (3, n, C)
    from_instrument : numpy.ndarray, shape (3, n, C), bool
    """
    from_instrument = ~(np.isfinite(exported_sigma) & (exported_sigma > 0))
    fallback = np.broadcast_to(instrument.standard_uncertainty_mm(xyz), xyz.shape)
    return np.where(from_instrument, fallback, exported_sigma), from_instrument


def covariance_from_jacobian(jacobians: list[np.ndarray], sigmas: list[np.ndarray]) -> np.ndarray:
    """``C = sum_g J_g diag(sigma_g^2) J_g^T``.

    Parameters
    ----------
    jacobians : list of numpy.ndarray, each shape (C, 6, 3 n_g)
        Pose Jacobians per ring (column ``3 i + k``: coordinate ``k`` of target ``i``).
    sigmas : list of numpy.ndarray, each shape (3, n_g, C)
        Per-coordinate standard uncertainties (component layout; NaN contributes 0).

    Returns
    -------
    numpy.ndarray, shape (C, 6, 6)
    """
    cov = None
    for jac, sig in zip(jacobians, sigmas, strict=True):
        scale = np.nan_to_num(sig).transpose(2, 1, 0).reshape(sig.shape[2], -1)  # -> (C, 3 n)
        scaled = jac * scale[:, None, :]
        term = np.matmul(scaled, scaled.transpose(0, 2, 1))
        cov = term if cov is None else cov + term
    return cov


def monte_carlo_covariance(base_points: np.ndarray, platform_points: np.ndarray,
                           base_sigma: np.ndarray, platform_sigma: np.ndarray,
                           base_rectangular: np.ndarray, platform_rectangular: np.ndarray,
                           base_target2kinematic: np.ndarray, platform_target2kinematic: np.ndarray,
                           reference_poses: np.ndarray, samples: int, rng: np.random.Generator,
                           batch_frames: int = 200_000, *,
                           nominal: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Monte Carlo pose covariance (JCGM 101): redraw the targets, rerun the chain.

    Parameters
    ----------
    base_points, platform_points : numpy.ndarray, shape (3, n_g, C)
        Measured targets (NaN for missing) in component layout.
    base_sigma, platform_sigma : numpy.ndarray, shape (3, n_g, C)
        Standard uncertainties.
    base_rectangular, platform_rectangular : numpy.ndarray of bool, shape (3, n_g, C)
        Draw from a rectangular distribution (the instrument figure read as a bound).
    base_target2kinematic, platform_target2kinematic : numpy.ndarray, shape (4, 4)
        Fixed transforms.
    reference_poses : numpy.ndarray, shape (6, C)
        Poses from the measured targets (angles are unwrapped around them).
    samples : int
        Draws per frame (M).
    rng : numpy.random.Generator
        Source of the draws.
    batch_frames : int
        ``M x frames`` evaluated per batch (memory bound).
    nominal : tuple of two numpy.ndarray (n_g, 3), optional
        Layout positions of the base and platform targets: rigid frames
        (:mod:`metrology._rigid`) instead of circle frames.

    Returns
    -------
    numpy.ndarray, shape (C, 6, 6)
    """
    if samples < 2:
        raise MetrologyError(f"mc_samples: need at least 2 draws, got {samples}")
    n_frames = base_points.shape[-1]
    cov = np.full((n_frames, 6, 6), np.nan)
    step = max(1, batch_frames // samples)
    for start in range(0, n_frames, step):  # batches of frames, each vectorised over M x frames
        sl = slice(start, min(start + step, n_frames))
        width = sl.stop - sl.start
        drawn = []
        for points, sigma, rect in ((base_points, base_sigma, base_rectangular),
                                    (platform_points, platform_sigma, platform_rectangular)):
            shape = points.shape[:2] + (samples, width)
            normal = rng.standard_normal(shape)
            uniform = rng.uniform(-math.sqrt(3.0), math.sqrt(3.0), shape)  # unit-variance rectangular
            noise = np.where(rect[:, :, None, sl], uniform, normal) * sigma[:, :, None, sl]
            drawn.append((points[:, :, None, sl] + noise).reshape(points.shape[:2] + (samples * width,)))
        frames = []
        for g, points in enumerate(drawn):
            if nominal is not None:
                frames.append(rigid_frames(points, nominal[g]))
                continue
            fit = fit_rings(points, np.isfinite(points).all(axis=0))
            frames.append(ring_frame(fit, points))
        chain = compose(frames[0], frames[1], base_target2kinematic, platform_target2kinematic)
        poses = np.concatenate([chain.position_mm, chain.angles_deg]).reshape(6, samples, width)
        deviation = poses - reference_poses[:, None, sl]
        deviation[3:] = (deviation[3:] + 180.0) % 360.0 - 180.0
        deviation -= deviation.mean(axis=1, keepdims=True)
        for a in range(6):
            for b in range(a, 6):
                value = (deviation[a] * deviation[b]).sum(axis=0) / (samples - 1)
                cov[sl, a, b] = value
                cov[sl, b, a] = value
    return cov


def expanded_uncertainty(covariance: np.ndarray, k: float = COVERAGE_FACTOR) -> np.ndarray:
    """Return the expanded uncertainty ``U = k sqrt(diag(C))`` per DOF.

    Parameters
    ----------
    covariance : numpy.ndarray, shape (F, 6, 6)
    k : float
        Coverage factor (2: about 95 % for a normal distribution).

    Returns
    -------
    numpy.ndarray, shape (F, 6)
    """
    return k * np.sqrt(np.maximum(np.diagonal(covariance, axis1=1, axis2=2), 0.0))


def split_target_sigma(xyz: np.ndarray, from_instrument: np.ndarray, instrument: InstrumentModel
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split the instrument statement into per-coordinate "sigmas" whose pose covariances add up.

    The statement gives ``sigma = (a + b L) / d`` per coordinate: its two terms add
    linearly (fully correlated), so ``sigma^2 = (a/d)^2 + (b L/d)^2 + 2 (a/d)(b L/d)``.
    The pose covariance is linear in the target variances, so the covariances
    propagated from ``a/d``, ``b L/d`` and ``sqrt(2 a b L)/d`` add up to the one
    propagated from ``sigma``.  Coordinates whose sigma comes from the export get 0.

    Parameters
    ----------
    xyz : numpy.ndarray, shape (3, n, C)
        Target coordinates (mm).
    from_instrument : numpy.ndarray of bool, shape (3, n, C)
        Coordinates whose sigma is the instrument model's.
    instrument : InstrumentModel

    Returns
    -------
    constant, distance, cross : numpy.ndarray, shape (3, n, C)
        ``a/d``, ``b L/d`` and ``sqrt(2 a b L)/d`` in mm (0 for export sigmas and missing targets).
    """
    distance_m = np.nan_to_num(np.sqrt((np.asarray(xyz) ** 2).sum(axis=0)) / 1000.0)   # -> (n, C)
    use = from_instrument & np.isfinite(xyz)
    constant = np.where(use, instrument.constant_mm / instrument.divisor, 0.0)
    distance = np.where(use, instrument.per_metre_mm * distance_m[None] / instrument.divisor, 0.0)
    return constant, distance, np.sqrt(2.0 * constant * distance)


@dataclass
class CovarianceParts:
    """Sums over frames of the pose covariance and its parts (the instrument's terms).

    Filled frame block by frame block while poses are derived
    (:func:`metrology.derive_poses`): the fit residuals over every frame, the
    covariance parts over a sample of frames spread over the run (two more
    propagations each); :meth:`summary` gives the mean of each part, stored with
    the pose parameters.
    """

    total: np.ndarray
    constant: np.ndarray
    distance: np.ndarray
    cross: np.ndarray
    frames: int = 0
    distance_m_sum: float = 0.0
    distance_count: int = 0
    chi_square: float = 0.0
    dof: int = 0
    sampled: int = 0

    @classmethod
    def empty(cls) -> CovarianceParts:
        """No frame yet."""
        return cls(np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 6)))

    def add(self, total: np.ndarray, constant: np.ndarray, distance: np.ndarray, cross: np.ndarray,
            use: np.ndarray) -> None:
        """Add frames ``use`` of (C, 6, 6) covariances (the parts broadcast to it)."""
        finite = use & np.all(np.isfinite(total.reshape(len(total), -1)), axis=1)
        if not finite.any():
            return
        self.total += total[finite].sum(axis=0)
        self.constant += np.broadcast_to(constant, total.shape)[finite].sum(axis=0)
        self.distance += np.broadcast_to(distance, total.shape)[finite].sum(axis=0)
        self.cross += np.broadcast_to(cross, total.shape)[finite].sum(axis=0)
        self.frames += int(finite.sum())

    def add_distances(self, xyz_mm: np.ndarray, from_instrument: np.ndarray) -> None:
        """Record the distances (m) of the targets whose sigma is the instrument model's."""
        distance_m = np.sqrt((np.asarray(xyz_mm) ** 2).sum(axis=0)) / 1000.0   # -> (n, C)
        use = from_instrument.all(axis=0) & np.isfinite(distance_m)
        self.distance_m_sum += float(distance_m[use].sum())
        self.distance_count += int(use.sum())

    def add_residuals(self, normalised_sq: np.ndarray, dof: np.ndarray, use: np.ndarray) -> None:
        """Add sum over targets of (residual / sigma)^2 per frame (C,) with its degrees of freedom."""
        keep = use & (dof > 0) & np.isfinite(normalised_sq)
        self.chi_square += float(normalised_sq[keep].sum())
        self.dof += int(dof[keep].sum())

    def adopt_split(self, other: CovarianceParts, sampled: int) -> None:
        """Take the covariance parts and target distances of ``other`` (a sample of the frames)."""
        self.total, self.constant, self.distance, self.cross = (other.total, other.constant, other.distance,
                                                                other.cross)
        self.frames = other.frames
        self.distance_m_sum, self.distance_count = other.distance_m_sum, other.distance_count
        self.sampled = sampled

    def summary(self, instrument: InstrumentModel) -> dict:
        """Mean parts over the frames and the instrument figure split (JSON-serialisable, with units)."""
        n = max(self.frames, 1)
        total, constant, distance, cross = (v / n for v in (self.total, self.constant, self.distance,
                                                             self.cross))
        return {
            "unit": "mm² (x, y, z), deg² (alpha, beta, gamma), mm·deg: mean pose covariance over the frames",
            "frames": int(self.frames),
            "frames_note": "covariance parts: mean over frames spread over the run (at most 256) with a "
                           "usable pose; fit residuals: every frame with a usable pose",
            "total": total.tolist(),
            "instrument_constant": constant.tolist(),
            "instrument_distance": distance.tolist(),
            "instrument_linear_sum": cross.tolist(),
            "export": (total - constant - distance - cross).tolist(),
            "mean_target_distance_m": (self.distance_m_sum / self.distance_count
                                       if self.distance_count else None),
            "fit_residual_chi_square": float(self.chi_square),
            "fit_residual_dof": int(self.dof),
            "instrument_constant_mm": float(instrument.constant_mm),
            "instrument_per_metre_mm": float(instrument.per_metre_mm),
            "instrument_kind": instrument.kind,
        }
