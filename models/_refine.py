"""Iterative learning control (ILC): the next command from a measured run (docs/compensation.md).

Every compensator in :mod:`models._compensation` builds its command from a model
before the robot runs.  ILC closes the loop on the robot itself: run command
``u_k``, measure the poses ``y_k`` reached, compute the tracking error against
the desired trajectory ``d`` and correct the command for the next run
(Bristow, Tharayil and Alleyne, "A survey of iterative learning control",
IEEE Control Systems Magazine 26(3), 2006, pp. 96-114).

Learning law (P-type, zero-phase Q-filter, per DOF, in pose space)::

    e_k     = d - y_k                               measured error of iteration k
    c_k     = u_k - d                               the learned correction so far
    c_{k+1} = Q( c_k + gain * L A(e_k) )
    u_{k+1} = d + c_{k+1}

``A`` is the cycle average of a periodic trajectory: the error of every
complete cycle after the first is replaced by the mean over those cycles (the
first cycle starts from rest and keeps its own error), which divides the
measurement noise variance by the number of averaged cycles.  ``L`` is the
learning matrix: the identity in pose space by default (a hexapod's pose
response to its own pose command is close to the identity at the frequencies
a trajectory uses), or any (N, 6, 6) / (6, 6) matrix such as the inverse of a
model's plant Jacobian ``I + de/dq`` (:func:`plant_jacobian`).  ``Q`` is a
zero-phase Butterworth low-pass (``scipy.signal.sosfiltfilt``), applied to the
correction and not to the desired motion, so the desired trajectory itself is
never filtered.

Convergence.  With a plant whose pose response is ``P(w)`` the correction
evolves as ``c_{k+1} = Q (1 - gain L P) c_k + ...``; the error converges
monotonically (in the 2-norm, for every frequency) when
``|Q(w)| |1 - gain L(w) P(w)| < 1`` (Bristow et al. 2006: the frequency-domain condition
for monotone convergence).  ``Q`` is
zero-phase, so ``0 <= Q(w) <= 1``: the filter never amplifies any frequency of
the measured error, and where the plant model is poor (high frequencies: lag,
backlash corners) it switches learning off instead of letting it diverge
(Longman, "Iterative learning control and repetitive control for engineering
practice", Int. J. Control 73(10), 2000: the Q-filter as the robustness /
noise trade-off).  For ``L = I`` and a plant close to the identity,
``0 < gain <= 1`` satisfies the condition; ``gain > 1`` amplifies the measured
error in the correction and is reported as outside the monotone range.

Noise floor.  Measurement noise ``n_k`` enters every iteration: with ``gain``
``g`` and the noise power gain ``G = sum(h^2) / cycles`` of ``Q`` after
averaging (``h`` the impulse response of the zero-phase filter), the correction
carries noise of variance about ``g^2 G sigma^2 / (1 - (1 - g)^2)``, and the
measured error at convergence has the RMS
``floor * sqrt(1 + g G / (2 - g))`` (``floor`` = RMS of the measurement noise
of the position, from the stated pose covariance).  The filter and the number
of cycles decide how far above the instrument's own floor the loop settles.

Divergence.  Each iteration's measured error is compared with the previous
one's: an RMS that grows by more than ``divergence_tolerance`` while the error
is still above the noise floor is flagged as diverging.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from metro.core import POSE_COLUMNS
from metro.kinematics import StewartPlatform, check_poses

from ._compensation import CompensationError, ErrorModel, check_within_stroke

REFINE_STATUSES: tuple[str, ...] = ("first", "converging", "at noise floor", "stalled", "diverging")


class RefineError(CompensationError):
    """An iterative-learning request is invalid (time base, shapes, stroke, settings)."""


@dataclass(frozen=True)
class RefineConfig:
    """Settings of the learning law.

    Attributes
    ----------
    gain : float
        Learning gain (dimensionless), > 0.  ``0 < gain <= 1`` is the monotone
        range for a plant close to the identity; larger gains are allowed (and
        reported) so that an unstable setting can be studied.
    cutoff_hz : float or None
        Cut-off of the zero-phase Q-filter; default: a quarter of the Nyquist
        frequency of the desired trajectory's sample rate.
    filter_order : int
        Butterworth order of the Q-filter (applied forward and backward, so
        the magnitude is squared and the phase is zero).
    cycle_average : bool
        Average the error over complete cycles of a periodic trajectory.
    period_s : float or None
        Period of the trajectory; detected from the desired poses when None.
    divergence_tolerance : float
        Relative growth of the measured error RMS, iteration to iteration, that
        flags divergence (when the error is above the noise floor).
    """

    gain: float = 1.0
    cutoff_hz: float | None = None
    filter_order: int = 2
    cycle_average: bool = True
    period_s: float | None = None
    divergence_tolerance: float = 0.05

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and self.gain > 0):
            raise RefineError(f"gain: expected a positive number, got {self.gain}")
        if self.cutoff_hz is not None and not (math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise RefineError(f"cutoff_hz: expected a positive number, got {self.cutoff_hz}")
        if int(self.filter_order) != self.filter_order or not 1 <= self.filter_order <= 8:
            raise RefineError(f"filter_order: expected an integer in 1..8, got {self.filter_order}")
        if self.period_s is not None and not (math.isfinite(self.period_s) and self.period_s > 0):
            raise RefineError(f"period_s: expected a positive number, got {self.period_s}")
        if not (math.isfinite(self.divergence_tolerance) and self.divergence_tolerance >= 0):
            raise RefineError(f"divergence_tolerance: expected >= 0, got {self.divergence_tolerance}")

    @property
    def monotone(self) -> bool:
        """Whether the gain lies in the monotone range ``0 < gain <= 1`` (for ``L = I``)."""
        return self.gain <= 1.0


@dataclass(frozen=True)
class ErrorStats:
    """Tracking error ``desired - measured`` of one measured iteration.

    Attributes
    ----------
    rms_position_mm : float
        RMS of the Euclidean position error over the valid samples.
    mean_position_mm, max_position_mm : float
    rms_dof : numpy.ndarray, shape (6,)
        RMS per DOF (mm, deg).
    valid_samples : int
    noise_floor_mm : float or None
        RMS position noise of the measurement (from the pose covariance, or the
        cycle-to-cycle scatter when no covariance was given).
    repeatable_rms_mm : float or None
        ``sqrt(max(rms^2 - floor^2, 0))``: the part of the measured error that is
        not measurement noise (estimate).
    """

    rms_position_mm: float
    mean_position_mm: float
    max_position_mm: float
    rms_dof: np.ndarray
    valid_samples: int
    noise_floor_mm: float | None = None
    repeatable_rms_mm: float | None = None

    @classmethod
    def from_error(cls, error: np.ndarray, noise_floor_mm: float | None = None) -> ErrorStats:
        """Statistics of an (N, 6) error with NaN rows for invalid samples."""
        ok = np.all(np.isfinite(error), axis=1)
        if not ok.any():
            raise RefineError("measured run: no valid sample to learn from")
        e = error[ok]
        norm = np.linalg.norm(e[:, :3], axis=1)
        rms = float(np.sqrt(np.mean(norm**2)))
        repeatable = None
        if noise_floor_mm is not None:
            repeatable = float(math.sqrt(max(rms**2 - noise_floor_mm**2, 0.0)))
        return cls(rms_position_mm=rms, mean_position_mm=float(norm.mean()),
                   max_position_mm=float(norm.max()), rms_dof=np.sqrt(np.mean(e**2, axis=0)),
                   valid_samples=int(ok.sum()), noise_floor_mm=noise_floor_mm,
                   repeatable_rms_mm=repeatable)

    def as_dict(self) -> dict:
        """JSON-serialisable form (mm, deg)."""
        return {"rms_position_mm": self.rms_position_mm, "mean_position_mm": self.mean_position_mm,
                "max_position_mm": self.max_position_mm,
                "rms_dof": dict(zip(POSE_COLUMNS, self.rms_dof.tolist(), strict=True)),
                "valid_samples": self.valid_samples, "noise_floor_mm": self.noise_floor_mm,
                "repeatable_rms_mm": self.repeatable_rms_mm}


@dataclass(frozen=True)
class RefinementResult:
    """The next command of an ILC iteration and how the measured iteration went.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    desired : numpy.ndarray, shape (N, 6)
    executed : numpy.ndarray, shape (N, 6)
        The command that was run (iteration ``iteration - 1``).
    commanded : numpy.ndarray, shape (N, 6)
        The next command (iteration ``iteration``), mm and deg.
    error : numpy.ndarray, shape (N, 6)
        Measured tracking error ``desired - measured`` of the executed run (NaN
        where the run had no valid pose).
    stats : ErrorStats
        Of ``error``.
    previous : ErrorStats or None
        The iteration before (for the convergence indicators).
    iteration : int
        Iteration number of ``commanded`` (the executed command was
        ``iteration - 1``; the desired trajectory itself is iteration 0).
    status : str
        One of :data:`REFINE_STATUSES`.
    diverging : bool
    ratio : float or None
        ``stats.rms / previous.rms``.
    period_s : float or None
        Period used for cycle averaging (None: not periodic or averaging off).
    cycles_averaged : int
    cutoff_hz : float
    noise_gain : float
        ``sqrt(G)``: RMS of the noise the averaging + Q-filter pass into the
        correction per unit of measurement noise.
    expected_floor_mm : float or None
        Measured error RMS expected at convergence from measurement noise alone.
    leg_lengths_mm : numpy.ndarray or None, shape (N, 6)
    config : RefineConfig
    notes : list of str
    """

    time_s: np.ndarray
    desired: np.ndarray
    executed: np.ndarray
    commanded: np.ndarray
    error: np.ndarray
    stats: ErrorStats
    previous: ErrorStats | None
    iteration: int
    status: str
    diverging: bool
    ratio: float | None
    period_s: float | None
    cycles_averaged: int
    cutoff_hz: float
    noise_gain: float
    expected_floor_mm: float | None
    leg_lengths_mm: np.ndarray | None
    config: RefineConfig
    notes: list[str] = field(default_factory=list)

    @property
    def correction(self) -> np.ndarray:
        """``commanded - desired``, shape (N, 6)."""
        return self.commanded - self.desired

    def summary(self) -> dict:
        """JSON-serialisable summary (no series)."""
        return {"iteration": self.iteration, "status": self.status, "diverging": self.diverging,
                "ratio": self.ratio, "measured": self.stats.as_dict(),
                "previous": None if self.previous is None else self.previous.as_dict(),
                "gain": self.config.gain, "monotone_gain": self.config.monotone,
                "cutoff_hz": self.cutoff_hz, "filter_order": self.config.filter_order,
                "period_s": self.period_s, "cycles_averaged": self.cycles_averaged,
                "noise_gain": self.noise_gain, "expected_floor_mm": self.expected_floor_mm,
                "max_correction": dict(zip(POSE_COLUMNS, np.max(np.abs(self.correction), axis=0).tolist(),
                                           strict=True)),
                "samples": int(self.time_s.size), "notes": list(self.notes)}


# ------------------------------------------------------------------ helpers


def check_time_base(desired_time_s: ArrayLike, run_time_s: ArrayLike, desired_name: str,
                    run_name: str) -> None:
    """Raise when a run's command time base is not the desired trajectory's.

    Parameters
    ----------
    desired_time_s, run_time_s : array_like, shape (N,) and (M,)
        Seconds.
    desired_name, run_name : str
        Named in the message (a file, a run).
    """
    a = np.asarray(desired_time_s, dtype=float).reshape(-1)
    b = np.asarray(run_time_s, dtype=float).reshape(-1)

    def describe(t: np.ndarray) -> str:
        if t.size == 0:
            return "0 samples"
        step = float(np.median(np.diff(t))) if t.size > 1 else float("nan")
        return f"{t.size} samples, {t[0]:g}..{t[-1]:g} s, step {step:.6g} s"

    step = float(np.median(np.diff(a))) if a.size > 1 else 1.0
    if a.shape != b.shape or not np.allclose(a, b, rtol=0.0, atol=max(1e-6, 1e-3 * step)):
        raise RefineError(f"{run_name}: commands time base ({describe(b)}) does not match "
                          f"{desired_name} ({describe(a)})")


def detect_period_samples(time_s: np.ndarray, desired: np.ndarray,
                          period_s: float | None = None) -> int | None:
    """Period of a periodic, uniformly sampled trajectory in samples (None: not periodic).

    The candidates are the samples whose pose equals the first one (to 1e-6 of
    the motion range, every DOF); the first candidate ``P`` for which the whole
    trajectory repeats (``desired[P:] == desired[:-P]``) is the period.  O(N).

    Parameters
    ----------
    time_s : numpy.ndarray, shape (N,)
    desired : numpy.ndarray, shape (N, 6)
    period_s : float, optional
        Known period (checked the same way).

    Returns
    -------
    int or None
        ``P`` with at least three complete cycles, else None.

    Examples
    --------
    >>> t = np.arange(120) / 4.0
    >>> poses = np.zeros((120, 6))
    >>> poses[:, 0] = np.sin(2 * np.pi * 0.1 * t)
    >>> detect_period_samples(t, poses)
    40
    """
    if time_s.size < 12:
        return None
    steps = np.diff(time_s)
    step = float(np.median(steps))
    if np.max(np.abs(steps - step)) > 1e-6 * max(step, 1e-12) + 1e-9:
        return None
    tol = 1e-6 * max(float(np.ptp(desired, axis=0).max()), 1e-9)
    if period_s is not None:
        candidates = np.array([int(round(period_s / step))])
    else:
        candidates = np.flatnonzero(np.all(np.abs(desired - desired[0]) <= tol, axis=1))
        candidates = candidates[(candidates >= 4) & (candidates <= time_s.size // 3)][:32]
    for period in candidates:
        period = int(period)
        if 4 <= period <= time_s.size // 3 and np.max(np.abs(desired[period:] - desired[:-period])) <= tol:
            return period
    return None


def _q_filter(cutoff_hz: float, sample_rate_hz: float, order: int) -> np.ndarray | None:
    from scipy.signal import butter

    nyquist = 0.5 * sample_rate_hz
    if cutoff_hz >= nyquist:
        return None  # no filtering: the cut-off lies above what the samples resolve
    return butter(order, cutoff_hz / nyquist, output="sos")


def _apply_q(sos: np.ndarray | None, signal: np.ndarray) -> np.ndarray:
    from scipy.signal import sosfiltfilt

    if sos is None:
        return signal
    padlen = min(signal.shape[0] - 1, 3 * (2 * sos.shape[0] + 1) * 4)
    return sosfiltfilt(sos, signal, axis=0, padlen=padlen)


def _noise_power_gain(sos: np.ndarray | None) -> float:
    """``sum(h^2)`` of the zero-phase filter's impulse response (1 without a filter)."""
    if sos is None:
        return 1.0
    from scipy.signal import sosfiltfilt

    impulse = np.zeros(4001)
    impulse[2000] = 1.0
    return float(np.sum(sosfiltfilt(sos, impulse) ** 2))


