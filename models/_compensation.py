"""Pre-compensation: new commanded trajectories from a predicted error (docs/compensation.md).

Four methods, all returning a :class:`CompensationResult` with one commanded pose
per desired pose:

``dual-loop``
    The paper's strategy: predict the error along the desired trajectory, fit it
    per DOF at the trajectory's fundamental frequency (``a sin + b cos + c`` by
    default, or the paper's in-phase amplitude + offset) and subtract the fit.
``iterative``
    Fixed-point iteration ``q <- q - relaxation * (q + e(q) - desired)`` on any
    error model ``e`` (learned predictor or calibrated kinematics), for any shape.
``calibrated``
    Exact model-based inversion: the leg lengths the calibrated robot needs for
    the desired poses, expressed as the equivalent nominal-IK pose command.
``calibrated+residual``
    ``calibrated`` as the start of ``iterative`` on calibrated model + residual
    model (a predictor trained on what remains after calibration).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, cast

import numpy as np
from numpy.typing import ArrayLike

from metro.core import POSE_COLUMNS, atomic_path
from metro.kinematics import (
    StewartPlatform,
    Trajectory,
    check_poses,
    command_lengths,
    predict_reached_poses,
    solve_forward,
)

from ._exceptions import ModelError

COMPENSATION_METHODS: tuple[str, ...] = ("dual-loop", "iterative", "calibrated", "calibrated+residual")
DUAL_LOOP_FORMS: tuple[str, ...] = ("phase-aware", "amplitude-offset")


class CompensationError(ModelError):
    """A compensation request is invalid or its result would be unsafe to command."""


class ErrorModel(Protocol):
    """Anything that predicts the pose error (measured - commanded) along commands.

    A model may also state ``context_samples`` (int: its error at sample i depends on
    the commands at samples i - k ... i only) and accept ``predict(..., rows=...)``
    (predict at those samples only): :func:`fixed_point` then re-predicts only where a
    command changed.  :class:`~models.Predictor`, :class:`KinematicErrorModel` and
    :class:`SumErrorModel` do.
    """

    def predict(self, time_s: np.ndarray, commanded: np.ndarray) -> np.ndarray:
        """Return the (N, 6) predicted error for (N,) times and (N, 6) commands."""


class _LocalErrorModel(Protocol):
    """An :class:`ErrorModel` that states its context and predicts at some rows."""

    @property
    def context_samples(self) -> int | None:
        """Samples back that a prediction depends on (None: not stated)."""

    def predict(self, time_s: np.ndarray, commanded: np.ndarray,
                rows: np.ndarray | None = None) -> np.ndarray:
        """Return the predicted error at ``rows`` (all rows by default)."""


@dataclass(frozen=True, eq=False)
class KinematicErrorModel:
    """The pose error a calibrated robot model predicts for nominal-IK commands.

    ``predict`` returns ``reached(q) - q`` with ``reached`` from
    :func:`kinematics.predict_reached_poses`; time plays no role.

    Attributes
    ----------
    nominal : StewartPlatform
        The controller's model.
    calibrated : StewartPlatform
        The identified robot (joints and ``length_offset_mm``).
    """

    nominal: StewartPlatform
    calibrated: StewartPlatform

    @property
    def kind(self) -> str:
        """Model kind, ``"calibrated"``."""
        return "calibrated"

    @property
    def context_samples(self) -> int:
        """0: each pose's error depends on that pose alone."""
        return 0

    def predict(self, time_s: np.ndarray, commanded: np.ndarray,  # noqa: ARG002
                rows: np.ndarray | None = None) -> np.ndarray:
        """Predicted pose error, shape (N, 6) (or (B, 6) at ``rows``), for (N, 6) commanded poses."""
        commanded = check_poses(commanded, "commanded poses")
        if rows is not None:
            commanded = commanded[np.asarray(rows, dtype=np.intp)]
        return predict_reached_poses(self.nominal, self.calibrated, commanded) - commanded


