"""Best rigid motion between matched point sets (Kabsch)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class RigidFit:
    """Least-squares rigid motions ``target ≈ rotation @ source + translation_mm``.

    Attributes
    ----------
    rotation : numpy.ndarray, shape (..., 3, 3)
        Proper rotations (determinant +1).
    translation_mm : numpy.ndarray, shape (..., 3)
    rms_mm : numpy.ndarray, shape (...)
        Root-mean-square distance between the moved source and the target points.
    """

    rotation: np.ndarray
    translation_mm: np.ndarray
    rms_mm: np.ndarray

    @property
    def transform(self) -> np.ndarray:
        """Homogeneous transforms, shape (..., 4, 4)."""
        out = np.zeros(self.rotation.shape[:-2] + (4, 4))
        out[..., :3, :3] = self.rotation
        out[..., :3, 3] = self.translation_mm
        out[..., 3, 3] = 1.0
        return out


def kabsch(source_mm: ArrayLike, target_mm: ArrayLike) -> RigidFit:
    """Fit the rigid motion that maps ``source_mm`` onto ``target_mm`` (Kabsch, SVD).

    Both sets broadcast against each other over their leading dimensions, so one
    source (m, 3) can be fitted to K candidate targets (K, m, 3) in one call.

    Parameters
    ----------
    source_mm, target_mm : array_like, shape (..., m, 3)
        Matched points (row i of one set corresponds to row i of the other), m >= 3.

    Returns
    -------
    RigidFit

    Examples
    --------
    >>> import numpy as np
    >>> from metro.core import rotation_matrices
    >>> src = np.array([[0.0, 0, 0], [100, 0, 0], [0, 50, 0], [0, 0, 20]])
    >>> rot = rotation_matrices([10.0, -5.0, 30.0])
    >>> fit = kabsch(src, src @ rot.T + [1.0, 2.0, 3.0])
    >>> bool(np.allclose(fit.rotation, rot)), bool(np.allclose(fit.translation_mm, [1, 2, 3]))
    (True, True)
    """
    source = np.asarray(source_mm, dtype=float)
    target = np.asarray(target_mm, dtype=float)
    count = source.shape[-2]
    source_centre = source.sum(axis=-2, keepdims=True) / count  # -> (..., 1, 3)
    target_centre = target.sum(axis=-2, keepdims=True) / count
    a = source - source_centre
    b = target - target_centre
    covariance = np.swapaxes(a, -1, -2) @ b  # -> (..., 3, 3)
    u, _, vt = np.linalg.svd(covariance)
    product = u @ vt
    # proper rotations only: where det(U V^T) = -1, flip U's last column
    improper = _det3(product) < 0
    if np.any(improper):
        u[improper, :, 2] *= -1.0
        product[improper] = u[improper] @ vt[improper]
    rotation = np.swapaxes(product, -1, -2)  # target = R source
    residual = b - a @ product  # -> (..., m, 3): b - a R^T
    rms = np.sqrt((residual ** 2).sum(axis=-1).sum(axis=-1) / count)
    translation = target_centre[..., 0, :] - (source_centre @ product)[..., 0, :]
    return RigidFit(rotation=rotation, translation_mm=translation, rms_mm=rms)


def _det3(matrices: np.ndarray) -> np.ndarray:
    """Return the determinants of (..., 3, 3) matrices, in closed form (no LAPACK call per matrix)."""
    m = matrices
    return (m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
            - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
            + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0]))
