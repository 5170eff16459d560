"""Which parameters a calibration design determines, and which stay at nominal.

Two decisions on the whitened identification Jacobian ``J`` (M, K) at the commanded
(noise-free) poses, every parameter in mm (docs/calibration.md, "Identifiability"):

1. Numerical rank: singular values of ``J`` with unit-norm columns above
   ``rcond * s_max`` (Hansen, *Rank-Deficient and Discrete Ill-Posed Problems*,
   SIAM 1998, ch. 3).  What lies in the null space cannot be identified at all.
2. The estimated subset: columns in the order of QR with column pivoting of ``J``
   (Businger and Golub, Numer. Math. 7, 1965; used for the identifiable parameters
   of robot calibration by Khalil, Gautier and Enguehard, Robotica 9, 1991), the
   longest prefix, at most the rank, whose standard uncertainties (conditional on
   the others at nominal) are all at most ``max_uncertainty_mm``.  The remaining
   parameters are fixed at their nominal values.  A direction determined only to
   within more than the size of the errors themselves does more harm than good
   where the calibration runs did not move (measured in docs/calibration.md).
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
    max_uncertainty_mm : float
        The limit on the standard uncertainty of an estimated parameter.
    parameter_names : tuple of str
    subset_condition_number : float
        Condition number of the estimated columns (unit-norm), ``nan`` when none.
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
    max_uncertainty_mm: float
    parameter_names: tuple[str, ...]
    subset_condition_number: float = math.nan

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
        weak = len(fixed) - (total - self.rank)
        why = f"these runs cannot identify them (rank {self.rank} of {total})"
        if weak > 0:
            why += (f" or, {weak} of them, not to within {self.max_uncertainty_mm:g} mm (standard "
                    f"uncertainty)")
        return f"fixed {len(fixed)} of {total} parameters at nominal: {why}: {', '.join(fixed)}"


def select_parameters(design_w: np.ndarray, rank: int, max_uncertainty_mm: float,
                      residual_scale: float = 1.0) -> tuple[np.ndarray, float]:
    """Choose the estimated subset: pivoted-QR order, uncertainty-limited prefix.

    Parameters
    ----------
    design_w : numpy.ndarray, shape (M, K)
        Whitened identification Jacobian (residual / sigma per mm of parameter).
    rank : int
        Numerical rank (upper bound on the subset size).
    max_uncertainty_mm : float
        Largest standard uncertainty an estimated parameter may have.
    residual_scale : float
        Multiplies the uncertainties (``sqrt(chi2/dof)`` of an unweighted fit).

    Returns
    -------
    estimated : numpy.ndarray, shape (K,), bool
    subset_condition_number : float
    """
    n_params = design_w.shape[1]
    estimated = np.zeros(n_params, dtype=bool)
    if rank == 0:
        return estimated, math.nan
    _, upper, order = scipy.linalg.qr(design_w, mode="economic", pivoting=True)
    keep = 0
    for size in range(rank, 0, -1):
        inv = scipy.linalg.solve_triangular(upper[:size, :size], np.eye(size))
        sigma = residual_scale * np.linalg.norm(inv, axis=1)  # rows of R^-1: u of each column
        if np.all(sigma <= max_uncertainty_mm):
            keep = size
            break
    estimated[order[:keep]] = True
    if keep == 0:
        return estimated, math.nan
    cols = design_w[:, estimated]
    singular = np.linalg.svd(cols / np.linalg.norm(cols, axis=0), compute_uv=False)
    return estimated, float(singular[0] / singular[-1])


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


def assess(design_w: np.ndarray, names: tuple[str, ...], rcond: float, max_uncertainty_mm: float,
           null_combinations: tuple[str, ...], gauge: str, residual_scale: float = 1.0
           ) -> Identifiability:
    """Rank, conditioning and the estimated subset of a calibration design.

    Parameters
    ----------
    design_w : numpy.ndarray, shape (M, K)
        Whitened identification Jacobian at the commanded poses.
    names : tuple of str, length K
    rcond : float
        Relative singular-value threshold of the rank decision.
    max_uncertainty_mm : float
        Limit on the standard uncertainty of an estimated parameter.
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
    estimated, subset_cond = select_parameters(design_w, rank, max_uncertainty_mm, residual_scale)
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
        max_uncertainty_mm=float(max_uncertainty_mm),
        parameter_names=tuple(names),
        subset_condition_number=subset_cond,
    )
