"""Runs as model data: features, causal windows, the run-wise split, normalisation.

A run is a :class:`RunSeries` (commanded poses and measured pose error on one time
base).  Training and test runs are disjoint by construction (whole runs are given to
training or to evaluation); inside every training run the first ``1 - f`` of the
samples train and the chronological tail ``f`` validates (the paper's 3:2 for
``f = 0.4``).  Windows are built inside each run only, so no window mixes runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._exceptions import ModelError

_STD_FLOOR = 1e-9


@dataclass(frozen=True, eq=False)
class RunSeries:
    """One run's commanded trajectory and pose error, sample by sample.

    Attributes
    ----------
    name : str
    time_s : numpy.ndarray, shape (N,)
    commanded : numpy.ndarray, shape (N, 6)
        Commanded poses (mm, deg).
    error : numpy.ndarray, shape (N, 6) or None
        Measured pose error, measured − commanded; None for prediction-only runs.
    valid : numpy.ndarray, shape (N,) bool
        Samples whose error may be used as a target or scored.
    truth_error : numpy.ndarray, shape (N, 6) or None
        Noise-free pose error (true pose − commanded) of simulated runs.
    source_rows : numpy.ndarray, shape (N,) int, or None
        Rows of the campaign's error series these samples came from (frames outside
        the commanded span are left out); None when the samples are the whole series.
    source_length : int or None
        Length F of that error series.
    """

    name: str
    time_s: np.ndarray
    commanded: np.ndarray
    error: np.ndarray | None = None
    valid: np.ndarray | None = None
    truth_error: np.ndarray | None = None
    source_rows: np.ndarray | None = None
    source_length: int | None = None

    def __post_init__(self) -> None:
        time_s = np.asarray(self.time_s, dtype=float).reshape(-1)
        commanded = np.asarray(self.commanded, dtype=float)
        n = time_s.shape[0]
        if commanded.shape != (n, 6):
            raise ModelError(f"run {self.name}: commanded must be (N, 6) with N = {n}, got "
                             f"{commanded.shape}")
        if n == 0:
            raise ModelError(f"run {self.name}: no samples")
        if not np.all(np.isfinite(commanded)) or not np.all(np.isfinite(time_s)):
            raise ModelError(f"run {self.name}: commanded poses or time_s hold non-finite values")
        if n > 1 and np.any(np.diff(time_s) <= 0):
            raise ModelError(f"run {self.name}: time_s does not increase")
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "commanded", commanded)
        for field in ("error", "truth_error"):
            value = getattr(self, field)
            if value is not None:
                value = np.asarray(value, dtype=float)
                if value.shape != (n, 6):
                    raise ModelError(f"run {self.name}: {field} must be ({n}, 6), got {value.shape}")
                object.__setattr__(self, field, value)
        valid = np.ones(n, bool) if self.valid is None else np.asarray(self.valid, bool).reshape(-1)
        if valid.shape != (n,):
            raise ModelError(f"run {self.name}: valid must be ({n},), got {valid.shape}")
        if self.error is not None:
            valid = valid & np.all(np.isfinite(self.error), axis=1)
        object.__setattr__(self, "valid", valid)

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @classmethod
    def from_run_data(cls, run: object) -> RunSeries:
        """Build from a ``metrology.RunData`` (its ``errors`` and optional ``truth``).

        Parameters
        ----------
        run : metrology.RunData

        Returns
        -------
        RunSeries
        """
        name = getattr(run, "name", "?")
        errors = getattr(run, "errors", None)
        if errors is None:
            raise ModelError(f"run {name}: has no commanded-vs-measured errors (ingest it with its "
                             f"commanded trajectory and derive its poses first)")
        commanded = np.asarray(errors.commanded, dtype=float)
        time_s = np.asarray(errors.time_s, dtype=float)
        rows = np.flatnonzero(np.all(np.isfinite(commanded), axis=1) & np.isfinite(time_s))
        if rows.size == 0:
            raise ModelError(f"run {name}: no measured frame lies inside the commanded trajectory")
        truth_error = None
        truth = getattr(run, "truth", None)
        if truth is not None and len(truth) > 1:
            truth_poses = np.column_stack([np.interp(time_s[rows], truth.time_s, truth.poses[:, j])
                                           for j in range(6)])
            truth_error = truth_poses - commanded[rows]
        return cls(name=name, time_s=time_s[rows], commanded=commanded[rows],
                   error=np.asarray(errors.error, dtype=float)[rows],
                   valid=np.asarray(errors.valid, bool)[rows], truth_error=truth_error,
                   source_rows=rows, source_length=len(time_s))


def velocities(time_s: np.ndarray, commanded: np.ndarray) -> np.ndarray:
    """Commanded pose rates (mm/s, deg/s) by backward differences, zero at the first sample.

    Backward differences are causal (a real-time predictor knows only the past) and
    treat the platform as at rest before the run starts, which is what a servo
    sees when a trajectory begins from standstill.

    Parameters
    ----------
    time_s : numpy.ndarray, shape (N,)
    commanded : numpy.ndarray, shape (N, 6)

    Returns
    -------
    numpy.ndarray, shape (N, 6)

    Examples
    --------
    >>> import numpy as np
    >>> velocities(np.array([0.0, 0.5, 1.0]), np.outer([0.0, 1.0, 3.0], np.ones(6)))[:, 0]
    array([0., 2., 4.])
    """
    rates = np.zeros_like(commanded, dtype=float)
    if commanded.shape[0] > 1:
        rates[1:] = np.diff(commanded, axis=0) / np.diff(time_s)[:, None]
    return rates


def input_features(time_s: np.ndarray, commanded: np.ndarray, inputs: str) -> np.ndarray:
    """Per-sample network input channels: pose (6) or pose and velocity (12).

    Parameters
    ----------
    time_s : numpy.ndarray, shape (N,)
    commanded : numpy.ndarray, shape (N, 6)
    inputs : str
        ``"pose"`` or ``"pose+velocity"``.

    Returns
    -------
    numpy.ndarray, shape (N, C)
    """
    if inputs == "pose":
        return np.asarray(commanded, dtype=float)
    return np.concatenate([commanded, velocities(time_s, commanded)], axis=1)


def base_features(time_s: np.ndarray, commanded: np.ndarray, feature_set: str) -> np.ndarray:
    """Regression features (no intercept) of the linear model / recommended base.

    ``pose``: the 6 pose values; ``pose+velocity``: and their 6 rates;
    ``pose+velocity+quadratic``: and the 21 products of pose pairs (mm², mm·deg, deg²).

    Parameters
    ----------
    time_s : numpy.ndarray, shape (N,)
    commanded : numpy.ndarray, shape (N, 6)
    feature_set : str

    Returns
    -------
    numpy.ndarray, shape (N, 6 | 12 | 33)
    """
    commanded = np.asarray(commanded, dtype=float)
    if feature_set == "pose":
        return commanded
    parts = [commanded, velocities(time_s, commanded)]
    if feature_set == "pose+velocity+quadratic":
        rows, cols = np.triu_indices(6)
        parts.append(commanded[:, rows] * commanded[:, cols])
    return np.concatenate(parts, axis=1)


def causal_windows(features: np.ndarray, window: int) -> np.ndarray:
    """Window ending at every sample, the run's first sample repeated before its start.

    Parameters
    ----------
    features : numpy.ndarray, shape (N, C)
    window : int
        T, samples per window.

    Returns
    -------
    numpy.ndarray, shape (N, T, C)
        A read-only view where possible; copy before writing.
    """
    count, channels = features.shape
    padded = np.empty((count + window - 1, channels), dtype=features.dtype)
    padded[window - 1:] = features
    if count:
        padded[:window - 1] = features[0]
    # window i is rows i .. i + T - 1 of the padded (contiguous) array: a strided view made
    # with the ndarray constructor (a few microseconds, where sliding_window_view's checks
    # cost ~0.1 ms, a third of a one-window prediction)
    row, column = padded.strides
    windows = np.ndarray((count, window, channels), padded.dtype, buffer=padded, strides=(row, row, column))
    windows.flags.writeable = False
    return windows


@dataclass(frozen=True)
class Normalisation:
    """Affine scaling fitted on training samples only: ``(value - mean) / std``.

    Attributes
    ----------
    mean : numpy.ndarray, shape (C,)
    std : numpy.ndarray, shape (C,)
        Constant channels get std 1 (their centred value is passed through).
    """

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, values: np.ndarray) -> Normalisation:
        """Fit on (n, C) training values.

        Parameters
        ----------
        values : numpy.ndarray, shape (n, C)

        Returns
        -------
        Normalisation
        """
        mean = values.mean(axis=0)
        std = values.std(axis=0)
        return cls(mean=mean, std=np.where(std > _STD_FLOOR * (1.0 + np.abs(mean)), std, 1.0))

    def apply(self, values: np.ndarray) -> np.ndarray:
        """Scale values (…, C).

        Returns
        -------
        numpy.ndarray
        """
        return (values - self.mean) / self.std

    def invert(self, values: np.ndarray) -> np.ndarray:
        """Undo :meth:`apply`.

        Returns
        -------
        numpy.ndarray
        """
        return values * self.std + self.mean


@dataclass(frozen=True)
class SplitIndices:
    """Which samples of which training run train and which validate.

    Attributes
    ----------
    run_names : tuple of str
    train : tuple of numpy.ndarray
        Per run, indices of valid samples used for fitting.
    validation : tuple of numpy.ndarray
        Per run, indices of valid samples after every training index of that run.
    """

    run_names: tuple[str, ...]
    train: tuple[np.ndarray, ...]
    validation: tuple[np.ndarray, ...]


def split_runs(runs: Sequence[RunSeries], validation_fraction: float) -> SplitIndices:
    """Chronological train/validation split inside every training run.

    Parameters
    ----------
    runs : sequence of RunSeries
        Training runs (each with ``error``); names must be distinct.
    validation_fraction : float
        Tail fraction of every run held out.

    Returns
    -------
    SplitIndices
    """
    if not runs:
        raise ModelError("training needs at least one run")
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ModelError(f"training runs: duplicate run names in {', '.join(names)}")
    train, validation = [], []
    for run in runs:
        if run.error is None:
            raise ModelError(f"run {run.name}: has no measured error to train on")
        cut = int(round(len(run) * (1.0 - validation_fraction)))
        usable = np.flatnonzero(run.valid)
        train.append(usable[usable < cut])
        validation.append(usable[usable >= cut])
        if train[-1].size == 0:
            raise ModelError(f"run {run.name}: no valid samples in its training part")
    return SplitIndices(tuple(names), tuple(train), tuple(validation))