@dataclass(frozen=True, eq=False)
class SumErrorModel:
    """Sum of error models (a calibrated model plus a residual predictor).

    Attributes
    ----------
    parts : tuple of ErrorModel
    """

    parts: tuple

    @property
    def kind(self) -> str:
        """Kinds of the parts joined by ``+``."""
        return "+".join(str(getattr(p, "kind", type(p).__name__)) for p in self.parts)

    @property
    def context_samples(self) -> int | None:
        """The largest of the parts' (None when a part states none)."""
        reaches = [getattr(p, "context_samples", None) for p in self.parts]
        return None if None in reaches else max(reaches, default=0)

    def predict(self, time_s: np.ndarray, commanded: np.ndarray,
                rows: np.ndarray | None = None) -> np.ndarray:
        """Sum of the parts' predictions, shape (N, 6) (or (B, 6) at ``rows``)."""
        if rows is None:
            return sum(np.asarray(p.predict(time_s, commanded), dtype=float) for p in self.parts)
        return sum(np.asarray(p.predict(time_s, commanded, rows=rows), dtype=float) for p in self.parts)


@dataclass(frozen=True)
class CompensationConfig:
    """Settings shared by the compensators.

    Attributes
    ----------
    frequency_hz : float or None
        Dual-loop fundamental; estimated from the trajectory when None.
    dual_loop_form : str
        ``"phase-aware"`` (``a sin + b cos + c``) or ``"amplitude-offset"`` (the
        paper: amplitude in phase with the motion, plus offset).
    max_iterations : int
        Iterative methods.
    tolerance : float
        Converged when the largest residual predicted error
        ``|q + e(q) - desired|`` is below this (mm and deg alike).
    relaxation : float
        Fixed-point step factor in (0, 1].
    """

    frequency_hz: float | None = None
    dual_loop_form: str = "phase-aware"
    max_iterations: int = 30
    tolerance: float = 1e-5
    relaxation: float = 1.0

    def __post_init__(self) -> None:
        if self.dual_loop_form not in DUAL_LOOP_FORMS:
            raise CompensationError(f"dual_loop_form: expected one of {', '.join(DUAL_LOOP_FORMS)}, "
                                    f"got {self.dual_loop_form!r}")
        if self.frequency_hz is not None and not (math.isfinite(self.frequency_hz)
                                                  and self.frequency_hz > 0):
            raise CompensationError(f"frequency_hz: expected a positive number, got {self.frequency_hz}")
        if not 0 < self.relaxation <= 1:
            raise CompensationError(f"relaxation: expected 0 < relaxation <= 1, got {self.relaxation}")
        if self.max_iterations < 1 or not self.tolerance > 0:
            raise CompensationError("max_iterations must be >= 1 and tolerance > 0")


@dataclass(frozen=True)
class SinusoidFit:
    """Per-DOF least-squares fit of the predicted error at one frequency.

    ``error_j(t) ~ sin_j sin(2 pi f t) + cos_j cos(2 pi f t) + offset_j``.

    Attributes
    ----------
    frequency_hz : float
    form : str
    sin_coef, cos_coef, offset : numpy.ndarray, shape (6,)
        mm for x, y, z and deg for the angles.
    amplitude : numpy.ndarray, shape (6,)
        ``hypot(sin_coef, cos_coef)``.
    explained_fraction : numpy.ndarray, shape (6,)
        Share of the predicted error's variance about zero the fit explains.
    """

    frequency_hz: float
    form: str
    sin_coef: np.ndarray
    cos_coef: np.ndarray
    offset: np.ndarray
    amplitude: np.ndarray
    explained_fraction: np.ndarray

    def evaluate(self, time_s: np.ndarray) -> np.ndarray:
        """Fitted error, shape (N, 6), at times (N,)."""
        phase = 2.0 * math.pi * self.frequency_hz * np.asarray(time_s, dtype=float)
        return (np.sin(phase)[:, None] * self.sin_coef + np.cos(phase)[:, None] * self.cos_coef
                + self.offset)


