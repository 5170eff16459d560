"""What every report section shares: the inputs, the computed statistics and the number registry.

:class:`Context` computes each run's error statistics and ISO 9283 pose or path
characteristics once; the section builders (``_sec_*.py``) only read it.
Every number shown goes through :class:`Numbers` (:func:`format_value`) and is
recorded under a stable key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from metro.metrology import expanded_uncertainty

from ._exceptions import ReportError
from ._format import format_measurement, format_value
from ._inputs import ReportInputs, RunInput
from ._iso9283 import PathPerformance, PosePerformance, is_pose_test, path_performance, pose_performance
from ._metrics import ErrorStatistics
from ._model import Paragraph
from ._spec import Specification

DOF_KEYS: tuple[str, ...] = ("x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg")
DOF_NAMES: tuple[str, ...] = ("x", "y", "z", "alpha", "beta", "gamma")
DOF_TITLES: tuple[str, ...] = ("x", "y", "z", "α", "β", "γ")
DOF_HEADERS: tuple[str, ...] = ("x (mm)", "y (mm)", "z (mm)", "α (deg)", "β (deg)", "γ (deg)")
AS_FOUND, AS_LEFT = "as found", "after compensation"
# an iteration k >= 1 of closed-loop refinement: its stored error is against the command it
# executed (the learnt one), not the desired path, so it is no ISO 9283 "as found" run; the
# refinement section reports it against the desired trajectory
REFINED = "refinement iteration"


class Numbers:
    """Formats numbers and records them under stable keys."""

    def __init__(self) -> None:
        self.values: dict[str, str] = {}

    def __call__(self, key: str, value: float | int | None, unit: str) -> str:
        text = format_value(value, unit)
        self.values[key] = text
        return text

    def measurement(self, key: str, value: float | None, expanded_u: float | None,
                    unit: str) -> tuple[str, str]:
        """Format a value and its U (k = 2) after GUM 7.2.6; recorded as ``key/value`` and ``key/U``."""
        value_text, u_text = format_measurement(value, expanded_u, unit)
        self.values[f"{key}/value"], self.values[f"{key}/U"] = value_text, u_text
        return value_text, u_text


def attr(run: RunInput, *keys: str) -> Any:
    """Return the first of ``keys`` set (not empty) in the run attributes."""
    for key in keys:
        if key in run.attrs and run.attrs[key] not in (None, ""):
            return run.attrs[key]
    return None


def kind(run: RunInput) -> str:
    """Trajectory kind in lower case (``sine``, ``circle``, ``poses``...), ``""`` when unknown."""
    return str(attr(run, "trajectory_kind", "kind") or "").lower()


def amplitude_mm(run: RunInput) -> float | None:
    """Sine amplitude or circle radius in mm from the run attributes (or the commands of a circle)."""
    value = attr(run, "amplitude_mm", "radius_mm", "trajectory_amplitude_mm", "trajectory_radius_mm")
    if value is None and str(attr(run, "trajectory_amplitude_unit") or "mm") == "mm":
        value = attr(run, "trajectory_amplitude", "trajectory_radius")
    if value is not None:
        try:
            return float(value)
        except (TypeError, ValueError):
            return None
    if kind(run).startswith("circ") and run.commanded is not None:
        finite = np.all(np.isfinite(run.commanded), axis=1)
        if finite.any():
            return float(np.round(np.ptp(run.commanded[finite, 0]) / 2.0, 3))
    return None


def trajectory_text(run: RunInput) -> str:
    """Plain-language trajectory: ``sine in x, amplitude 20 mm``, ``circle in xy, radius 20 mm``."""
    k = kind(run)
    amplitude = amplitude_mm(run)
    size = "" if amplitude is None else f"{amplitude:g} mm"
    if k.startswith("sin"):
        axis = attr(run, "axis", "trajectory_axis") or "x"
        return f"sine in {axis}" + (f", amplitude {size}" if size else "")
    if k.startswith("circ"):
        plane = attr(run, "plane", "trajectory_plane") or "xy"
        return f"circle in {plane}" + (f", radius {size}" if size else "")
    if k:
        return k + (f", {size}" if size else "")
    return "not recorded"


def group_of(run: RunInput) -> str:
    """``as found``, ``after compensation`` (a compensated command measured again), or ``REFINED``."""
    if run.attrs.get("refinement_of") and int(run.attrs.get("refinement_iteration") or 0) >= 1:
        return REFINED
    return AS_LEFT if run.attrs.get("compensated_from") else AS_FOUND


def run_expanded_uncertainty(run: RunInput) -> np.ndarray | None:
    """U (k = 2) per frame and DOF of a run: stored, else from its covariance; shape (F, 6).

    ``metrology.expanded_uncertainty`` computes it from a covariance; this picks the run's.
    """
    if run.expanded_uncertainty is not None:
        return run.expanded_uncertainty
    if run.covariance is not None:
        return expanded_uncertainty(run.covariance)
    return None


def _as_rotation_covariance(poses: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Orientation block of pose covariances as that of a small rotation about the base x, y, z axes.

    ``R = Rz(γ) Ry(β) Rx(α)``: ``ω = E (α̇, β̇, γ̇)`` with ``E = [Rz Ry x̂, Rz ŷ, ẑ]``, so the
    rotation's covariance is ``E C E^T`` (finite at β = ±90 deg, where C of the Euler angles
    is not).

    Parameters
    ----------
    poses : numpy.ndarray, shape (F, 6)
    covariance : numpy.ndarray, shape (F, 6, 6)

    Returns
    -------
    numpy.ndarray, shape (F, 6, 6)
    """
    beta, gamma = np.radians(poses[:, 4]), np.radians(poses[:, 5])
    e = np.zeros((len(poses), 6, 6))
    e[:, :3, :3] = np.eye(3)
    e[:, 3, 3], e[:, 4, 3] = np.cos(gamma) * np.cos(beta), np.sin(gamma) * np.cos(beta)
    e[:, 5, 3] = -np.sin(beta)
    e[:, 3, 4], e[:, 4, 4] = -np.sin(gamma), np.cos(gamma)
    e[:, 5, 5] = 1.0
    return e @ covariance @ e.transpose(0, 2, 1)