def _cycle_average(error: np.ndarray, period: int) -> tuple[np.ndarray, int]:
    """Replace cycles 2.. by their mean (first cycle kept); returns (signal, cycles averaged)."""
    n = error.shape[0]
    cycles = n // period
    steady = error[period:cycles * period].reshape(cycles - 1, period, 6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a phase with no valid sample: NaN, filled later
        mean = np.nanmean(steady, axis=0)  # -> (period, 6)
    out = error.copy()
    phase = np.arange(period, n) % period
    out[period:] = mean[phase]
    return out, cycles - 1


def _fill_gaps(time_s: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Linear interpolation over invalid samples (held constant past the ends)."""
    ok = np.all(np.isfinite(error), axis=1)
    if ok.all():
        return error
    out = error.copy()
    for j in range(6):  # six columns, vectorised over samples
        out[:, j] = np.interp(time_s, time_s[ok], error[ok, j])
    return out


def plant_jacobian(model: ErrorModel, time_s: ArrayLike, commanded: ArrayLike,
                   step: float = 1e-3) -> np.ndarray:
    """Jacobian of a model's reached pose ``q + e(q)`` with respect to the command.

    Central differences, one pair of model evaluations per DOF (vectorised over
    samples).  ``numpy.linalg.inv`` of the result is a learning matrix for
    :func:`refine_command`.

    Parameters
    ----------
    model : ErrorModel
    time_s : array_like, shape (N,)
    commanded : array_like, shape (N, 6)
    step : float
        Perturbation, mm and deg.

    Returns
    -------
    numpy.ndarray, shape (N, 6, 6)
    """
    time_s = np.asarray(time_s, dtype=float)
    q = check_poses(commanded, "commanded poses")
    jac = np.empty((q.shape[0], 6, 6))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = step
        plus = q + dq + np.asarray(model.predict(time_s, q + dq), dtype=float)
        minus = q - dq + np.asarray(model.predict(time_s, q - dq), dtype=float)
        jac[:, :, j] = (plus - minus) / (2 * step)
    return jac


def pose_fingerprint(time_s: np.ndarray, poses: np.ndarray) -> str:
    """SHA-256 of a command rounded to 1e-6 (mm, deg, s): names a command in lineage records."""
    data = np.round(np.column_stack([time_s, poses]), 6) + 0.0  # + 0.0: no negative zeros
    return hashlib.sha256(np.ascontiguousarray(data).tobytes()).hexdigest()


# ------------------------------------------------------------------ the law


def refine_command(time_s: ArrayLike, desired: ArrayLike, executed: ArrayLike, measured: ArrayLike, *,
                   iteration: int = 1, config: RefineConfig | None = None,
                   previous: ErrorStats | None = None, noise_floor_mm: float | None = None,
                   learning_matrix: ArrayLike | None = None,
                   robot: StewartPlatform | None = None) -> RefinementResult:
    """Compute the next command of an ILC iteration from a measured run.

    Parameters
    ----------
    time_s : array_like, shape (N,)
        The desired trajectory's time base (s), shared by all the arrays below.
    desired : array_like, shape (N, 6)
        Desired poses (mm, deg).
    executed : array_like, shape (N, 6)
        The command that was run.
    measured : array_like, shape (N, 6)
        Poses measured during that run, aligned to ``time_s``; NaN rows where
        no valid pose exists.
    iteration : int
        Number of the command being computed (>= 1).
    config : RefineConfig, optional
    previous : ErrorStats, optional
        Measured error of the iteration before ``executed`` (divergence check).
    noise_floor_mm : float, optional
        RMS position noise of the measurement; when None and the trajectory is
        periodic, the cycle-to-cycle scatter of the measured error is used.
    learning_matrix : array_like, shape (6, 6) or (N, 6, 6), optional
        ``L``; identity when None.
    robot : StewartPlatform, optional
        The controller's model: refuses a next command outside the stroke and
        gives the leg columns.

    Returns
    -------
    RefinementResult
    """
    config = config or RefineConfig()
    time_s, desired, executed, measured = _checked_inputs(time_s, desired, executed, measured, iteration)
    n = time_s.size
    notes: list[str] = []

    error = desired - measured
    error[:, 3:] = (error[:, 3:] + 180.0) % 360.0 - 180.0  # angles as plain differences
    valid = np.all(np.isfinite(error), axis=1)
    if valid.mean() < 0.5:
        raise RefineError(f"measured run: only {int(valid.sum())} of {n} samples have a valid pose; "
                          "at least half are needed to learn from")
    if not valid.all():
        notes.append(f"{int((~valid).sum())} samples without a valid pose: error interpolated there")

    sample_rate = 1.0 / float(np.median(np.diff(time_s)))
    cutoff = config.cutoff_hz if config.cutoff_hz is not None else 0.125 * sample_rate
    sos = _q_filter(cutoff, sample_rate, config.filter_order)
    if sos is None:
        notes.append(f"Q-filter off: cut-off {cutoff:g} Hz is above the Nyquist frequency")

    period = detect_period_samples(time_s, desired, config.period_s) if config.cycle_average else None
    learned, cycles_averaged, scatter = _learned_error(time_s, error, valid, period)
    if period is None and config.cycle_average:
        notes.append("trajectory not periodic (or < 3 cycles): no cycle averaging")
    floor = noise_floor_mm if noise_floor_mm is not None else scatter
    stats = ErrorStats.from_error(error, floor)

    step = _learning_step(learned, learning_matrix)
    correction = _apply_q(sos, (executed - desired) + config.gain * step)
    commanded = desired + correction

    # noise power passed into the correction per unit measurement noise power, mean over samples:
    # the first cycle of a periodic trajectory is not averaged
    power = _noise_power_gain(sos)
    if period is not None:
        power *= (period + (n - period) / cycles_averaged) / n
    noise_gain = math.sqrt(power)
    expected = None
    if floor is not None and config.gain < 2.0:
        g = config.gain
        expected = floor * math.sqrt(1.0 + g * power / (2.0 - g))

    status, diverging, ratio = _iteration_status(stats, previous, floor, expected, config)
    if not config.monotone:
        notes.append(f"gain {config.gain:g} > 1: outside the monotone range, the correction amplifies "
                     "the measured error")
    if diverging:
        notes.append(f"measured error grew from {previous.rms_position_mm:.4f} mm to "
                     f"{stats.rms_position_mm:.4f} mm RMS: the learning diverges, lower the gain")

    legs = None
    if robot is not None:
        legs = check_within_stroke(robot, commanded, f"refined command (iteration {iteration})")
    return RefinementResult(time_s=time_s, desired=desired, executed=executed, commanded=commanded,
                            error=error, stats=stats, previous=previous, iteration=int(iteration),
                            status=status, diverging=bool(diverging), ratio=ratio,
                            period_s=None if period is None else period / sample_rate,
                            cycles_averaged=int(cycles_averaged), cutoff_hz=float(cutoff),
                            noise_gain=noise_gain, expected_floor_mm=expected, leg_lengths_mm=legs,
                            config=config, notes=notes)


def _checked_inputs(time_s: ArrayLike, desired: ArrayLike, executed: ArrayLike, measured: ArrayLike,
                    iteration: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return the arrays of :func:`refine_command` as floats, each checked against the time base."""
    time_s = np.asarray(time_s, dtype=float).reshape(-1)
    desired = check_poses(desired, "desired trajectory")
    executed = np.asarray(executed, dtype=float)
    measured = np.asarray(measured, dtype=float)
    n = time_s.size
    for name, arr in (("desired", desired), ("executed command", executed), ("measured poses", measured)):
        if arr.shape != (n, 6):
            raise RefineError(f"{name}: expected shape ({n}, 6) on the desired time base, got {arr.shape}")
    if n < 2 or np.any(np.diff(time_s) <= 0):
        raise RefineError("desired trajectory: time_s must increase (at least 2 samples)")
    if not np.all(np.isfinite(executed)):
        raise RefineError("executed command: not finite")
    if int(iteration) != iteration or iteration < 1:
        raise RefineError(f"iteration: expected an integer >= 1, got {iteration}")
    return time_s, desired, executed, measured


def _learned_error(time_s: np.ndarray, error: np.ndarray, valid: np.ndarray,
                   period: int | None) -> tuple[np.ndarray, int, float | None]:
    """Return the error to learn from, the cycles averaged into it and the cycle-to-cycle scatter.

    A periodic trajectory's error is averaged over its cycles (gaps filled after); the
    scatter of the cycles after the first about their mean is the measurement's noise
    floor (mm RMS, ``None`` when too few samples). Otherwise the error with its gaps filled.
    """
    if period is None:
        return _fill_gaps(time_s, error), 1, None
    masked = np.where(valid[:, None], error, np.nan)
    learned, cycles_averaged = _cycle_average(masked, period)
    learned = _fill_gaps(time_s, learned)
    cycles = time_s.size // period
    steady = masked[period:cycles * period].reshape(cycles - 1, period, 6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        dev = steady[..., :3] - np.nanmean(steady[..., :3], axis=0)
    k = np.sum(np.isfinite(dev[..., 0]))
    scatter = None
    if k > period:
        scatter = float(np.sqrt(np.nansum(dev**2) / (k - period)))  # unbiased over the cycle means
    return learned, cycles_averaged, scatter


def _learning_step(learned: np.ndarray, learning_matrix: ArrayLike | None) -> np.ndarray:
    """Return ``L`` applied to the learned error, (N, 6); ``L`` is (6, 6), (N, 6, 6) or identity."""
    if learning_matrix is None:
        return learned
    n = learned.shape[0]
    lm = np.asarray(learning_matrix, dtype=float)
    if lm.shape == (6, 6):
        step = learned @ lm.T
    elif lm.shape == (n, 6, 6):
        step = np.einsum("nij,nj->ni", lm, learned)
    else:
        raise RefineError(f"learning_matrix: expected shape (6, 6) or ({n}, 6, 6), got {lm.shape}")
    if not np.all(np.isfinite(step)):
        raise RefineError("learning_matrix: not finite")
    return step


def _iteration_status(stats: ErrorStats, previous: ErrorStats | None, floor: float | None,
                      expected: float | None, config: RefineConfig) -> tuple[str, bool, float | None]:
    """Return the status (one of :data:`REFINE_STATUSES`), whether it diverges, and the RMS ratio."""
    ratio = None if previous is None else stats.rms_position_mm / max(previous.rms_position_mm, 1e-12)
    at_floor = floor is not None and stats.rms_position_mm <= math.sqrt(2.0) * max(floor, expected or 0.0)
    diverging = (ratio is not None and ratio > 1.0 + config.divergence_tolerance and not at_floor)
    if previous is None:
        status = "at noise floor" if at_floor else "first"
    elif diverging:
        status = "diverging"
    elif at_floor:
        status = "at noise floor"
    elif ratio is not None and ratio < 1.0:
        status = "converging"
    else:
        status = "stalled"
    return status, diverging, ratio