@dataclass(frozen=True)
class CompensationResult:
    """A compensated command and how it was obtained.

    Attributes
    ----------
    method : str
    time_s : numpy.ndarray, shape (N,)
    desired : numpy.ndarray, shape (N, 6)
    commanded : numpy.ndarray, shape (N, 6)
        The new command (mm, deg), one row per desired row.
    predicted_error : numpy.ndarray, shape (N, 6)
        The model's predicted error along ``commanded``.
    residual : numpy.ndarray, shape (N, 6)
        ``commanded + predicted_error - desired``: what the model says remains.
    iterations : int
        Model evaluations used to build the command (1 for dual-loop).
    converged : bool
    reason : str
    leg_lengths_mm : numpy.ndarray or None, shape (N, 6)
        Nominal-IK leg commands ``l1_mm ... l6_mm`` (when a robot was given).
    fit : SinusoidFit or None
        Dual-loop only.
    model_kind : str
    """

    method: str
    time_s: np.ndarray
    desired: np.ndarray
    commanded: np.ndarray
    predicted_error: np.ndarray
    residual: np.ndarray
    iterations: int
    converged: bool
    reason: str
    leg_lengths_mm: np.ndarray | None = None
    fit: SinusoidFit | None = None
    model_kind: str = ""

    @property
    def max_residual(self) -> np.ndarray:
        """Largest ``|residual|`` per DOF, shape (6,)."""
        return np.max(np.abs(self.residual), axis=0)

    def trajectory(self) -> Trajectory:
        """Return the compensated command as a :class:`kinematics.Trajectory`."""
        return Trajectory(time_s=self.time_s, poses=self.commanded)

    def write_csv(self, path: str | Path) -> None:
        """Write ``time_s, x_mm ... gamma_deg`` (+ ``l1_mm ... l6_mm``) atomically."""
        extra = None
        if self.leg_lengths_mm is not None:
            extra = {f"l{i + 1}_mm": self.leg_lengths_mm[:, i] for i in range(6)}
        self.trajectory().to_csv(path, extra=extra)

    def summary(self) -> dict:
        """JSON-serialisable summary."""
        out = {"method": self.method, "model_kind": self.model_kind, "samples": int(self.time_s.size),
               "iterations": self.iterations, "converged": self.converged, "reason": self.reason,
               "max_residual": dict(zip(POSE_COLUMNS, self.max_residual.tolist(), strict=True)),
               "max_correction": dict(zip(POSE_COLUMNS, np.max(np.abs(self.commanded - self.desired),
                                                                axis=0).tolist(), strict=True))}
        if self.fit is not None:
            out["fit"] = {"frequency_hz": self.fit.frequency_hz, "form": self.fit.form,
                          "sin": self.fit.sin_coef.tolist(), "cos": self.fit.cos_coef.tolist(),
                          "offset": self.fit.offset.tolist(),
                          "explained_fraction": self.fit.explained_fraction.tolist()}
        return out

    def write_summary(self, path: str | Path) -> None:
        """Write :meth:`summary` as JSON atomically."""
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")


# ------------------------------------------------------------------ helpers


