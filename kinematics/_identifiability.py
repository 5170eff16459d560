"""Which parameters a calibration design determines, and which stay at nominal.

Two decisions on the whitened identification Jacobian ``J`` (M, K) at the commanded
(noise-free) poses, every parameter in mm (docs/calibration.md, "Identifiability"):

1. Numerical rank: singular values of ``J`` with unit-norm columns above
   ``rcond * s_max`` (Hansen, *Rank-Deficient and Discrete Ill-Posed Problems*,
   SIAM 1998, ch. 3).  What lies in the null space cannot be identified at all.
2. The estimated subset: columns in the order of QR with column pivoting of ``J``
   (Businger and Golub, Numer. Math. 7, 1965; used for the identifiable parameters
   of robot calibration by Khalil, Gautier and Enguehard, Robotica 9, 1991), the
   prefix, at most the rank, with the least expected error over the robot's
   workspace for geometric errors of a typical size (bias of what stays at nominal
   plus noise of what is estimated, :func:`select_parameters`).  The remaining
   parameters are fixed at their nominal values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg


@dataclass(frozen=True)
class Identifiability:
    """How well the data determine the parameters, and which ones were estimated.

    Attributes
    ----------
    singular_values : numpy.ndarray, shape (K,)
        Of the whitened identification Jacobian with unit-norm columns, descending.
    rank : int
        Number above ``rcond * s_max`` (the numerical rank).
    condition_number : float
        ``s_max / s_rank`` over the identifiable directions.
    condition_number_full : float
        ``s_max / s_K`` (infinite when rank-deficient).
    noise_amplification : float
        ``s_rank**2 / s_max`` (Nahvi and Hollerbach's O4 index; larger is better).
    identifiable : numpy.ndarray, shape (K,), bool
        Parameters with no component in the numerical null space (identifiable on
        their own).
    null_combinations : tuple of str
        The non-identifiable parameter combinations in physical units.
    gauge : str
        How the gauge (the null space) is fixed.
    estimated : numpy.ndarray, shape (K,), bool
        Parameters the fit estimated; the others are fixed at nominal.
    typical_error_mm : float
        The typical size of the geometric errors the selection assumed.
    parameter_names : tuple of str
    subset_condition_number : float
        Condition number of the estimated columns (unit-norm), ``nan`` when none.
    workspace_risk_mm2 : numpy.ndarray, shape (rank + 1,)
        Expected mean squared workspace error with the first ``k`` parameters of
        the pivoted-QR order estimated, ``k = 0 .. rank`` (mm^2).
    """

    singular_values: np.ndarray
    rank: int
    condition_number: float
    condition_number_full: float
    noise_amplification: float
    identifiable: np.ndarray
    null_combinations: tuple[str, ...]
    gauge: str
    estimated: np.ndarray
    typical_error_mm: float
    parameter_names: tuple[str, ...]
    subset_condition_number: float = math.nan
    workspace_risk_mm2: np.ndarray | None = None

    @property
    def fixed_names(self) -> tuple[str, ...]:
        """Names of the parameters fixed at nominal."""
        return tuple(n for n, e in zip(self.parameter_names, self.estimated, strict=True) if not e)

    @property
    def n_estimated(self) -> int:
        """Number of estimated parameters."""
        return int(np.sum(self.estimated))

    def statement(self) -> str:
        """One line: which parameters were fixed at nominal, and why ("" when none)."""
        fixed = self.fixed_names
        if not fixed:
            return ""
        total = len(self.parameter_names)
        blind = total - self.rank
        weak = len(fixed) - blind
        parts = []
        if blind:
            parts.append(f"these runs cannot identify {'them' if not weak else f'{blind} of them'} "
                         f"(rank {self.rank} of {total})")
        if weak:
            parts.append(f"estimating {'them' if not blind else f'the other {weak}'} would make the "
                         f"expected error over the workspace larger (for geometric errors of about "
                         f"{self.typical_error_mm:g} mm)")
        return (f"fixed {len(fixed)} of {total} parameters at nominal: {', and '.join(parts)}: "
                f"{', '.join(fixed)}")


def select_parameters(design_w: np.ndarray, rank: int, workspace_jac: np.ndarray, typical_error_mm: float,
                      residual_scale: float = 1.0) -> tuple[np.ndarray, float, np.ndarray]:
    """Choose the estimated subset: pivoted-QR order, the prefix of least expected workspace error.

    For the prefix ``S`` of the pivoted-QR order (size ``k <= rank``) the linearised
    estimate is ``theta_S = J_S^+ (J theta + noise)`` and the rest stay 0, so the
    parameter error is ``(M_S - I) theta + J_S^+ noise`` with ``M_S = J_S^+ J``.  For
    geometric errors ``theta ~ N(0, typical_error_mm^2 I)`` its expected squared effect on
    the workspace Jacobian ``W`` is::

        risk(k) = error_scale^2 ||W (M_S - I)||_F^2 + trace(W_S C_S W_S^T),   C_S = (J_S^T J_S)^-1

    (bias of what stays at nominal plus the noise of what is estimated); the ``k``
    with the least risk wins.  With the QR factors ``J P = Q R`` this needs only ``R``.

    Parameters
    ----------
    design_w : numpy.ndarray, shape (M, K)
        Whitened identification Jacobian (residual / sigma per mm of parameter).
    rank : int
        Numerical rank (upper bound on the subset size).
    workspace_jac : numpy.ndarray, shape (L, K)
        Effect of the parameters on what the robot is used for (leg lengths or
        point positions at poses spread over its workspace), mm per mm.
    typical_error_mm : float
        Typical size of the geometric errors (the prior's standard deviation).
    residual_scale : float
        Multiplies the noise (``sqrt(chi2/dof)`` of an unweighted fit).

    Returns
    -------
    estimated : numpy.ndarray, shape (K,), bool
    subset_condition_number : float
    risk_mm2 : numpy.ndarray, shape (rank + 1,)
        Expected mean squared workspace error for ``k = 0 .. rank``, mm^2.
    """
    n_params = design_w.shape[1]
    estimated = np.zeros(n_params, dtype=bool)
    if rank == 0:
        return estimated, math.nan, np.zeros(1)
    # Only small matrices from here on: scipy's multithreaded BLAS is ~100x slower on tall thin
    # ones when the cores are shared (pivoted QR of 900 x 42: 1.3 s), numpy's QR is not.  The
    # pivoted QR of R0 (J = Q0 R0) has J's pivots; ||W X|| = ||R_W X|| with W = Q_W R_W.
    _, upper, order = scipy.linalg.qr(np.linalg.qr(design_w, mode="r"), pivoting=True)
    work = np.linalg.qr(workspace_jac[:, order], mode="r")  # -> (K, K), pivoted column order
    rows = max(workspace_jac.shape[0], 1)
    # leading blocks of an upper-triangular inverse are the inverses of the leading blocks
    inverse = np.linalg.inv(upper[:rank, :rank])
    risk = np.empty(rank + 1)
    risk[0] = typical_error_mm**2 * float(np.sum(work**2)) / rows
    for size in range(1, rank + 1):
        inv = inverse[:size, :size]  # R_k^-1
        moved = -np.eye(n_params)  # M_S - I in pivoted coordinates -> (K, K)
        moved[:size] += np.einsum("ij,jk->ik", inv, upper[:size])
        bias = typical_error_mm**2 * float(np.sum(np.einsum("ij,jk->ik", work, moved) ** 2))
        noise = residual_scale**2 * float(np.sum(np.einsum("ij,jk->ik", work[:, :size], inv) ** 2))
        risk[size] = (bias + noise) / rows
    keep = int(np.argmin(risk))
    estimated[order[:keep]] = True
    if keep == 0:
        return estimated, math.nan, risk
    cols = design_w[:, estimated]
    singular = np.linalg.svd(cols / np.linalg.norm(cols, axis=0), compute_uv=False)
    return estimated, float(singular[0] / singular[-1]), risk


def spectrum(design_w: np.ndarray, rcond: float) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """Singular values of the column-scaled Jacobian, the rank, the null space and the norms.

    Parameters
    ----------
    design_w : numpy.ndarray, shape (M, K)
    rcond : float

    Returns
    -------
    singular : numpy.ndarray, shape (K,)
    rank : int
    null_scaled : numpy.ndarray, shape (K, K - rank)
        Null-space basis in column-scaled units.
    norms : numpy.ndarray, shape (K,)
        Column norms (1 where a column is zero).
    """
    norms = np.linalg.norm(design_w, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    # a true SVD, not the Gram matrix: the rank decision needs eps * cond accuracy
    _, singular, vt = np.linalg.svd(design_w / norms, full_matrices=False)
    rank = int(np.sum(singular > rcond * singular[0])) if singular[0] > 0 else 0
    return singular, rank, vt[rank:].T, norms


def assess(design_w: np.ndarray, names: tuple[str, ...], rcond: float, workspace_jac: np.ndarray,
           typical_error_mm: float, null_combinations: tuple[str, ...], gauge: str,
           residual_scale: float = 1.0) -> Identifiability:
    """Rank, conditioning and the estimated subset of a calibration design.

    Parameters
    ----------
    design_w : numpy.ndarray, shape (M, K)
        Whitened identification Jacobian at the commanded poses.
    names : tuple of str, length K
    rcond : float
        Relative singular-value threshold of the rank decision.
    workspace_jac : numpy.ndarray, shape (L, K)
        Effect of the parameters over the robot's workspace (see :func:`select_parameters`).
    typical_error_mm : float
        Typical size of the geometric errors.
    null_combinations : tuple of str
        Description of the null space (the caller knows its structure).
    gauge : str
    residual_scale : float
        ``sqrt(chi2/dof)`` for an unweighted fit, 1 otherwise.

    Returns
    -------
    Identifiability
    """
    singular, rank, null_scaled, _ = spectrum(design_w, rcond)
    estimated, subset_cond, risk = select_parameters(design_w, rank, workspace_jac, typical_error_mm,
                                                     residual_scale)
    s_min = singular[rank - 1] if rank else 0.0
    return Identifiability(
        singular_values=singular,
        rank=rank,
        condition_number=float(singular[0] / s_min) if rank else math.inf,
        condition_number_full=(float(singular[0] / singular[-1]) if rank == len(names) else math.inf),
        noise_amplification=float(s_min**2 / singular[0]) if rank else 0.0,
        identifiable=np.linalg.norm(null_scaled, axis=1) < 1e-3,
        null_combinations=null_combinations,
        gauge=gauge,
        estimated=estimated,
        typical_error_mm=float(typical_error_mm),
        parameter_names=tuple(names),
        subset_condition_number=subset_cond,
        workspace_risk_mm2=risk,
    )
