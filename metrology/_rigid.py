"""Rigid-body target frames: least-squares fit of the nominal layout to the measured targets.

METHODS (the ``"rigid"`` frame method of :func:`metrology.derive_poses`)
-------------------------------------------------------------------------
Per frame and group, the nominal positions ``s_i`` (the layout TOML, in the target
frame) are fitted to the measured targets ``p_i`` (camera frame) by the rigid motion
minimising ``sum_i |p_i - (R s_i + t)|^2`` over the measured targets only: the SVD
solution of the orthogonal Procrustes problem (Kabsch 1976, Acta Cryst. A32, 922;
Arun, Huang & Blostein 1987, IEEE TPAMI 9(5), 698; with the reflection guard of
Umeyama 1991, IEEE TPAMI 13(4), 376), computed by :func:`core.kabsch`. Then
``target2cam = (R, t)`` replaces the circle frame in the chain of
:mod:`metrology._frames`. Any >= 3 non-collinear targets define a frame (no circle,
no first-listed target needed); missing targets are left out of the sums.

First order. With ``a_i = R (s_i - s_bar)`` and ``q_i = p_i - p_bar`` the optimum
satisfies ``sum_i a_i x q_i = 0``. Differentiating that condition (rotation
perturbed as ``(I + [phi]x) R``) gives, exactly to first order and for any residuals,

    phi = K^-1 sum_i a_i x dp_i,     K = sum_i ((a_i . q_i) I - a_i q_i^T)
    dt  = mean_i dp_i + [R s_bar]x phi

(for zero residuals ``K`` is the inertia tensor of the layout, as in Arun et al.).
These (dc, phi) rows are the frame Jacobian that :func:`metrology._frames.pose_jacobians`
carries to ``platform2base`` and the Euler angles.

Residual gate: the residual ``r_i = p_i - R s_i - t`` of each measured target from
its fitted nominal position, in units of its per-coordinate sigma. To first order and
for isotropic noise ``cov r_i = sigma^2 P_i``, ``P_i = I - H_ii``, with the fit's
leverage ``H_ii = I / N - [a_i]x K^-1 [a_i]x``; so ``m_i = r_i^T P_i^+ r_i / sigma^2``
is chi-square with ``rank P_i`` degrees of freedom. A 3-D distance gated at ``k`` sigma
directly would flag clean frames far more often than the circle's gate (about 4 % of
frames with 5 targets and k = 3), so the ratio reported and gated is the
*normal-equivalent* one: the ``z`` whose two-sided normal tail equals the chi-square
tail of ``m_i`` — a target "3 sigma off" is as improbable as a 3 sigma normal deviation
(checked by simulation in tests/test_pose_rigid.py). Collinear (or coincident)
nominal positions of the measured targets leave the spin about their line undefined:
the frame is degenerate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metro.core import kabsch

from ._circle import fit_rings
from ._frames import RingFrame

# second / first singular value of the centred nominal positions below this: collinear
_COLLINEAR_RATIO = 1e-6


@dataclass(frozen=True, eq=False)
class LayoutFit:
    """Rigid fits of one group over many frames (component layout, frame axis last).

    Attributes
    ----------
    frame : RingFrame
        ``target2cam`` (rotation (3, 3, C), origin (3, C) = the target-frame origin).
    count : numpy.ndarray, shape (C,)
        Measured targets.
    degenerate : numpy.ndarray, shape (C,), bool
        >= 3 targets but collinear nominal positions.
    residual_mm : numpy.ndarray, shape (n, C)
        Distance of each target from its fitted nominal position; NaN where missing.
    residual_vector_mm : numpy.ndarray, shape (C, n, 3)
        ``p_i - R s_i - t`` (0 where missing).
    centred_rotated : numpy.ndarray, shape (C, n, 3)
        ``a_i = R (s_i - s_bar)`` (0 for missing targets).
    centred_measured : numpy.ndarray, shape (C, n, 3)
        ``q_i = p_i - p_bar`` (0 for missing targets).
    centroid_rotated : numpy.ndarray, shape (C, 3)
        ``R s_bar``.
    use : numpy.ndarray, shape (n, C), bool
    """

    frame: RingFrame
    count: np.ndarray
    degenerate: np.ndarray
    residual_mm: np.ndarray
    residual_vector_mm: np.ndarray
    centred_rotated: np.ndarray
    centred_measured: np.ndarray
    centroid_rotated: np.ndarray
    use: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """A frame exists, shape (C,), bool."""
        return self.frame.ok


def fit_rigid(points: np.ndarray, use: np.ndarray, nominal_mm: np.ndarray) -> LayoutFit:
    """Fit the nominal layout to measured targets, vectorised over frames.

    Parameters
    ----------
    points : numpy.ndarray, shape (3, n, C)
        Measured targets in the camera frame (component layout; NaN where missing).
    use : numpy.ndarray, shape (n, C), bool
        Targets measured.
    nominal_mm : numpy.ndarray, shape (n, 3)
        Nominal positions in the target frame, in the order of ``points``.

    Returns
    -------
    LayoutFit
    """
    nominal = np.asarray(nominal_mm, dtype=float)
    weight = use.T.astype(float)  # -> (C, n)
    count = use.sum(axis=0)
    n_safe = np.maximum(count, 1)[:, None]
    measured = np.where(use[None], points, 0.0).transpose(2, 1, 0)  # -> (C, n, 3)
    source = np.broadcast_to(nominal, measured.shape) * weight[..., None]
    source_centre = source.sum(axis=1) / n_safe  # -> (C, 3)
    target_centre = measured.sum(axis=1) / n_safe
    # missing targets sit at the centroid of the measured ones: they add nothing to the
    # centroids or the cross-covariance, so the unweighted core.kabsch fits the measured subset
    missing = ~use.T[..., None]
    source = np.where(missing, source_centre[:, None], source)
    target = np.where(missing, target_centre[:, None], measured)
    centred_nominal = (source - source_centre[:, None]) * weight[..., None]
    singular = np.linalg.svd(centred_nominal, compute_uv=False)  # -> (C, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        degenerate = (count >= 3) & ~(singular[:, 1] > _COLLINEAR_RATIO * singular[:, 0])
    ok = (count >= 3) & ~degenerate
    fit = kabsch(source, target)
    rotation = fit.rotation  # -> (C, 3, 3): cam = R nominal + t
    moved = np.einsum("cij,nj->cni", rotation, nominal) + fit.translation_mm[:, None]
    residual_vector = np.where(use.T[..., None], measured - moved, 0.0)  # -> (C, n, 3)
    residual = np.where(use.T, np.linalg.norm(residual_vector, axis=-1), np.nan).T  # -> (n, C)
    residual = np.where(ok[None], residual, np.nan)
    centred_rotated = np.einsum("cij,cnj->cni", rotation, centred_nominal)
    centred_measured = (measured - target_centre[:, None]) * weight[..., None]
    centroid_rotated = np.einsum("cij,cj->ci", rotation, source_centre)
    frame = RingFrame(rotation=np.where(ok, rotation.transpose(1, 2, 0), np.nan),
                      origin=np.where(ok, fit.translation_mm.T, np.nan), ok=ok, first_present=ok,
                      height=np.zeros(ok.shape), reach=np.ones(ok.shape))
    return LayoutFit(frame=frame, count=count, degenerate=degenerate, residual_mm=residual,
                    residual_vector_mm=residual_vector,
                    centred_rotated=centred_rotated, centred_measured=centred_measured,
                    centroid_rotated=centroid_rotated, use=use)


def _skew(vectors: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]x`` of (..., 3) vectors -> (..., 3, 3)."""
    out = np.zeros(vectors.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -vectors[..., 2], vectors[..., 1]
    out[..., 1, 0], out[..., 1, 2] = vectors[..., 2], -vectors[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -vectors[..., 1], vectors[..., 0]
    return out


def rigid_frame_jacobian(fit: LayoutFit) -> np.ndarray:
    """First-order change of the rigid frames with respect to the measured targets.

    Rows ``dc`` (origin, 3) then ``phi`` (small rotation in the camera frame, 3), as
    :func:`metrology._frames.ring_frame_jacobian`; see the module docstring.

    Parameters
    ----------
    fit : LayoutFit

    Returns
    -------
    numpy.ndarray, shape (C, 6, 3 n)
        Column ``3 i + k`` is coordinate ``k`` of target ``i``; 0 for missing targets
        and frames without a fit.
    """
    a, q = fit.centred_rotated, fit.centred_measured  # -> (C, n, 3)
    n_frames, n_targets = a.shape[:2]
    weight = fit.use.T.astype(float)  # -> (C, n)
    k = (np.einsum("cni,cni->c", a, q)[:, None, None] * np.eye(3)
         - np.einsum("cni,cnj->cij", a, q))  # -> (C, 3, 3)
    k[~fit.ok] = np.eye(3)  # no fit: any invertible matrix, the rows are zeroed below
    rotation_gain = np.linalg.solve(k[:, None], _skew(a))  # K^-1 [a_i]x -> (C, n, 3, 3)
    mean_gain = (weight / np.maximum(fit.count, 1)[:, None])[..., None, None] * np.eye(3)
    origin_gain = mean_gain + np.matmul(_skew(fit.centroid_rotated)[:, None], rotation_gain)
    jac = np.concatenate([origin_gain, rotation_gain], axis=2)  # -> (C, n, 6, 3)
    jac = jac * weight[..., None, None] * fit.ok[:, None, None, None]
    return np.ascontiguousarray(jac.transpose(0, 2, 1, 3).reshape(n_frames, 6, 3 * n_targets))


def gate_ratios(fit: LayoutFit, sigma_mm: np.ndarray) -> np.ndarray:
    """Normal-equivalent residual ratios of each target (see the module docstring).

    Parameters
    ----------
    fit : LayoutFit
    sigma_mm : numpy.ndarray, shape (n, C)
        Per-coordinate standard uncertainty of each target.

    Returns
    -------
    numpy.ndarray, shape (n, C)
        ``z`` with ``P(|N(0,1)| > z) = P(chi2(rank P_i) > m_i)``; NaN where missing.
    """
    from scipy import special

    a = fit.centred_rotated  # -> (C, n, 3)
    k = (np.einsum("cni,cni->c", a, fit.centred_measured)[:, None, None] * np.eye(3)
         - np.einsum("cni,cnj->cij", a, fit.centred_measured))
    k[~fit.ok] = np.eye(3)
    skew = _skew(a)
    spread = np.matmul(skew, np.linalg.solve(k[:, None], skew))  # [a]x K^-1 [a]x -> (C, n, 3, 3)
    projector = (1.0 - 1.0 / np.maximum(fit.count, 1))[:, None, None, None] * np.eye(3) + spread
    projector = 0.5 * (projector + np.swapaxes(projector, -1, -2))  # P_i = I - H_ii, symmetric
    values, vectors = np.linalg.eigh(projector)  # -> (C, n, 3), (C, n, 3, 3)
    kept = values > 1e-3  # P_i has eigenvalues in [0, 1]; ~0: a direction the fit absorbs
    along = np.einsum("cnij,cni->cnj", vectors, fit.residual_vector_mm)  # r in P's eigenbasis
    with np.errstate(invalid="ignore", divide="ignore"):
        mahalanobis = (np.where(kept, along**2 / values, 0.0).sum(axis=-1).T) / sigma_mm**2  # -> (n, C)
        dof = kept.sum(axis=-1).T.astype(float)
        tail = special.chdtrc(np.maximum(dof, 1.0), mahalanobis)  # P(chi2(dof) > m)
        ratio = special.ndtri(1.0 - tail / 2.0)  # normal-equivalent z
        # far tails underflow to 0 (ratio inf): the raw ratio is then the better figure
        ratio = np.where(np.isfinite(ratio), ratio, np.sqrt(mahalanobis))
    return np.where(np.isfinite(fit.residual_mm) & (dof > 0), ratio, np.nan)


def rigid_frames(points: np.ndarray, nominal_mm: np.ndarray) -> RingFrame:
    """``target2cam`` frames of (3, n, C) targets (NaN where missing) from the nominal layout."""
    return fit_rigid(points, np.isfinite(points).all(axis=0), nominal_mm).frame


def on_circle(nominal_mm: np.ndarray, tolerance_mm: float = 1e-3) -> bool:
    """Whether nominal positions (n, 3) lie on one circle (within ``tolerance_mm``).

    Parameters
    ----------
    nominal_mm : numpy.ndarray, shape (n, 3)
    tolerance_mm : float

    Returns
    -------
    bool
        False for fewer than 3, collinear, or non-concyclic positions.
    """
    points = np.ascontiguousarray(np.asarray(nominal_mm, dtype=float).T[:, :, None])  # -> (3, n, 1)
    if points.shape[1] < 3:
        return False
    fit = fit_rings(points, np.ones(points.shape[1:], dtype=bool))
    if not bool(fit.ok[0]):
        return False
    residual = np.sqrt(fit.normal_res[:, 0] ** 2 + fit.radial_res[:, 0] ** 2)
    return bool(np.nanmax(residual) <= tolerance_mm)
