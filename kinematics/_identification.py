"""42-parameter kinematic calibration from measured poses and commanded leg lengths.

Model (per leg ``i``, per pose ``n``; docs/calibration.md)::

    r_ni = | p_n + R_n (a_i + da_i) - (b_i + db_i) | - (l_cmd_ni + o_i + dl_i)

with ``a_i, b_i`` the nominal joints, ``o_i`` the nominal ``length_offset_mm`` and
``l_cmd`` the lengths the controller commanded.  The 42 corrections
``[da (6x3 row-major), db (6x3 row-major), dl (6)]`` are found by Levenberg-Marquardt
on the IK residuals with the analytic Jacobian, each pose's six residuals whitened by
the leg-space covariance ``J_pose Sigma_pose J_pose^T`` (+ actuator noise).

Gauge: the poses are measured in the base and platform *kinematic* frames (target
frames composed with the robot's fixed ``*_target2kinematic`` transforms), so no rigid
motion of the joint sets is free; what the data cannot separate (for instance
``da_i`` and ``db_i`` when the platform never rotates) lies in the null space of the
identification Jacobian.  Only a subset of parameters chosen by QR with column
pivoting, within the numerical rank and with every standard uncertainty at most
least expected error over the workspace, is estimated; the others stay at nominal
(:mod:`._identifiability`, docs/calibration.md).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from metro.core import POSE_COLUMNS, atomic_path, rotation_matrices, software_version

from ._exceptions import CalibrationError
from ._geometric_errors import GeometricErrors
from ._identifiability import Identifiability
from ._identifiability import assess as _assess
from ._parametrised import (
    _leg_columns,
    command_lengths,
    length_offset_of,
    predict_reached_poses,
    solve_forward,
    with_parameters,
)
from ._poses import check_poses
from ._robot import StewartPlatform

N_PARAMETERS = 42
CONDITION_GUIDANCE = 100.0  # METHODS.md section 6: condition number below ~100

# The matrices here are tall and thin (6N x 42) or tiny.  Multithreaded BLAS is up to
# 100x slower on them when the cores are shared (svd of 900 x 42: 0.3 s instead of
# 4 ms on the 2-core build machine), so products go through einsum (no BLAS) and the
# LM normal equations use the 42 x 42 Gram matrix; identifiability (rank, null space,
# gauge) uses a true SVD, whose accuracy it needs.


def _gram(matrix: np.ndarray) -> np.ndarray:
    """Return ``A^T A`` of an (M, K) matrix without BLAS."""
    return np.einsum("ij,ik->jk", matrix, matrix)


def _right_singular(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return singular values (descending) and right singular vectors (rows) of (M, K).

    A true SVD, not the Gram matrix: identifiability decisions and the gauge need the
    null space to ``eps * cond`` accuracy, not ``eps * cond**2``.
    """
    _, singular, right = np.linalg.svd(matrix, full_matrices=False)
    return singular, right


def _parameter_names() -> tuple[str, ...]:
    names = [f"a{i + 1}_{c}_mm" for i in range(6) for c in "xyz"]
    names += [f"b{i + 1}_{c}_mm" for i in range(6) for c in "xyz"]
    names += [f"l{i + 1}_mm" for i in range(6)]
    return tuple(names)


PARAMETER_NAMES: tuple[str, ...] = _parameter_names()


