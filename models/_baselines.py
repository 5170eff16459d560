"""Least-squares baselines: constant offset and linear regression on pose features.

Both are a :class:`LinearBase`: ``error ≈ [1, z(features)] @ coef`` with ``z`` the
training-data normalisation of the features.  The offset baseline has no features
(only the intercept: the mean training error); ``linear`` uses ``pose``,
``pose+velocity`` or ``pose+velocity+quadratic`` features.  The recommended model
uses the same base and learns its residual with a GRU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._dataset import Normalisation, base_features


@dataclass(frozen=True)
class LinearBase:
    """A fitted least-squares map from commanded-pose features to pose error.

    Attributes
    ----------
    feature_set : str or None
        None for the offset baseline (intercept only).
    normalisation : Normalisation or None
        Feature scaling fitted on the training samples.
    coef : numpy.ndarray, shape (1 + F, 6)
        Intercept row, then one row per feature.
    """

    feature_set: str | None
    normalisation: Normalisation | None
    coef: np.ndarray

    @classmethod
    def fit(cls, time_s_list: list[np.ndarray], commanded_list: list[np.ndarray],
            error_list: list[np.ndarray], index_list: list[np.ndarray],
            feature_set: str | None) -> LinearBase:
        """Least-squares fit on the selected samples of several runs.

        Parameters
        ----------
        time_s_list, commanded_list, error_list : lists of numpy.ndarray
            Per run: (N,), (N, 6), (N, 6).
        index_list : list of numpy.ndarray
            Per run, the sample indices to fit on.
        feature_set : str or None
            None fits the constant offset.

        Returns
        -------
        LinearBase
        """
        targets = np.concatenate([e[i] for e, i in zip(error_list, index_list, strict=True)])
        if feature_set is None:
            return cls(None, None, targets.mean(axis=0, keepdims=True))
        features = np.concatenate([base_features(t, c, feature_set)[i] for t, c, i in
                                   zip(time_s_list, commanded_list, index_list, strict=True)])
        normalisation = Normalisation.fit(features)
        design = np.column_stack([np.ones(len(features)), normalisation.apply(features)])
        coef, *_ = np.linalg.lstsq(design, targets, rcond=None)
        return cls(feature_set, normalisation, coef)

    def predict(self, time_s: np.ndarray, commanded: np.ndarray) -> np.ndarray:
        """Predicted pose error (N, 6) for commanded poses (N, 6) at times (N,).

        Returns
        -------
        numpy.ndarray, shape (N, 6)
        """
        if self.feature_set is None:
            return np.repeat(self.coef, commanded.shape[0], axis=0)
        features = self.normalisation.apply(base_features(time_s, commanded, self.feature_set))
        return features @ self.coef[1:] + self.coef[0]