def estimate_frequency_hz(time_s: ArrayLike, poses: ArrayLike) -> float:
    """Fundamental frequency of a periodic trajectory.

    FFT peak of the DOF with the largest motion (mean removed, angles counted
    in deg as mm), refined by maximising the least-squares sinusoid energy
    around the peak.

    Parameters
    ----------
    time_s : array_like, shape (N,)
    poses : array_like, shape (N, 6)

    Returns
    -------
    float
        Hz.

    Examples
    --------
    >>> t = np.arange(400) / 4.0
    >>> poses = np.zeros((400, 6))
    >>> poses[:, 0] = 20.0 * np.sin(2 * np.pi * 0.1 * t)
    >>> round(estimate_frequency_hz(t, poses), 4)
    0.1
    """
    time_s = np.asarray(time_s, dtype=float)
    poses = np.asarray(poses, dtype=float)
    centred = poses - poses.mean(axis=0)
    dof = int(np.argmax(np.std(centred, axis=0)))
    signal = centred[:, dof]
    if time_s.size < 8 or np.std(signal) < 1e-9:
        raise CompensationError("dual-loop: the trajectory does not move; give its fundamental "
                                "frequency (frequency_hz) or use the iterative method")
    step = float(np.median(np.diff(time_s)))
    uniform = np.interp(np.arange(time_s[0], time_s[-1], step), time_s, signal)
    pad = 8 * uniform.size
    spectrum = np.abs(np.fft.rfft(uniform, n=pad))
    freqs = np.fft.rfftfreq(pad, step)
    peak = int(np.argmax(spectrum[1:]) + 1)
    resolution = freqs[1]
    grid = np.linspace(max(freqs[peak] - 2 * resolution, resolution / 4),
                       freqs[peak] + 2 * resolution, 201)
    energy = [_sinusoid_energy(time_s, signal, f) for f in grid]
    return float(grid[int(np.argmax(energy))])


def _sinusoid_energy(time_s: np.ndarray, signal: np.ndarray, frequency_hz: float) -> float:
    phase = 2 * math.pi * frequency_hz * time_s
    basis = np.column_stack([np.sin(phase), np.cos(phase), np.ones_like(phase)])
    coef = np.linalg.lstsq(basis, signal, rcond=None)[0]
    fitted = basis[:, :2] @ coef[:2]
    return float(fitted @ fitted)


def fit_sinusoid(time_s: ArrayLike, error: ArrayLike, frequency_hz: float,
                 form: str = "phase-aware", reference: ArrayLike | None = None) -> SinusoidFit:
    """Least-squares fit of an (N, 6) error by offset + sinusoid at ``frequency_hz``.

    Parameters
    ----------
    time_s : array_like, shape (N,)
    error : array_like, shape (N, 6)
    frequency_hz : float
    form : {"phase-aware", "amplitude-offset"}
        ``amplitude-offset`` fixes each DOF's phase to the phase of the motion
        ``reference`` (the paper's amplitude + offset); DOFs that do not move take
        the phase of the DOF that moves most.
    reference : array_like, shape (N, 6), optional
        The desired trajectory; required for ``amplitude-offset``.

    Returns
    -------
    SinusoidFit
    """
    time_s = np.asarray(time_s, dtype=float)
    error = np.asarray(error, dtype=float)
    phase = 2 * math.pi * frequency_hz * time_s
    basis = np.column_stack([np.sin(phase), np.cos(phase), np.ones_like(phase)])  # -> (N, 3)
    coef = np.linalg.lstsq(basis, error, rcond=None)[0]  # -> (3, 6)
    if form == "amplitude-offset":
        if reference is None:
            raise CompensationError("amplitude-offset fit needs the desired trajectory as reference")
        motion = np.linalg.lstsq(basis, np.asarray(reference, dtype=float), rcond=None)[0]
        motion_amp = np.hypot(motion[0], motion[1])
        lead = int(np.argmax(motion_amp))
        unit = motion[:2] / np.where(motion_amp > 1e-9, motion_amp, 1.0)  # -> (2, 6)
        unit[:, motion_amp <= 1e-9 * max(motion_amp[lead], 1.0)] = unit[:, [lead]]
        shapes = unit[0][None] * basis[:, [0]] + unit[1][None] * basis[:, [1]]  # -> (N, 6)
        coef = np.empty((3, 6))
        for j in range(6):  # two-column fit per DOF: amplitude in phase with the motion, offset
            amp, off = np.linalg.lstsq(np.column_stack([shapes[:, j], basis[:, 2]]), error[:, j],
                                       rcond=None)[0]
            coef[:, j] = [amp * unit[0, j], amp * unit[1, j], off]
    elif form != "phase-aware":
        raise CompensationError(f"dual-loop form: expected one of {', '.join(DUAL_LOOP_FORMS)}, "
                                f"got {form!r}")
    fitted = basis @ coef
    total = np.sum(error**2, axis=0)
    explained = 1.0 - np.sum((error - fitted) ** 2, axis=0) / np.where(total > 0, total, 1.0)
    return SinusoidFit(frequency_hz=float(frequency_hz), form=form, sin_coef=coef[0],
                       cos_coef=coef[1], offset=coef[2], amplitude=np.hypot(coef[0], coef[1]),
                       explained_fraction=np.where(total > 0, explained, 1.0))