def _residuals_and_jacobian(robot: StewartPlatform, poses: np.ndarray, lengths_cmd: np.ndarray,
                            corrections: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """IK residuals (N, 6) and their Jacobian (N, 6, 42) w.r.t. the corrections."""
    platform_joints = robot.platform_joints_mm + corrections[:18].reshape(6, 3)
    base_joints = robot.base_joints_mm + corrections[18:36].reshape(6, 3)
    rot = rotation_matrices(poses[:, 3:6])  # -> (N, 3, 3)
    legs = (poses[:, None, :3] + np.einsum("nij,kj->nki", rot, platform_joints)
            - base_joints[None])  # -> (N, 6, 3)
    length = np.linalg.norm(legs, axis=-1)  # -> (N, 6)
    unit = legs / length[..., None]
    residual = length - (lengths_cmd + length_offset_of(robot) + corrections[36:])
    jac = np.zeros(poses.shape[:1] + (6, N_PARAMETERS))
    legs_idx = np.arange(6)
    d_da = np.einsum("nki,nij->nkj", unit, rot)  # u^T R -> (N, 6, 3)
    for c in range(3):
        jac[:, legs_idx, 3 * legs_idx + c] = d_da[..., c]
        jac[:, legs_idx, 18 + 3 * legs_idx + c] = -unit[..., c]
    jac[:, legs_idx, 36 + legs_idx] = -1.0
    return residual, jac


def _whitening(robot: StewartPlatform, poses: np.ndarray, covariance: np.ndarray | None,
               leg_sigma_mm: float) -> np.ndarray | None:
    """Inverse Cholesky factors (N, 6, 6) of each pose's leg-space residual covariance."""
    if covariance is None and leg_sigma_mm <= 0.0:
        return None
    leg_cov = np.broadcast_to(np.eye(6) * leg_sigma_mm**2, poses.shape[:1] + (6, 6)).copy()
    if covariance is not None:
        jac = robot.jacobian(poses)  # -> (N, 6, 6) d length / d pose
        leg_cov += np.einsum("nij,njk,nlk->nil", jac, covariance, jac)
    scale = np.trace(leg_cov, axis1=1, axis2=2)[:, None, None] / 6.0
    leg_cov += 1e-12 * scale * np.eye(6)
    try:
        chol = np.linalg.cholesky(leg_cov)
    except np.linalg.LinAlgError:
        raise CalibrationError("pose covariance: not positive definite for some pose") from None
    return np.linalg.inv(chol)


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of the identification.

    Attributes
    ----------
    max_iterations : int
        Evaluations of the residuals allowed to the Levenberg-Marquardt solver.
    tolerance : float
        Stop when the relative decrease of the cost falls below this.
    rcond : float
        Singular values of the column-scaled, whitened identification Jacobian
        below ``rcond * s_max`` count as zero (the rank threshold); keep
        ``rcond >= 1e-7``.
    leg_sigma_mm : float
        Extra actuator (leg-length) noise, standard uncertainty, added to the
        propagated pose covariance.
    typical_error_mm : float
        Typical size of the geometric errors (joint positions, leg zeros): the
        parameters estimated are those that, for errors of this size, lower the
        expected error over the workspace; the others are fixed at nominal
        (docs/calibration.md, "Identifiability").
    """

    max_iterations: int = 200
    tolerance: float = 1e-12
    rcond: float = 1e-6
    leg_sigma_mm: float = 0.0
    typical_error_mm: float = 2.0  # the RMS of the paper's Table 1 errors is 2.2 mm

    def __post_init__(self) -> None:
        if not 1e-7 <= self.rcond < 1.0:
            raise CalibrationError(f"rcond: expected 1e-7 <= rcond < 1, got {self.rcond}")
        if not (self.leg_sigma_mm >= 0.0 and math.isfinite(self.leg_sigma_mm)):
            raise CalibrationError(f"leg_sigma_mm: expected a finite value >= 0, got {self.leg_sigma_mm}")
        if not (self.typical_error_mm > 0.0 and math.isfinite(self.typical_error_mm)):
            raise CalibrationError(f"typical_error_mm: expected a finite value > 0, "
                                   f"got {self.typical_error_mm}")
        if self.max_iterations < 1 or not self.tolerance > 0.0:
            raise CalibrationError("max_iterations must be >= 1 and tolerance > 0")


_GAUGE = ("poses are measured in the base/platform kinematic frames (measured target frames "
          "composed with the robot's fixed target2kinematic transforms), so no rigid motion of "
          "the joints is free; the parameters these runs cannot identify, or determine only "
          "poorly, are fixed at their nominal values")


def _describe_null_vector(vector: np.ndarray, columns: np.ndarray,
                          names: tuple[str, ...] = PARAMETER_NAMES) -> str:
    vector = vector / np.max(np.abs(vector))
    if vector[np.argmax(np.abs(vector))] < 0:
        vector = -vector
    terms = [f"{v:+.2f}*{names[c]}" for v, c in zip(vector, columns, strict=True)
             if abs(v) >= 0.05]
    return " ".join(terms).lstrip("+")


def _leg_null_combinations(design_raw: np.ndarray, rcond: float) -> tuple[str, ...]:
    """Describe the null space of an IK design (N, 6, 42) per leg (the legs decouple)."""
    combos: list[str] = []
    for leg in range(6):
        cols = _leg_columns(leg)
        block = design_raw[:, leg, cols]  # -> (N, 7)
        bnorm = np.linalg.norm(block, axis=0)
        bnorm = np.where(bnorm > 0, bnorm, 1.0)
        s_leg, vt_leg = _right_singular(block / bnorm)
        for vec in vt_leg[s_leg <= rcond * s_leg[0]]:
            combos.append(f"leg {leg + 1}: " + _describe_null_vector(vec / bnorm, cols))
    return tuple(combos)


@dataclass(frozen=True)
class _Fit:
    """Outcome of :func:`fit_subset` (internal)."""

    parameters: np.ndarray
    covariance: np.ndarray
    standard_uncertainty: np.ndarray
    identifiability: Identifiability
    converged: bool
    evaluations: int
    reason: str
    rms_before: float
    rms_after: float
    chi2_reduced: float


@dataclass(frozen=True)
class CalibrationResult:
    """The identified geometry and what the data say about it.

    Attributes
    ----------
    nominal : StewartPlatform
        Robot the identification started from.
    robot : StewartPlatform
        Calibrated robot: identified joints and ``length_offset_mm``.
    parameters : numpy.ndarray, shape (K,)
        Corrections ``[da (18), db (18), dl (6)]`` in mm (names: ``parameter_names``);
        a position-only calibration appends the SMR offset (3, platform frame).
        Parameters fixed at nominal are exactly 0.
    standard_uncertainty : numpy.ndarray, shape (K,)
        Standard uncertainties in mm of the parameters identifiable on their own,
        when only the null space was fixed; NaN otherwise (the value is part of a
        combination, or conditional on identifiable directions held at nominal).
    covariance : numpy.ndarray, shape (K, K)
        Covariance of the estimated parameters given the fixed ones at nominal
        (zero rows/columns for the fixed).
    identifiability : Identifiability
    converged : bool
    iterations : int
        Residual evaluations used by the solver.
    reason : str
        Why the iteration stopped.
    rms_residual_before_mm, rms_residual_after_mm : float
        RMS leg residual at the nominal and calibrated parameters.
    chi2_reduced : float
        Whitened cost over the degrees of freedom (about 1 when the covariances
        are right; uncertainties are scaled by it when no covariance was given).
    weighted : bool
        Whether pose covariances (or leg noise) weighted the fit.
    n_poses : int
    parameter_names : tuple of str
    measurement : str
        ``"pose"`` (6-DoF poses, IK residuals) or ``"position"`` (one point's
        positions, e.g. a laser tracker's SMR).
    smr_offset_mm : numpy.ndarray or None, shape (3,)
        Position-only: the identified SMR offset in the platform frame.
    """

    nominal: StewartPlatform
    robot: StewartPlatform
    parameters: np.ndarray
    standard_uncertainty: np.ndarray
    covariance: np.ndarray
    identifiability: Identifiability
    converged: bool
    iterations: int
    reason: str
    rms_residual_before_mm: float
    rms_residual_after_mm: float
    chi2_reduced: float
    weighted: bool
    n_poses: int
    parameter_names: tuple[str, ...] = PARAMETER_NAMES
    measurement: str = "pose"
    smr_offset_mm: np.ndarray | None = None

    @classmethod
    def from_fit(cls, nominal: StewartPlatform, fit: _Fit, weighted: bool, n_poses: int,
                 names: tuple[str, ...] = PARAMETER_NAMES, measurement: str = "pose",
                 smr_offset_mm: np.ndarray | None = None) -> CalibrationResult:
        """Build the result of a :func:`fit_subset` run (the robot from the first 42 parameters)."""
        return cls(nominal=nominal, robot=with_parameters(nominal, fit.parameters[:N_PARAMETERS]),
                   parameters=fit.parameters, standard_uncertainty=fit.standard_uncertainty,
                   covariance=fit.covariance, identifiability=fit.identifiability,
                   converged=fit.converged, iterations=fit.evaluations, reason=fit.reason,
                   rms_residual_before_mm=fit.rms_before, rms_residual_after_mm=fit.rms_after,
                   chi2_reduced=fit.chi2_reduced, weighted=weighted, n_poses=n_poses,
                   parameter_names=names, measurement=measurement, smr_offset_mm=smr_offset_mm)

    @property
    def conditional_uncertainty(self) -> np.ndarray:
        """Standard uncertainties (K,) of the estimated parameters given the fixed ones at nominal, mm.

        NaN for the fixed parameters.  For an estimated parameter that is not
        identifiable on its own this is the uncertainty of the combination it
        stands for, not of the parameter.
        """
        sigma = np.sqrt(np.maximum(np.diag(self.covariance), 0.0))
        return np.where(self.identifiability.estimated, sigma, np.nan)

    @property
    def errors(self) -> GeometricErrors:
        """The identified joint and length corrections as :class:`GeometricErrors`."""
        return GeometricErrors.from_vector(self.parameters[:N_PARAMETERS], source="metro calibration")

    def warnings(self) -> tuple[str, ...]:
        """One line per caveat: not converged, parameters fixed, ill-conditioned."""
        ident = self.identifiability
        out = []
        if not self.converged:
            out.append(f"not converged: {self.reason} after {self.iterations} evaluations")
        if ident.statement():
            out.append(ident.statement())
        if np.isfinite(ident.subset_condition_number) and ident.subset_condition_number > CONDITION_GUIDANCE:
            out.append(f"ill-conditioned: condition number {ident.subset_condition_number:.3g} of the "
                       f"estimated parameters (guidance: below {CONDITION_GUIDANCE:g})")
        return tuple(out)

    @property
    def delta_a_mm(self) -> np.ndarray:
        """Spherical-joint corrections, shape (6, 3), platform frame, mm."""
        return self.parameters[:18].reshape(6, 3)

    @property
    def delta_b_mm(self) -> np.ndarray:
        """Universal-joint corrections, shape (6, 3), base frame, mm."""
        return self.parameters[18:36].reshape(6, 3)

    @property
    def delta_l_mm(self) -> np.ndarray:
        """Actuator length-offset corrections, shape (6,), mm."""
        return self.parameters[36:]

    def summary(self) -> dict:
        """JSON-serialisable summary (parameters, uncertainties, identifiability)."""
        ident = self.identifiability

        def num(value: float) -> float | None:
            return float(value) if np.isfinite(value) else None

        return {
            "software_version": software_version(),
            "n_poses": self.n_poses,
            "weighted": self.weighted,
            "converged": self.converged,
            "iterations": self.iterations,
            "reason": self.reason,
            "rms_residual_before_mm": self.rms_residual_before_mm,
            "rms_residual_after_mm": self.rms_residual_after_mm,
            "chi2_reduced": self.chi2_reduced,
            "measurement": self.measurement,
            "warnings": list(self.warnings()),
            "parameters": {
                name: {"value_mm": float(v), "standard_uncertainty_mm": num(u),
                       "identifiable": bool(ok), "estimated": bool(est),
                       "conditional_uncertainty_mm": num(cu)}
                for name, v, u, ok, est, cu in zip(self.parameter_names, self.parameters,
                                                   self.standard_uncertainty, ident.identifiable,
                                                   ident.estimated, self.conditional_uncertainty,
                                                   strict=True)},
            "length_offset_mm": length_offset_of(self.robot).tolist(),
            "smr_offset_mm": None if self.smr_offset_mm is None else self.smr_offset_mm.tolist(),
            "identifiability": {
                "rank": ident.rank,
                "condition_number": num(ident.condition_number),
                "condition_number_full": num(ident.condition_number_full),
                "noise_amplification": ident.noise_amplification,
                "singular_values": ident.singular_values.tolist(),
                "null_combinations": list(ident.null_combinations),
                "gauge": ident.gauge,
                "estimated_parameters": [n for n, e in zip(self.parameter_names, ident.estimated,
                                                           strict=True) if e],
                "fixed_parameters": list(ident.fixed_names),
                "fixed_statement": ident.statement(),
                "typical_error_mm": ident.typical_error_mm,
                "workspace_risk_mm2": (None if ident.workspace_risk_mm2 is None
                                       else ident.workspace_risk_mm2.tolist()),
                "subset_condition_number": num(ident.subset_condition_number),
            },
        }

    def write(self, robot_toml: str | Path, summary_json: str | Path | None = None) -> None:
        """Write the calibrated robot TOML (and the JSON summary) atomically.

        Parameters
        ----------
        robot_toml : str or Path
        summary_json : str or Path, optional
        """
        ident = self.identifiability
        header = (f"# calibrated by metro {software_version()} from {self.n_poses} {self.measurement}s; "
                  f"rank {ident.rank}/{len(self.parameter_names)}, {ident.n_estimated} parameters "
                  f"estimated\n")
        header += "".join(f"# warning: {line}\n" for line in self.warnings())
        if self.smr_offset_mm is not None:
            header += ("# SMR offset (platform frame): "
                       + " ".join(f"{v:.6g}" for v in self.smr_offset_mm) + " mm\n")
        text = header + self.robot.to_toml()
        if summary_json is not None:
            with atomic_path(summary_json) as tmp:
                tmp.write_text(json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")
        with atomic_path(robot_toml) as tmp:
            tmp.write_text(text, encoding="utf-8")


def _check_lengths(lengths: ArrayLike, count: int) -> np.ndarray:
    """Commanded leg lengths as a finite (count, 6) array, or a CalibrationError naming the row."""
    lengths = np.atleast_2d(np.asarray(lengths, dtype=float))
    if lengths.shape != (count, 6):
        raise CalibrationError(f"commanded lengths: expected shape ({count}, 6), got {lengths.shape}")
    if not np.all(np.isfinite(lengths)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(lengths), axis=1))[0])
        raise CalibrationError(f"commanded lengths: row {bad} holds a non-finite value")
    return lengths


def _check_inputs(poses: ArrayLike, lengths: ArrayLike, covariance: ArrayLike | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    poses = check_poses(poses, "measured poses")
    lengths = _check_lengths(lengths, poses.shape[0])
    cov = None
    if covariance is not None:
        cov = np.asarray(covariance, dtype=float)
        if cov.shape != (poses.shape[0], 6, 6):
            raise CalibrationError(f"pose covariance: expected shape ({poses.shape[0]}, 6, 6), "
                                   f"got {cov.shape}")
        if not np.all(np.isfinite(cov)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(cov), axis=(1, 2)))[0])
            raise CalibrationError(f"pose covariance: pose {bad} holds a non-finite value")
    if poses.shape[0] < 7:
        raise CalibrationError(f"calibration needs at least 7 poses, got {poses.shape[0]}")
    return poses, lengths, cov


_STOP_REASONS = {  # scipy.optimize.least_squares status -> words
    0: "evaluation limit reached",
    1: "gradient below tolerance",
    2: "relative cost decrease below tolerance",
    3: "relative step below tolerance",
    4: "relative cost decrease and step below tolerance",
}


def fit_subset(evaluate, design_w: np.ndarray, workspace_jac: np.ndarray, names: tuple[str, ...],
               config: CalibrationConfig, weighted: bool, null_combinations: tuple[str, ...],
               gauge: str) -> _Fit:
    """Levenberg-Marquardt over the parameters the design can estimate; the rest stay 0.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(parameters (K,)) -> (raw residual (M,), whitened residual (M,),
        whitened Jacobian (M, K))``.
    design_w : numpy.ndarray, shape (M, K)
        Whitened Jacobian at the commanded (noise-free) poses: the design.
    workspace_jac : numpy.ndarray, shape (L, K)
        Effect of the parameters over the robot's workspace (mm per mm).
    names : tuple of str, length K
    config : CalibrationConfig
    weighted : bool
        False: uncertainties are scaled by the residual scatter (chi2/dof).
    null_combinations : tuple of str
    gauge : str

    Returns
    -------
    _Fit
    """
    n_params = design_w.shape[1]
    cache: dict = {}

    def at(x: np.ndarray, estimated: np.ndarray) -> tuple:
        key = (x.tobytes(), estimated.tobytes())
        if cache.get("key") != key:
            full = np.zeros(n_params)
            full[estimated] = x
            cache["key"], cache["value"] = key, evaluate(full)
        return cache["value"]

    def solve(estimated: np.ndarray) -> tuple:
        count = int(estimated.sum())
        result = scipy.optimize.least_squares(
            lambda x: at(x, estimated)[1], np.zeros(count),
            jac=lambda x: at(x, estimated)[2][:, estimated], method="lm", x_scale="jac",
            ftol=max(config.tolerance, 1e-15), xtol=1e-12, gtol=1e-12,
            max_nfev=config.max_iterations)
        full = np.zeros(n_params)
        full[estimated] = result.x
        raw, res_w, jac_w = at(result.x, estimated)
        dof = max(res_w.size - count, 1)
        return full, raw, res_w, jac_w, result, float(res_w @ res_w) / dof

    def describe(scale: float) -> Identifiability:
        return _assess(design_w, names, config.rcond, workspace_jac, config.typical_error_mm,
                       null_combinations, gauge, scale)

    ident = describe(1.0)
    if ident.rank == 0:
        raise CalibrationError("nothing can be identified: the identification Jacobian of these "
                               "runs is zero (no parameter changes a residual)")
    if not weighted:  # the uncertainties need the residual scatter: a first fit at full rank
        first = _assess(design_w, names, config.rcond, workspace_jac, 1e6, null_combinations, gauge, 1.0)
        chi2_first = solve(first.estimated)[5]
        ident = describe(math.sqrt(chi2_first))
    if ident.n_estimated == 0:
        raise CalibrationError(
            f"nothing can be identified usefully: with the noise of these runs, estimating any parameter "
            f"would make the expected error over the workspace larger than the nominal geometry does, "
            f"for geometric errors of about {config.typical_error_mm:g} mm (rank {ident.rank} of "
            f"{n_params}); add poses that move the platform more (docs/calibration.md)")
    raw0 = evaluate(np.zeros(n_params))[0]
    params, raw, res_w, jac_w, result, chi2 = solve(ident.estimated)
    sub = jac_w[:, ident.estimated]
    _, s_sub, vt_sub = np.linalg.svd(sub, full_matrices=False)
    keep = s_sub > 1e-12 * s_sub[0]
    cov_sub = np.einsum("ki,k,kj->ij", vt_sub[keep], 1.0 / s_sub[keep] ** 2, vt_sub[keep])
    if not weighted:
        cov_sub = cov_sub * chi2
    covariance = np.zeros((n_params, n_params))
    covariance[np.ix_(ident.estimated, ident.estimated)] = cov_sub
    # a parameter's own uncertainty is known only when it is identifiable on its own and nothing but
    # the null space was fixed: a fixed direction the runs do see biases every estimate it touches
    known = ident.identifiable & ident.estimated & (ident.n_estimated == ident.rank)
    sigma = np.where(known, np.sqrt(np.maximum(np.diag(covariance), 0.0)), np.nan)
    return _Fit(parameters=params, covariance=covariance, standard_uncertainty=sigma,
                identifiability=ident, converged=bool(result.status > 0), evaluations=int(result.nfev),
                reason=_STOP_REASONS.get(int(result.status), str(result.message)),
                rms_before=float(np.sqrt(np.mean(raw0**2))), rms_after=float(np.sqrt(np.mean(raw**2))),
                chi2_reduced=chi2)


def calibrate(robot: StewartPlatform, measured_poses: ArrayLike, commanded_lengths_mm: ArrayLike,
              pose_covariance: ArrayLike | None = None,
              config: CalibrationConfig | None = None) -> CalibrationResult:
    """Identify the 42 geometric parameters (Levenberg-Marquardt, analytic Jacobian).

    The design (the Jacobian at the commanded poses, i.e. the nominal FK of the
    commanded lengths) decides which parameters are estimated: those the runs
    determine to within ``config.max_uncertainty_mm``, chosen by QR with column
    pivoting; the others are fixed at nominal (docs/calibration.md).

    Parameters
    ----------
    robot : StewartPlatform
        Nominal robot (start point; its ``length_offset_mm`` is the nominal offset).
    measured_poses : array_like, shape (N, 6)
        Measured platform2base poses, kinematic frames (mm, deg).
    commanded_lengths_mm : array_like, shape (N, 6)
        Leg lengths the controller commanded (see :func:`command_lengths`).
    pose_covariance : array_like, shape (N, 6, 6), optional
        Pose covariances (mm, deg); without them every leg residual weighs the
        same and uncertainties come from the residual scatter.
    config : CalibrationConfig, optional

    Returns
    -------
    CalibrationResult

    Raises
    ------
    CalibrationError
        Bad input, or nothing can be identified (the message says why).
    """
    config = config or CalibrationConfig()
    poses, lengths, cov = _check_inputs(measured_poses, commanded_lengths_mm, pose_covariance)
    white = _whitening(robot, poses, cov, config.leg_sigma_mm)

    def whiten(res: np.ndarray, jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if white is not None:
            res = np.einsum("nij,nj->ni", white, res)
            jac = np.einsum("nij,njk->nik", white, jac)
        return res.reshape(-1), jac.reshape(-1, N_PARAMETERS)

    def evaluate(params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        res, jac = _residuals_and_jacobian(robot, poses, lengths, params)
        return (res.reshape(-1), *whiten(res, jac))

    design = solve_forward(robot, lengths + length_offset_of(robot), poses)
    design_raw = _residuals_and_jacobian(robot, design, lengths, np.zeros(N_PARAMETERS))[1]
    from ._design import workspace_poses

    workspace = workspace_poses(robot)
    workspace_jac = _residuals_and_jacobian(robot, workspace, command_lengths(robot, workspace),
                                            np.zeros(N_PARAMETERS))[1].reshape(-1, N_PARAMETERS)
    fit = fit_subset(evaluate, whiten(np.zeros(design_raw.shape[:2]), design_raw)[1], workspace_jac,
                     PARAMETER_NAMES, config, white is not None,
                     _leg_null_combinations(design_raw, config.rcond), _GAUGE)
    return CalibrationResult.from_fit(robot, fit, white is not None, int(poses.shape[0]))


# ---------------------------------------------------------------- validation


@dataclass(frozen=True)
class PoseErrorStats:
    """Per-DOF pose error statistics (mm for x, y, z; deg for the angles).

    Attributes
    ----------
    mae, rmse, max_ae : numpy.ndarray, shape (6,)
    position_mae_mm : float
        Mean Euclidean position error.
    """

    mae: np.ndarray
    rmse: np.ndarray
    max_ae: np.ndarray
    position_mae_mm: float

    @classmethod
    def from_errors(cls, errors: ArrayLike) -> PoseErrorStats:
        """Statistics of an (N, 6) error array."""
        err = np.asarray(errors, dtype=float)
        return cls(mae=np.mean(np.abs(err), axis=0), rmse=np.sqrt(np.mean(err**2, axis=0)),
                   max_ae=np.max(np.abs(err), axis=0),
                   position_mae_mm=float(np.mean(np.linalg.norm(err[:, :3], axis=1))))

    def as_dict(self) -> dict:
        """JSON-serialisable form keyed by pose column."""
        return {"mae": dict(zip(POSE_COLUMNS, self.mae.tolist(), strict=True)),
                "rmse": dict(zip(POSE_COLUMNS, self.rmse.tolist(), strict=True)),
                "max_ae": dict(zip(POSE_COLUMNS, self.max_ae.tolist(), strict=True)),
                "position_mae_mm": self.position_mae_mm}


@dataclass(frozen=True)
class CalibrationValidation:
    """Pose error on held-out data before and after calibration.

    Attributes
    ----------
    before : PoseErrorStats or PointErrorStats
        ``measured - commanded`` (position-only: measured positions against the
        nominal model).
    after : PoseErrorStats or PointErrorStats
        ``measured - predicted by the calibrated model``.
    n_poses : int
    """

    before: PoseErrorStats
    after: PoseErrorStats
    n_poses: int

    def as_dict(self) -> dict:
        """JSON-serialisable form."""
        return {"n_poses": self.n_poses, "before": self.before.as_dict(),
                "after": self.after.as_dict()}


def validate_calibration(nominal: StewartPlatform, calibrated: StewartPlatform,
                         commanded: ArrayLike, measured: ArrayLike) -> CalibrationValidation:
    """Compare measured poses with the commands and with the calibrated model's prediction.

    Parameters
    ----------
    nominal, calibrated : StewartPlatform
    commanded, measured : array_like, shape (N, 6)

    Returns
    -------
    CalibrationValidation
    """
    commanded = check_poses(commanded, "commanded poses")
    measured = check_poses(measured, "measured poses")
    if measured.shape != commanded.shape:
        raise CalibrationError(f"validation: {measured.shape[0]} measured poses for "
                               f"{commanded.shape[0]} commanded")
    predicted = predict_reached_poses(nominal, calibrated, commanded)
    return CalibrationValidation(before=PoseErrorStats.from_errors(measured - commanded),
                                 after=PoseErrorStats.from_errors(measured - predicted),
                                 n_poses=int(commanded.shape[0]))