def instrument_u(run: RunInput, rotation: bool = False) -> tuple[float, np.ndarray] | None:
    """Return the standard uncertainty of the measured pose over the usable frames.

    ``rotation``: the orientation's u about the base x, y, z axes (a small rotation, as the
    pose characteristics take the orientation deviation) instead of per Euler angle.

    Returns
    -------
    tuple or None
        ``u_position_mm``: square root of the largest eigenvalue of the mean 3×3
        position covariance (the worst direction), and ``u_dof`` (6,): the mean
        standard uncertainty per DOF (mm, deg).  ``None`` without uncertainties.
    """
    ok = run.usable
    mean = _mean_covariance(run, rotation)
    if mean is not None:
        u_pos = float(np.sqrt(max(np.linalg.eigvalsh(mean[:3, :3]).max(), 0.0)))
        return u_pos, np.sqrt(np.clip(np.diag(mean), 0.0, None))
    u = run_expanded_uncertainty(run)
    if u is not None and ok.any():
        finite = ok & np.all(np.isfinite(u), axis=1)
        if finite.any():
            u_dof = np.sqrt(np.mean((u[finite] / 2.0) ** 2, axis=0))
            return float(u_dof[:3].max()), u_dof
    return None


@dataclass(frozen=True)
class InstrumentTerm:
    """One line of the instrument's part of a budget: the pose's standard uncertainty due to one cause.

    Attributes
    ----------
    name : str
        The cause in plain words.
    kind : str
        ``"B"`` (a stated figure) or ``"A"`` (from the data).
    u_position_mm : float
        Standard uncertainty of the position in the worst direction, mm.
    u_dof : numpy.ndarray, shape (6,)
        Standard uncertainty per DOF (mm, deg).
    """

    name: str
    kind: str
    u_position_mm: float
    u_dof: np.ndarray


# above this chi-square quantile the fit residuals show more scatter than the stated target uncertainty
RESIDUAL_TEST_LEVEL = 0.95


def _share(part: np.ndarray, total: np.ndarray, direction: np.ndarray) -> tuple[float, np.ndarray]:
    """Share of the variance of ``part`` in ``total``: along ``direction`` (position) and per DOF."""
    pos = float(direction @ total[:3, :3] @ direction)
    share_pos = float(direction @ part[:3, :3] @ direction) / pos if pos > 0 else 0.0
    diag = np.diag(total)
    with np.errstate(invalid="ignore", divide="ignore"):
        share_dof = np.where(diag > 0, np.diag(part) / np.where(diag > 0, diag, 1.0), 0.0)
    return min(max(share_pos, 0.0), 1.0), np.clip(share_dof, 0.0, 1.0)