def check_within_stroke(robot: StewartPlatform, poses: np.ndarray, what: str,
                        first_line: int | None = None) -> np.ndarray:
    """Nominal-IK leg commands of ``poses``; raise when a leg leaves its stroke.

    Parameters
    ----------
    robot : StewartPlatform
        The controller's model (its stroke limits apply to the real leg lengths
        ``l_cmd + length_offset_mm``).
    poses : numpy.ndarray, shape (N, 6)
    what : str
        Name used in the message (``"compensated command"``, a file name, ...).
    first_line : int, optional
        When given, row ``k`` is reported as line ``first_line + k`` (CSV input).

    Returns
    -------
    numpy.ndarray, shape (N, 6)
        ``l1_mm ... l6_mm`` commanded.
    """
    lengths = command_lengths(robot, poses)
    geometric = lengths + robot.length_offset_mm
    outside = (geometric < robot.min_length_mm) | (geometric > robot.max_length_mm)
    if outside.any():
        row, leg = (int(v) for v in np.argwhere(outside)[0])
        where = f"line {first_line + row}" if first_line is not None else f"row {row}"
        raise CompensationError(
            f"{what}: {where} leg {leg + 1} length "
            f"{geometric[row, leg]:.3f} mm outside the stroke [{robot.min_length_mm[leg]:g}, "
            f"{robot.max_length_mm[leg]:g}] mm ({int(outside.any(axis=1).sum())} rows affected)")
    return lengths


def _predict(model: ErrorModel, time_s: np.ndarray, commanded: np.ndarray,
             rows: np.ndarray | None = None) -> np.ndarray:
    if rows is None:
        error = np.asarray(model.predict(time_s, commanded), dtype=float)
        expected = commanded.shape
    else:
        error = np.asarray(cast("_LocalErrorModel", model).predict(time_s, commanded, rows=rows), dtype=float)
        expected = (rows.size, 6)
    if error.shape != expected:
        raise CompensationError(f"error model returned shape {error.shape} for {expected} "
                                f"commands; expected (N, 6) in {', '.join(POSE_COLUMNS)}")
    if not np.all(np.isfinite(error)):
        raise CompensationError("error model returned non-finite predictions")
    return error


def _repredict(model: ErrorModel, time_s: np.ndarray, commanded: np.ndarray, error: np.ndarray,
               moved: np.ndarray) -> np.ndarray:
    """Return the error along ``commanded``, re-predicted only where the model's context moved.

    ``error`` is the prediction along the previous command, which differs from
    ``commanded`` at the ``moved`` rows only.  With a model stating ``context_samples``
    k, the samples whose prediction can change are the moved ones and the k after each;
    the others keep theirs.  Without it, everything is predicted again.
    """
    reach = getattr(model, "context_samples", None)
    if reach is None:
        return _predict(model, time_s, commanded)
    affected = moved.copy()
    for lag in range(1, min(reach, moved.size - 1) + 1):
        affected[lag:] |= moved[:-lag]
    if affected.all():
        return _predict(model, time_s, commanded)
    out = error.copy()
    rows = np.flatnonzero(affected)
    if rows.size:
        out[rows] = _predict(model, time_s, commanded, rows)
    return out


# ---------------------------------------------------------------- methods


