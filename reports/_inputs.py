"""What a report is built from: one campaign's runs as plain arrays.

:func:`reports.build_report` reads these from a campaign HDF5 file
(:func:`inputs_from_campaign`); tests and scripts may build them directly.
Every piece a report section needs is optional: a section whose data is absent
says so instead of failing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ._exceptions import ReportError

if TYPE_CHECKING:  # models (torch) loads only when a report has a model
    from metro.models import TrainingHistory


@dataclass(frozen=True)
class SourceFile:
    """An input file named in the report header, with its SHA-256."""

    path: str
    sha256: str


@dataclass(frozen=True, eq=False)
class RunInput:
    """One recorded run, every array on the pose time base.

    Attributes
    ----------
    name : str
        Run name in the campaign.
    attrs : Mapping
        Run attributes (``trajectory_kind``, ``amplitude_mm``, ``period_s``, ...).
    time_s : numpy.ndarray or None, shape (F,)
        Pose times in seconds; ``None`` when the run holds no poses.
    measured : numpy.ndarray or None, shape (F, 6)
        Measured platform2base poses (mm, deg).
    commanded : numpy.ndarray or None, shape (F, 6)
        Commanded poses at the pose times; ``None`` when the run holds no commands.
    valid : numpy.ndarray or None, shape (F,)
        Frames usable for statistics (valid pose, inside the commanded span);
        ``None``: frames without flags.
    flags : numpy.ndarray or None, shape (F,)
        Per-frame flag bits (0 = good).
    flag_reasons : Mapping[int, str]
        Flag bit -> reason.
    expanded_uncertainty : numpy.ndarray or None, shape (F, 6)
        Expanded uncertainty U (k = 2) per frame and DOF.
    covariance : numpy.ndarray or None, shape (F, 6, 6)
        Pose covariance per frame.
    truth : numpy.ndarray or None, shape (F, 6)
        Ground-truth poses (simulated runs only).
    predictions : Mapping[str, numpy.ndarray]
        Model name -> predicted pose error (F, 6).
    sources : tuple of SourceFile
        Files the run was ingested from.
    covariance_parts : Mapping or None
        The pose covariance's parts as stored at pose time (``metrology.derive_poses``:
        mean over the frames of the total, the instrument's constant and distance
        terms, the export's per-target part, and the target-fit residual chi-square);
        ``None`` when not recorded.
    """

    name: str
    attrs: Mapping[str, Any] = field(default_factory=dict)
    time_s: np.ndarray | None = None
    measured: np.ndarray | None = None
    commanded: np.ndarray | None = None
    valid: np.ndarray | None = None
    flags: np.ndarray | None = None
    flag_reasons: Mapping[int, str] = field(default_factory=dict)
    expanded_uncertainty: np.ndarray | None = None
    covariance: np.ndarray | None = None
    truth: np.ndarray | None = None
    predictions: Mapping[str, np.ndarray] = field(default_factory=dict)
    sources: tuple[SourceFile, ...] = ()
    covariance_parts: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.time_s is None or self.measured is None:
            if self.time_s is not None or self.measured is not None:
                raise ReportError(f"run {self.name}: time_s and measured must be given together")
            return
        time_s = np.asarray(self.time_s, dtype=float).reshape(-1)
        n = time_s.shape[0]
        object.__setattr__(self, "time_s", time_s)
        for name, shape in (("measured", (n, 6)), ("commanded", (n, 6)), ("truth", (n, 6)),
                            ("expanded_uncertainty", (n, 6)), ("covariance", (n, 6, 6))):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=float)
            if arr.shape != shape:
                raise ReportError(f"run {self.name}: field {name} has shape {arr.shape}, expected {shape}")
            object.__setattr__(self, name, arr)
        for name, dtype in (("valid", bool), ("flags", np.uint32)):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value).astype(dtype).reshape(-1)
            if arr.shape != (n,):
                raise ReportError(f"run {self.name}: field {name} has shape {arr.shape}, expected {(n,)}")
            object.__setattr__(self, name, arr)
        for model, pred in self.predictions.items():
            if np.shape(pred) != (n, 6):
                raise ReportError(f"run {self.name}: prediction {model} has shape {np.shape(pred)}, "
                                  f"expected {(n, 6)}")

    @property
    def n_frames(self) -> int:
        """Number of pose frames (0 when the run holds no poses)."""
        return 0 if self.time_s is None else int(self.time_s.shape[0])

    @property
    def usable(self) -> np.ndarray:
        """Frames used for statistics, shape (F,) bool.

        ``valid`` where given (for campaign runs the error series' ``valid``: the
        frames ``metro evaluate`` scores), else frames without any flag; always
        with a finite measured pose (and command, when there are commands).
        """
        if self.valid is not None:
            mask = self.valid.copy()
        elif self.flags is not None:
            mask = self.flags == 0
        else:
            mask = np.ones(self.n_frames, dtype=bool)
        if self.measured is not None:
            mask &= np.all(np.isfinite(self.measured), axis=1)
        if self.commanded is not None:
            mask &= np.all(np.isfinite(self.commanded), axis=1)
        return mask

    @property
    def error(self) -> np.ndarray | None:
        """Pose error measured - commanded (F, 6), or ``None`` without commands."""
        if self.measured is None or self.commanded is None:
            return None
        return self.measured - self.commanded


@dataclass(frozen=True)
class CompensationPair:
    """A run measured before and after compensation (same nominal trajectory)."""

    label: str
    before: str          # run name
    after: str           # run name
    method: str = ""


@dataclass(frozen=True, eq=False)
class PredictedCompensation:
    """A compensated command's residual error as predicted by the model (not measured).

    Attributes
    ----------
    run : str
        The run whose desired trajectory was compensated.
    method : str
        Compensation method (``dual-loop``, ``iterative``, ...).
    time_s : numpy.ndarray, shape (N,)
    residual : numpy.ndarray, shape (N, 6)
        ``commanded + predicted_error - desired``: the error the model says remains.
    """

    run: str
    method: str
    time_s: np.ndarray
    residual: np.ndarray


@dataclass(frozen=True)
class CalibrationParameter:
    """One identified parameter correction with its standard uncertainty."""

    name: str
    value_mm: float
    standard_uncertainty_mm: float        # NaN when not identifiable
    identifiable: bool = True


@dataclass(frozen=True)
class CalibrationInput:
    """Identified kinematic parameters and the identifiability summary.

    Built from the JSON summary of ``kinematics.CalibrationResult.summary()``
    (:meth:`from_summary`).
    """

    parameters: tuple[CalibrationParameter, ...]
    n_poses: int = 0
    converged: bool = True
    reason: str = ""
    rms_residual_before_mm: float = float("nan")
    rms_residual_after_mm: float = float("nan")
    chi2_reduced: float = float("nan")
    rank: int = 0
    condition_number: float = float("nan")
    noise_amplification: float = float("nan")
    null_combinations: tuple[str, ...] = ()
    gauge: str = ""

    @classmethod
    def from_summary(cls, summary: Mapping[str, Any]) -> CalibrationInput:
        """Read a calibration summary mapping (``CalibrationResult.summary()``).

        Parameters
        ----------
        summary : Mapping

        Returns
        -------
        CalibrationInput
        """

        def num(value: Any) -> float:
            return float("nan") if value is None else float(value)

        try:
            params = tuple(
                CalibrationParameter(name, num(p["value_mm"]), num(p.get("standard_uncertainty_mm")),
                                     bool(p.get("identifiable", True)))
                for name, p in summary["parameters"].items())
            ident = summary.get("identifiability", {})
            return cls(
                parameters=params, n_poses=int(summary.get("n_poses", 0)),
                converged=bool(summary.get("converged", True)), reason=str(summary.get("reason", "")),
                rms_residual_before_mm=num(summary.get("rms_residual_before_mm")),
                rms_residual_after_mm=num(summary.get("rms_residual_after_mm")),
                chi2_reduced=num(summary.get("chi2_reduced")), rank=int(ident.get("rank", 0)),
                # the fit that was made (the estimated parameters), as `metro calibrate` prints it;
                # calibrations stored before the parameter subset existed have only the full design's
                condition_number=num(ident.get("subset_condition_number", ident.get("condition_number"))),
                noise_amplification=num(ident.get("noise_amplification")),
                null_combinations=tuple(ident.get("null_combinations", ())),
                gauge=str(ident.get("gauge", "")))
        except (KeyError, TypeError, ValueError) as exc:
            raise ReportError(f"calibration summary: missing or malformed field {exc}") from None


@dataclass(frozen=True, eq=False)
class ReportInputs:
    """Everything a report is built from.

    Attributes
    ----------
    campaign_path : str
        The campaign file (named in the header).
    metadata : Mapping
        Campaign metadata: campaign, operator, lab, instrument, uncertainty_assumption, robot_toml.
    runs : tuple of RunInput
    histories : tuple of (str, models.TrainingHistory)
        Model name and the training history stored in its checkpoint.
    compensation : tuple of CompensationPair
        Runs measured before and after compensation.
    predicted_compensation : tuple of PredictedCompensation
        Compensated commands with the model's predicted residual.
    calibration : CalibrationInput or None
    sources : tuple of SourceFile
        Files outside the runs (the campaign file itself, a model checkpoint).
    training_runs : Mapping[str, tuple of str]
        Model name -> runs it was trained on (their scores are not test scores).
    refinement : Mapping[str, tuple of metrology.RefinementStep]
        Desired trajectory of a closed-loop refinement -> its measured iterations
        (``metrology.refinement_history``), in order.
    """

    campaign_path: str
    metadata: Mapping[str, Any] = field(default_factory=dict)
    runs: tuple[RunInput, ...] = ()
    histories: tuple[tuple[str, TrainingHistory], ...] = ()
    compensation: tuple[CompensationPair, ...] = ()
    predicted_compensation: tuple[PredictedCompensation, ...] = ()
    calibration: CalibrationInput | None = None
    sources: tuple[SourceFile, ...] = ()
    training_runs: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    refinement: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)

    def run(self, name: str) -> RunInput:
        """Return the run called ``name``."""
        for run in self.runs:
            if run.name == name:
                return run
        raise ReportError(f"{self.campaign_path}: no run named {name!r}")