def instrument_terms(run: RunInput, rotation: bool = False) -> list[InstrumentTerm] | None:
    """Return the instrument's contributions to the uncertainty of the measured pose, split by cause.

    The total is :func:`instrument_u`. Where the pose derivation stored the parts of
    the pose covariance (``RunInput.covariance_parts``), the total is split into the
    instrument's constant term a, its distance term b·L, their cross term (the statement
    adds them linearly: 2·u_a·u_b for targets at one distance) and the per-target
    uncertainties of the export, by their parts of the mean covariance (in the total's
    worst direction for the position; per DOF); the parts add up to the total variance,
    so the lines combine in quadrature to the total.  The target-fit residuals add a
    line: none when their chi-square is consistent with the stated target
    uncertainty (level ``RESIDUAL_TEST_LEVEL``), else the excess ``(s0² − 1)`` of the
    variance.

    Returns
    -------
    list of InstrumentTerm or None
        ``None`` without pose uncertainties.
    """
    base = instrument_u(run, rotation)
    if base is None:
        return None
    u_pos, u_dof = base
    parts = run.covariance_parts or {}
    if not parts or not int(parts.get("frames") or 0):
        return [InstrumentTerm("instrument (pose covariance)", "B", u_pos, u_dof)]
    total = np.asarray(parts["total"], dtype=float)
    mean = _mean_covariance(run, rotation)
    direction = np.linalg.eigh(mean[:3, :3] if mean is not None else total[:3, :3])[1][:, -1]
    a_um = 1000.0 * float(parts.get("instrument_constant_mm") or 0.0)
    b_um = 1000.0 * float(parts.get("instrument_per_metre_mm") or 0.0)
    distance_m = parts.get("mean_target_distance_m")
    at = f" × {float(distance_m):.2f} m" if distance_m is not None else ""
    named = (("instrument_constant", f"instrument: constant a = {a_um:g} µm"),
             ("instrument_distance", f"instrument: distance b·L = {b_um:g} µm/m{at}"),
             ("instrument_linear_sum", "instrument: cross term 2·a·b·L"),
             ("export", "export: per-target uncertainties"))
    out = []
    for key, name in named:
        if key not in parts:
            continue
        share_pos, share_dof = _share(np.asarray(parts[key], dtype=float), total, direction)
        if share_pos <= 1e-9 and not (share_dof > 1e-9).any():
            continue
        out.append(InstrumentTerm(name, "B", u_pos * float(np.sqrt(share_pos)), u_dof * np.sqrt(share_dof)))
    dof = int(parts.get("fit_residual_dof") or 0)
    if dof > 0:
        # the chi-square quantile from scipy.special (scipy.stats costs 1.5 s to import)
        from scipy.special import chdtri

        chi_square = float(parts.get("fit_residual_chi_square") or 0.0)
        s0_sq = chi_square / dof
        excess = s0_sq - 1.0 if chi_square > chdtri(dof, 1.0 - RESIDUAL_TEST_LEVEL) else 0.0
        verdict = "more scatter than stated" if excess > 0 else "consistent"
        out.append(InstrumentTerm(f"target fit residuals: s0 = {np.sqrt(s0_sq):.2f}, ν = {dof}, {verdict}",
                                  "A", u_pos * float(np.sqrt(excess)), u_dof * float(np.sqrt(excess))))
    return out


def _mean_covariance(run: RunInput, rotation: bool = False) -> np.ndarray | None:
    """Mean 6×6 pose covariance over the usable frames with a finite covariance (see ``instrument_u``)."""
    ok = run.usable
    if run.covariance is None or not ok.any():
        return None
    cov = run.covariance[ok]
    finite = np.all(np.isfinite(cov.reshape(len(cov), -1)), axis=1)
    if not finite.any():
        return None
    cov = cov[finite]
    if rotation:
        cov = _as_rotation_covariance(run.measured[ok][finite], cov)
    return cov.mean(axis=0)


def missing_paragraphs(missing: list[str]) -> list[Paragraph]:
    """One "Missing: ..." paragraph per item."""
    return [Paragraph(f"Missing: {m}.", "missing") for m in missing]


@dataclass(frozen=True)
class Metadata:
    """Campaign metadata the certificate shows, with "not stated" for what is absent."""

    values: Mapping[str, Any]

    def get(self, *keys: str, default: str = "not stated") -> str:
        """Return the first of ``keys`` that is set, as text."""
        for key in keys:
            value = self.values.get(key)
            if value not in (None, ""):
                return str(value)
        return default


class Context:
    """The inputs and everything computed from them once.

    Attributes
    ----------
    inputs : ReportInputs
    spec : Specification
    num : Numbers
    stats : dict
        Run name -> ErrorStatistics (runs with commands).
    paths : dict
        Run name -> PathPerformance (periodic runs).
    poses : dict
        Run name -> PosePerformance (runs of repeated commanded poses).
    problems : dict
        Run name -> why no ISO 9283 characteristic could be computed.
    """

    def __init__(self, inputs: ReportInputs, spec: Specification) -> None:
        self.inputs = inputs
        self.spec = spec
        self.meta = Metadata(inputs.metadata)
        self.num = Numbers()
        self.stats: dict[str, ErrorStatistics] = {}
        self.paths: dict[str, PathPerformance] = {}
        self.poses: dict[str, PosePerformance] = {}
        self.problems: dict[str, str] = {}
        for run in inputs.runs:
            if run.error is not None:
                self.stats[run.name] = ErrorStatistics.from_errors(run.error, run.usable)
            if run.measured is None:
                self.problems[run.name] = "no poses"
            elif run.usable.sum() <= 3:
                self.problems[run.name] = f"only {int(run.usable.sum())} usable frame(s)"
            elif not kind(run).startswith(("sin", "circ")) and is_pose_test(run.commanded, run.usable):
                try:
                    self.poses[run.name] = pose_performance(run.measured, run.commanded, run.usable)
                except ReportError as exc:
                    self.problems[run.name] = str(exc)
            else:
                try:
                    self.paths[run.name] = path_performance(run.time_s, run.measured, run.commanded,
                                                            run.usable, run.attrs)
                except ReportError as exc:
                    self.problems[run.name] = str(exc)

    def run(self, name: str) -> RunInput:
        """Return the run called ``name``."""
        return self.inputs.run(name)