def dual_loop(model: ErrorModel, time_s: np.ndarray, desired: np.ndarray,
              config: CompensationConfig) -> tuple[np.ndarray, SinusoidFit]:
    """Build the paper's dual-loop command ``desired - fit(predicted error along desired)``.

    Parameters
    ----------
    model : ErrorModel
    time_s : numpy.ndarray, shape (N,)
    desired : numpy.ndarray, shape (N, 6)
    config : CompensationConfig

    Returns
    -------
    commanded : numpy.ndarray, shape (N, 6)
    fit : SinusoidFit
    """
    frequency = config.frequency_hz or estimate_frequency_hz(time_s, desired)
    error = _predict(model, time_s, desired)
    fit = fit_sinusoid(time_s, error, frequency, config.dual_loop_form, reference=desired)
    return desired - fit.evaluate(time_s), fit


def fixed_point(model: ErrorModel, time_s: np.ndarray, desired: np.ndarray,
                config: CompensationConfig, initial: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, int, bool, str]:
    """Solve ``q + e(q) = desired`` by relaxed fixed-point iteration.

    Each step moves the rows whose residual ``|q + e(q) - desired|`` is at least half
    the tolerance (the others keep their command) and re-predicts the error only where
    a moved row is in the model's context (``context_samples``; the whole trajectory
    for a model that states none).  It stops when the largest residual is below the
    tolerance.

    Parameters
    ----------
    model : ErrorModel
    time_s : numpy.ndarray, shape (N,)
    desired : numpy.ndarray, shape (N, 6)
    config : CompensationConfig
    initial : numpy.ndarray, shape (N, 6), optional
        Start command (default: ``desired``).

    Returns
    -------
    commanded, predicted_error : numpy.ndarray, shape (N, 6)
    evaluations : int
        Model evaluations.
    converged : bool
    reason : str
    """
    command = desired.copy() if initial is None else np.array(initial, dtype=float)
    error = _predict(model, time_s, command)
    residual = command + error - desired
    row_worst = np.max(np.abs(residual), axis=1)
    worst = float(row_worst.max())
    relaxation = config.relaxation
    evaluations = 1
    while evaluations <= config.max_iterations:
        if worst < config.tolerance:
            return command, error, evaluations, True, (
                f"max residual predicted error {worst:.3g} < tolerance {config.tolerance:g}")
        # rows already within half the tolerance keep their command, so the model predicts
        # again only where a command moved (and the samples whose context holds it); half,
        # not the whole tolerance: a kept row's error still moves with its neighbours
        moved = row_worst >= 0.5 * config.tolerance
        trial = command.copy()
        trial[moved] -= relaxation * residual[moved]
        trial_error = _repredict(model, time_s, trial, error, moved)
        evaluations += 1
        trial_residual = trial + trial_error - desired
        trial_row_worst = np.max(np.abs(trial_residual), axis=1)
        trial_worst = float(trial_row_worst.max())
        if trial_worst >= worst:
            relaxation *= 0.5  # the model's slope makes the plain step overshoot: damp it
            if relaxation < 1e-3:
                return command, error, evaluations, False, (
                    f"fixed point stalled at max residual {worst:.3g}")
            continue
        command, error, residual, row_worst, worst = (trial, trial_error, trial_residual,
                                                      trial_row_worst, trial_worst)
    converged = worst < config.tolerance
    return command, error, evaluations, converged, (
        f"{'converged' if converged else 'stopped'} after {config.max_iterations} model evaluations,"
        f" max residual predicted error {worst:.3g}")


def calibrated_command(nominal: StewartPlatform, calibrated: StewartPlatform,
                       desired: np.ndarray) -> np.ndarray:
    """Nominal-IK pose command whose leg lengths make the calibrated robot reach ``desired``.

    ``l_cmd = calibrated.inverse(desired) - calibrated.length_offset_mm``; the
    returned pose ``q`` satisfies ``command_lengths(nominal, q) = l_cmd``.

    Parameters
    ----------
    nominal, calibrated : StewartPlatform
    desired : numpy.ndarray, shape (N, 6)

    Returns
    -------
    numpy.ndarray, shape (N, 6)
    """
    leg_commands = command_lengths(calibrated, desired)
    return solve_forward(nominal, leg_commands + nominal.length_offset_mm, desired)


def compensate(method: str, time_s: ArrayLike, desired: ArrayLike, *,
               model: ErrorModel | None = None, robot: StewartPlatform | None = None,
               calibrated: StewartPlatform | None = None,
               config: CompensationConfig | None = None) -> CompensationResult:
    """Build the command that makes the (modelled) robot follow ``desired``.

    Parameters
    ----------
    method : {"dual-loop", "iterative", "calibrated", "calibrated+residual"}
    time_s : array_like, shape (N,)
    desired : array_like, shape (N, 6)
        Desired poses (mm, deg).
    model : ErrorModel, optional
        Learned predictor: required by ``dual-loop``; used by ``iterative`` (else
        the calibrated model); the residual model of ``calibrated+residual``.
    robot : StewartPlatform, optional
        The controller's nominal model: enables the stroke check and the leg
        columns; required by the calibrated methods.
    calibrated : StewartPlatform, optional
        Identified robot, for ``calibrated``/``calibrated+residual`` (and
        ``iterative`` without a learned model).
    config : CompensationConfig, optional

    Returns
    -------
    CompensationResult
    """
    config = config or CompensationConfig()
    if method not in COMPENSATION_METHODS:
        raise CompensationError(f"method: expected one of {', '.join(COMPENSATION_METHODS)}, got {method!r}")
    trajectory = Trajectory(time_s=time_s, poses=check_poses(desired, "desired trajectory"))
    time_s, desired = trajectory.time_s, trajectory.poses
    if time_s.size > 1 and np.any(np.diff(time_s) <= 0):
        raise CompensationError("desired trajectory: time_s does not increase")
    if robot is not None:
        check_within_stroke(robot, desired, "desired trajectory")
    kinematic = None
    if calibrated is not None:
        if robot is None:
            raise CompensationError("a calibrated robot needs the nominal robot too")
        kinematic = KinematicErrorModel(nominal=robot, calibrated=calibrated)
    learned_or_kinematic = model if model is not None else kinematic
    needs = {"dual-loop": model, "iterative": learned_or_kinematic,
             "calibrated": kinematic, "calibrated+residual": kinematic}
    if needs[method] is None:
        wanted = {"dual-loop": "a learned error model", "iterative": "an error model or a calibrated robot",
                  "calibrated": "a calibrated robot and the nominal robot",
                  "calibrated+residual": "a calibrated robot, the nominal robot and a residual model"}
        raise CompensationError(f"method {method}: needs {wanted[method]}")
    if method == "calibrated+residual" and model is None:
        raise CompensationError("method calibrated+residual: needs a residual model")

    fit = None
    if method == "dual-loop":
        commanded, fit = dual_loop(model, time_s, desired, config)
        used = model
        error = _predict(model, time_s, commanded)
        evaluations, converged, reason = 2, True, "single dual-loop pass (as the paper)"
    elif method == "calibrated":
        used = kinematic
        commanded = calibrated_command(robot, calibrated, desired)
        error = _predict(kinematic, time_s, commanded)
        evaluations, converged = 1, True
        worst = float(np.max(np.abs(commanded + error - desired)))
        reason = f"exact inverse of the calibrated model, max residual {worst:.2g}"
    else:
        used = learned_or_kinematic
        initial = None
        if method == "calibrated+residual":
            used = SumErrorModel(parts=(kinematic, model))
            initial = calibrated_command(robot, calibrated, desired)
        commanded, error, evaluations, converged, reason = fixed_point(used, time_s, desired, config,
                                                                       initial)
    legs = None
    if robot is not None:
        legs = check_within_stroke(robot, commanded, f"compensated command ({method})")
    return CompensationResult(
        method=method, time_s=time_s, desired=desired, commanded=commanded, predicted_error=error,
        residual=commanded + error - desired, iterations=evaluations, converged=converged,
        reason=reason, leg_lengths_mm=legs, fit=fit,
        model_kind=str(getattr(used, "kind", type(used).__name__)))
