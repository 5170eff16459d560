"""Batched forward kinematics: Newton-chord with a Levenberg-Marquardt fallback.

Design (speed matters: see benchmarks/bench_fk.py)

* Structure of arrays: every per-pose quantity is stored as ``(k, n)`` rows, so each
  numpy call works on ``n`` contiguous poses and the leg vectors come from one
  matrix product ``(18, 13) @ (13, n)``.
* The orientation is carried as a unit quaternion and updated by the base-frame
  rotation vector of the Newton step: no trigonometry inside the loop.
* The step is solved in the base-origin twist ``(v0, omega)``, in which leg row ``i``
  of the Jacobian is ``[u_i, b_i x u_i]``: a constant linear map of the unit leg
  vector.  Right-preconditioning by the inverse Jacobian ``J0^-1`` of the start (or
  home) pose makes the matrix to factorise close to identity in the workspace, so an
  unrolled, vectorised LU without pivoting is accurate; any pose whose pivots come out
  small is handed to the robust solver instead of trusting the factorisation.
* From one shared initial pose the first step needs no factorisation at all: it
  inverts the second-order expansion of the leg lengths about that pose (constant
  coefficients, a few fixed-point sweeps).  Once the residual is small, the last
  factorisation is reused (chord steps).
* Converged poses leave the active set.  Poses that diverge, stall or hit a poor pivot
  are re-solved from their initial guesses by a damped, step-limited
  Levenberg-Marquardt iteration (batched ``numpy.linalg.solve``).

A pose is marked converged only when its largest leg-length residual, evaluated for
the returned pose (to rounding), is at most ``tol_mm``.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from metro.core import euler_deg_from_matrices

from ._exceptions import KinematicsError
from ._poses import check_poses

_CHUNK = 8192  # poses per block (measured best on 2 cores; 4096 and 16384 are slower)
# Matrix products are issued in sub-blocks small enough for OpenBLAS to run them on one
# thread: its threaded small GEMM is many times slower when the other cores are busy.
_GEMM_BLOCK = 1024
_CHORD_BELOW_MM = 1e-3  # reuse the factorisation once every residual is below this
_MIN_PIVOT = 1e-6  # pivots of the preconditioned (near-identity) matrix below this: fall back
_PAIRS = np.triu_indices(6)  # the 21 products x_a x_b, a <= b, of the second-order expansion
_PREDICTOR_SWEEPS = 2
# R[c, j] = sum_k _ROTATION_FROM_PRODUCTS[c, j, k] * products[k] for a unit quaternion,
# products = ww, xx, yy, zz, xy, xz, yz, wx, wy, wz.
_ROTATION_FROM_PRODUCTS = np.array([
    [[1, 1, -1, -1, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 2, 0, 0, 0, 0, -2], [0, 0, 0, 0, 0, 2, 0, 0, 2, 0]],
    [[0, 0, 0, 0, 2, 0, 0, 0, 0, 2], [1, -1, 1, -1, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 2, -2, 0, 0]],
    [[0, 0, 0, 0, 0, 2, 0, 0, -2, 0], [0, 0, 0, 0, 0, 0, 2, 2, 0, 0], [1, -1, -1, 1, 0, 0, 0, 0, 0, 0]],
], dtype=float)


@dataclass(frozen=True, eq=False)
class ForwardResult:
    """Outcome of a forward-kinematics solve, per pose.

    Attributes
    ----------
    poses : numpy.ndarray, shape (N, 6)
        Solved poses: x, y, z [mm], alpha, beta, gamma [deg].  For poses that did not
        converge: the best iterate found.
    converged : numpy.ndarray, shape (N,), bool
        True only where ``residual_mm <= tol_mm``.
    iterations : numpy.ndarray, shape (N,), int
        Solver iterations used (fast path plus fallback).
    residual_mm : numpy.ndarray, shape (N,)
        Largest absolute leg-length residual ``max_i |l_i(pose) - l_i|`` in mm.
    """

    poses: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    residual_mm: np.ndarray

    @property
    def all_converged(self) -> bool:
        """Whether every pose converged."""
        return bool(np.all(self.converged))

    def failures(self) -> np.ndarray:
        """Return the indices of the poses that did not converge, shape (K,)."""
        return np.flatnonzero(~self.converged)


# Quaternions, structure of arrays.
def _quat_from_poses(poses: np.ndarray) -> np.ndarray:
    """Return unit quaternions (4, n) ``w, x, y, z`` of ``Rz(g) Ry(b) Rx(a)``."""
    half = np.deg2rad(poses[:, 3:6]).T * 0.5  # -> (3, n)
    ca, cb, cg = np.cos(half)
    sa, sb, sg = np.sin(half)
    return np.stack([
        cg * cb * ca + sg * sb * sa,
        cg * cb * sa - sg * sb * ca,
        cg * sb * ca + sg * cb * sa,
        sg * cb * ca - cg * sb * sa,
    ])


def _rotate_quat(quat: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Apply the base-frame rotation vector ``omega`` (3, n) [rad] to quaternions (4, n).

    Uses the renormalised first-order quaternion ``(1, omega/2)``: an exact rotation
    whose first derivative matches ``exp(omega)``, which is all Newton needs.
    """
    vx, vy, vz = 0.5 * omega
    w, x, y, z = quat
    new = np.empty_like(quat)
    new[0] = w - vx * x - vy * y - vz * z
    new[1] = x + vx * w + vy * z - vz * y
    new[2] = y + vy * w + vz * x - vx * z
    new[3] = z + vz * w + vx * y - vy * x
    new *= 1.0 / np.sqrt(np.einsum("kn,kn->n", new, new))
    return new


def _move_origin(pos: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Platform origin after a base-origin twist step: ``p + v0 + omega x p``, (3, n)."""
    px, py, pz = pos
    wx, wy, wz = twist[3], twist[4], twist[5]
    out = pos + twist[:3]
    out[0] += wy * pz - wz * py
    out[1] += wz * px - wx * pz
    out[2] += wx * py - wy * px
    return out


def _poses_from_state(quat: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Poses (n, 6) from quaternions (4, n) and positions (3, n).

    Only the five rotation entries that :func:`core.euler_deg_from_matrices` reads are
    formed; the others stay unset.
    """
    w, x, y, z = quat
    rot = np.empty((3, 3, quat.shape[1]))  # component-major: each entry a contiguous row
    rot[2, 1] = 2.0 * (y * z + w * x)
    rot[2, 2] = w * w - x * x - y * y + z * z
    rot[2, 0] = 2.0 * (x * z - w * y)
    rot[1, 0] = 2.0 * (x * y + w * z)
    rot[0, 0] = w * w + x * x - y * y - z * z
    out = np.empty((quat.shape[1], 6))
    out[:, :3] = pos.T
    out[:, 3:] = euler_deg_from_matrices(rot.transpose(2, 0, 1))
    return out


# --------------------------------------------------------------- the problem
class _Problem:
    """Constant matrices of one robot geometry (built once per ``forward`` call)."""

    def __init__(self, base_mm: np.ndarray, platform_mm: np.ndarray) -> None:
        self.base = base_mm
        self.platform = platform_mm
        # R is linear in the 10 quaternion products (unit quaternion), so with
        # X = [ww, xx, yy, zz, xy, xz, yz, wx, wy, wz, p, 1] the leg vectors
        # legs[c * 6 + i] = sum_j R[c, j] a_i[j] + p_c - b_i[c] are one product M X.
        leg_matrix = np.zeros((18, 14))
        for c in range(3):
            rows = slice(6 * c, 6 * c + 6)
            leg_matrix[rows, :10] = platform_mm @ _ROTATION_FROM_PRODUCTS[c]
            leg_matrix[rows, 10 + c] = 1.0
            leg_matrix[rows, 13] = -base_mm[:, c]
        self.leg_matrix = leg_matrix
        self.length_scale = max(float(np.mean(np.linalg.norm(platform_mm, axis=1))), 1.0)

    def legs(self, quat: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Leg vectors (3, 6, n) for the state."""
        n = quat.shape[1]
        state = np.empty((14, n))
        w, x, y, z = quat
        for row, (first, second) in enumerate(((w, w), (x, x), (y, y), (z, z), (x, y), (x, z),
                                                (y, z), (w, x), (w, y), (w, z))):
            np.multiply(first, second, out=state[row])
        state[10:13] = pos
        state[13] = 1.0
        return _matmul_blocked(self.leg_matrix, state).reshape(3, 6, n)

    def twist_jacobian(self, unit: np.ndarray) -> np.ndarray:
        """Base-origin twist Jacobian rows ``[u_i, b_i x u_i]`` as (6 legs, 6, n)."""
        b = self.base
        jac = np.empty((6, 6, unit.shape[2]))
        ux, uy, uz = unit
        jac[:, 0], jac[:, 1], jac[:, 2] = ux, uy, uz
        jac[:, 3] = b[:, 1:2] * uz - b[:, 2:3] * uy
        jac[:, 4] = b[:, 2:3] * ux - b[:, 0:1] * uz
        jac[:, 5] = b[:, 0:1] * uy - b[:, 1:2] * ux
        return jac

    def preconditioner(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant matrices of the expansion about one pose.

        Returns ``J0^-1`` (6, 6); the row blocks ``G_i^T`` (6, 6, 3) with
        ``G_i = C_i J0^-1``; and the second-order coefficients (6, 21) of the leg
        lengths along the retraction, ``l(x) = l0 + J0 x + 1/2 q(x)`` with
        ``q_i(x) = coefficients[i] @ [x_a x_b for a <= b]``.
        """
        quat = _quat_from_poses(pose[None])
        legs = self.legs(quat, pose[None, :3].T)[:, :, 0].T  # -> (6, 3)
        lengths = np.linalg.norm(legs, axis=1)
        unit = legs / lengths[:, None]
        jac0 = np.hstack([unit, np.cross(self.base, unit)])
        try:
            jac0_inv = np.linalg.inv(jac0)
        except np.linalg.LinAlgError:
            raise KinematicsError(
                f"forward: the initial pose {np.round(pose, 6).tolist()} is singular") from None
        if not np.all(np.isfinite(jac0_inv)) or np.linalg.cond(jac0) > 1e12:
            raise KinematicsError(
                f"forward: the initial pose {np.round(pose, 6).tolist()} is singular")
        # Row i of J is u_i^T C_i with C_i = [I, [b_i]_x^T]; so row i of J J0^-1 is u_i^T G_i.
        blocks = np.empty((6, 3, 6))
        quadratic = np.empty((6, 6, 6))
        joints = legs + self.base  # platform joint centres in the base frame, P_i
        lever = joints - pose[:3]  # R a_i
        for i, b in enumerate(self.base):
            blocks[i] = np.hstack([np.eye(3), _skew(b).T]) @ jac0_inv
            # first-order displacement of P_i: d = v0 + omega x P_i = D x
            disp = np.hstack([np.eye(3), -_skew(joints[i])])
            transverse = disp.T @ (np.eye(3) - np.outer(unit[i], unit[i])) @ disp / lengths[i]
            # second-order part of the rotation: 1/2 omega x (omega x R a_i), along u_i
            outer = np.outer(unit[i], lever[i])
            quadratic[i] = transverse
            quadratic[i, 3:, 3:] += 0.5 * (outer + outer.T) - np.dot(unit[i], lever[i]) * np.eye(3)
        first, second = _PAIRS
        coefficients = quadratic[:, first, second] * np.where(first == second, 1.0, 2.0)
        return jac0_inv, np.ascontiguousarray(blocks.transpose(0, 2, 1)), coefficients


def _skew(v: np.ndarray) -> np.ndarray:
    """Return the cross-product matrix ``[v]_x`` (3, 3)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _matmul_blocked(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """``left @ right`` for a small (k, j) ``left`` and a wide (j, n) ``right``.

    Issued as a batch of products of at most ``_GEMM_BLOCK`` columns, which OpenBLAS
    runs single-threaded (its threaded path is slow for such shapes on busy cores).
    """
    n = right.shape[1]
    out = np.empty((left.shape[0], n))
    whole = n - n % _GEMM_BLOCK
    if whole:
        blocks = whole // _GEMM_BLOCK
        np.matmul(left, right[:, :whole].reshape(right.shape[0], blocks, _GEMM_BLOCK).transpose(1, 0, 2),
                  out=out[:, :whole].reshape(left.shape[0], blocks, _GEMM_BLOCK).transpose(1, 0, 2))
    if whole < n:
        np.matmul(left, right[:, whole:], out=out[:, whole:])
    return out


# ------------------------------------------------------- unrolled LU (SoA)
def _lu_inplace(mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LU without pivoting of (6, 6, n) matrices, in place.

    Returns the reciprocal pivots (6, n) and the smallest absolute pivot per matrix.
    """
    inv = np.empty((6, mat.shape[2]))
    scratch = np.empty((5, mat.shape[2]))
    for k in range(6):
        np.divide(1.0, mat[k, k], out=inv[k])
        row = mat[k, k + 1:]
        for i in range(k + 1, 6):
            factor = mat[i, k]
            factor *= inv[k]
            part = scratch[:5 - k]
            np.multiply(factor, row, out=part)
            mat[i, k + 1:] -= part
    smallest = 1.0 / np.abs(inv).max(axis=0)
    return inv, smallest


def _lu_solve(mat: np.ndarray, inv: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve with the factors from :func:`_lu_inplace`; rhs (6, n) is overwritten."""
    for k in range(5):
        rhs[k + 1:] -= mat[k + 1:, k] * rhs[k]
    rhs[5] *= inv[5]
    for k in range(4, -1, -1):
        rhs[k] -= np.einsum("jn,jn->n", mat[k, k + 1:], rhs[k + 1:])
        rhs[k] *= inv[k]
    return rhs


# ------------------------------------------------------------- fast path
def _newton_chord(problem: _Problem, target: np.ndarray, quat: np.ndarray, pos: np.ndarray,
                  jac0_inv: np.ndarray, blocks_t: np.ndarray, quadratic: np.ndarray,
                  shared_start: bool, tol_mm: float, max_iterations: int
                  ) -> tuple[np.ndarray, ...]:
    """Preconditioned Newton-chord iteration on one block.

    Parameters
    ----------
    target : (6, n) leg lengths; quat : (4, n); pos : (3, n).

    Returns
    -------
    quat (4, n), pos (3, n), residual (n,), iterations (n,), status (n,) int8 with
    1 = converged, 0 = out of iterations, -1 = diverged or poorly pivoted.
    """
    n = target.shape[1]
    out_quat, out_pos = quat.copy(), pos.copy()
    residual = np.full(n, np.inf)
    iterations = np.zeros(n, dtype=np.int64)
    status = np.zeros(n, dtype=np.int8)
    active = np.arange(n)
    previous = np.full(n, np.inf)
    factors: tuple[np.ndarray, np.ndarray] | None = None

    def retire(rows: np.ndarray, worst: np.ndarray, code: np.ndarray | int, it: int) -> None:
        idx = active[rows]
        out_quat[:, idx], out_pos[:, idx] = quat[:, rows], pos[:, rows]
        residual[idx], iterations[idx], status[idx] = worst[rows], it, code

    for it in range(max_iterations + 1):
        legs = problem.legs(quat, pos)  # -> (3, 6, m)
        lengths = np.sqrt(np.einsum("cin,cin->in", legs, legs))  # -> (6, m)
        error = lengths - target
        worst = np.abs(error).max(axis=0)
        done = worst <= tol_mm
        bad = ~np.isfinite(worst) | ((worst > 2.0 * previous) & (worst > 1e-3))
        finished = done | bad
        if it == max_iterations:
            finished[:] = True
        if finished.any():
            rows = np.flatnonzero(finished)
            retire(rows, worst, np.where(done[rows], 1, np.where(bad[rows], -1, 0)), it)
            if rows.size == finished.size:
                break
            # integer take: cost grows with the poses kept, not with the block
            kept = np.flatnonzero(~finished)
            active, quat, pos, target = active[kept], quat[:, kept], pos[:, kept], target[:, kept]
            error, worst = error[:, kept], worst[kept]
        else:
            kept = None
        previous = worst
        rhs = -error
        if it == 0 and shared_start:
            # All poses start at the same pose: invert its second-order expansion
            # l0 + J0 x + q(x)/2 = l by fixed-point sweeps; no factorisation needed.
            twist = _matmul_blocked(jac0_inv, rhs)
            first, second = _PAIRS
            for _ in range(_PREDICTOR_SWEEPS):
                products = twist[first] * twist[second]  # -> (21, m)
                twist = _matmul_blocked(jac0_inv, rhs - 0.5 * _matmul_blocked(quadratic, products))
        else:
            if factors is None or worst.max() > _CHORD_BELOW_MM:
                if kept is not None:
                    legs, lengths = legs[:, :, kept], lengths[:, kept]
                unit = legs * (1.0 / lengths)  # -> (3, 6, m)
                mat = np.matmul(blocks_t, unit.transpose(1, 0, 2))  # -> (6, 6, m)
                inv, smallest = _lu_inplace(mat)
                poor = ~(smallest >= _MIN_PIVOT)
                if poor.any():
                    retire(np.flatnonzero(poor), worst, -1, it)
                    good = np.flatnonzero(~poor)
                    if not good.size:
                        break
                    active, quat, pos, target = active[good], quat[:, good], pos[:, good], target[:, good]
                    mat, inv, rhs, previous = mat[:, :, good], inv[:, good], rhs[:, good], previous[good]
                factors = (mat, inv)
            elif kept is not None:
                factors = (factors[0][:, :, kept], factors[1][:, kept])
            twist = _matmul_blocked(jac0_inv, _lu_solve(factors[0], factors[1], rhs))
        pos = _move_origin(pos, twist)
        quat = _rotate_quat(quat, twist[3:])
    return out_quat, out_pos, residual, iterations, status


# ------------------------------------------------------------ robust path
def _evaluate(problem: _Problem, quat: np.ndarray, pos: np.ndarray, target: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leg vectors (3, 6, n), lengths (6, n) and residuals (6, n) for a state."""
    legs = problem.legs(quat, pos)
    lengths = np.sqrt(np.einsum("cin,cin->in", legs, legs))
    return legs, lengths, lengths - target


def _levenberg_marquardt(problem: _Problem, target: np.ndarray, quat: np.ndarray,
                         pos: np.ndarray, tol_mm: float, max_iterations: int
                         ) -> tuple[np.ndarray, ...]:
    """Damped, step-limited Levenberg-Marquardt on the leg residuals (batched).

    Works in the platform-origin twist with rotations scaled by the platform radius,
    so translation and rotation steps are comparable.  A trial step is accepted only
    where it lowers the sum of squared residuals.

    Returns quat (4, n), pos (3, n), residual (n,), iterations (n,), converged (n,).
    """
    n = target.shape[1]
    scale = problem.length_scale
    max_step = 0.5 * scale
    damping = np.full(n, 1e-3)
    iterations = np.zeros(n, dtype=np.int64)

    legs, lengths, error = _evaluate(problem, quat, pos, target)
    cost = np.einsum("in,in->n", error, error)
    active = np.isfinite(cost) & (np.abs(error).max(axis=0) > tol_mm)
    for _ in range(max_iterations):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        unit = legs[:, :, idx] / lengths[:, idx]  # -> (3, 6, m)
        lever = legs[:, :, idx] - (pos[:, idx][:, None] - problem.base.T[:, :, None])  # R a_i
        moment = np.cross(lever, unit, axis=0) / scale
        jac = np.concatenate([unit, moment]).transpose(2, 1, 0)  # -> (m, 6 legs, 6)
        grad = np.einsum("mij,im->mj", jac, error[:, idx])
        normal = np.einsum("mij,mik->mjk", jac, jac)
        diag = np.einsum("mjj->mj", normal)
        damped = normal + (damping[idx, None] * (diag + 1e-9))[:, :, None] * np.eye(6)
        step = -np.linalg.solve(damped, grad[:, :, None])[:, :, 0]  # -> (m, 6)
        length = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, max_step / np.maximum(length, 1e-300))[:, None]
        trial_quat = _rotate_quat(quat[:, idx], step[:, 3:].T / scale)
        trial_pos = pos[:, idx] + step[:, :3].T
        t_legs, t_lengths, t_error = _evaluate(problem, trial_quat, trial_pos, target[:, idx])
        t_cost = np.einsum("in,in->n", t_error, t_error)
        better = t_cost < cost[idx]
        take = idx[better]
        quat[:, take], pos[:, take] = trial_quat[:, better], trial_pos[:, better]
        legs[:, :, take], lengths[:, take], error[:, take] = (
            t_legs[:, :, better], t_lengths[:, better], t_error[:, better])
        cost[take] = t_cost[better]
        damping[idx] = np.where(better, np.maximum(damping[idx] / 3.0, 1e-12),
                                np.minimum(damping[idx] * 4.0, 1e12))
        iterations[idx] += 1
        worst = np.abs(error[:, idx]).max(axis=0)
        active[idx] = (worst > tol_mm) & (damping[idx] < 1e12)
    residual = np.abs(error).max(axis=0)
    residual[~np.isfinite(residual)] = np.inf
    return quat, pos, residual, iterations, residual <= tol_mm


# ----------------------------------------------------------------- public
def forward_kinematics(base_joints_mm: np.ndarray, platform_joints_mm: np.ndarray,
                       lengths_mm: ArrayLike, initial: ArrayLike, tol_mm: float = 1e-10,
                       max_iterations: int = 200, workers: int | None = None) -> ForwardResult:
    """Solve ``|p + R a_i - b_i| = l_i`` for the pose, batched over samples.

    Parameters
    ----------
    base_joints_mm, platform_joints_mm : numpy.ndarray, shape (6, 3)
        Joint centres ``b_i`` (base frame) and ``a_i`` (platform frame).
    lengths_mm : array_like, shape (N, 6) or (6,)
        Geometric leg lengths.
    initial : array_like, shape (6,) or (N, 6)
        One initial pose for all samples or one per sample.
    tol_mm : float
        Convergence tolerance on the largest leg-length residual.
    max_iterations : int
        Iteration limit of the robust fallback (the fast path uses at most 12).
    workers : int, optional
        Threads solving blocks of 8192 poses concurrently (results do not depend on
        it).  Default 1: the threads pay off only on otherwise idle cores; on the
        shared 2-core machine two threads measured slower than one.

    Returns
    -------
    ForwardResult
    """
    lengths = np.asarray(lengths_mm, dtype=float)
    if lengths.ndim == 1:
        lengths = lengths[None]
    if lengths.ndim != 2 or lengths.shape[1] != 6:
        raise KinematicsError(f"forward: lengths must have shape (N, 6), got {np.shape(lengths_mm)}")
    if not np.all(np.isfinite(lengths)):
        row = int(np.flatnonzero(~np.all(np.isfinite(lengths), axis=1))[0])
        raise KinematicsError(f"forward: lengths row {row} holds a non-finite value")
    if not (tol_mm > 0 and np.isfinite(tol_mm)):
        raise KinematicsError(f"forward: tol_mm must be a positive number, got {tol_mm}")
    if max_iterations < 1:
        raise KinematicsError(f"forward: max_iterations must be >= 1, got {max_iterations}")
    n = lengths.shape[0]
    start = check_poses(initial, "forward: initial")
    shared = start.shape[0] == 1
    if not shared and start.shape[0] != n:
        raise KinematicsError(
            f"forward: initial must hold 1 or {n} poses, got {start.shape[0]}")
    problem = _Problem(np.asarray(base_joints_mm, float), np.asarray(platform_joints_mm, float))
    reference = start[0] if shared else np.median(start, axis=0)
    jac0_inv, blocks_t, quadratic = problem.preconditioner(reference)

    quat_all = np.empty((4, n))
    pos_all = np.empty((3, n))
    residual = np.empty(n)
    iterations = np.empty(n, dtype=np.int64)
    status = np.empty(n, dtype=np.int8)
    start_quat = _quat_from_poses(start)
    start_pos = np.ascontiguousarray(start[:, :3].T)
    target_all = np.ascontiguousarray(lengths.T)
    fast_iterations = min(12, max_iterations)

    def solve_block(lo: int) -> None:
        sl = slice(lo, min(lo + _CHUNK, n))
        m = sl.stop - sl.start
        if shared:
            quat0 = np.repeat(start_quat, m, axis=1)
            pos0 = np.repeat(start_pos, m, axis=1)
        else:
            quat0, pos0 = start_quat[:, sl].copy(), start_pos[:, sl].copy()
        result = _newton_chord(problem, target_all[:, sl], quat0, pos0, jac0_inv, blocks_t,
                               quadratic, shared, tol_mm, fast_iterations)
        quat_all[:, sl], pos_all[:, sl], residual[sl], iterations[sl], status[sl] = result

    starts = range(0, n, _CHUNK)
    threads = min(workers if workers is not None else 1, len(starts))
    if threads > 1:
        # numpy releases the GIL inside its loops; blocks write disjoint slices.
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(solve_block, starts))
    else:
        for lo in starts:
            solve_block(lo)

    retry = np.flatnonzero(status != 1)
    if retry.size:
        quat0 = start_quat[:, [0] * retry.size] if shared else start_quat[:, retry]
        pos0 = start_pos[:, [0] * retry.size] if shared else start_pos[:, retry]
        lm_quat, lm_pos, lm_res, lm_it, _ = _levenberg_marquardt(
            problem, target_all[:, retry], quat0.copy(), pos0.copy(), tol_mm, max_iterations)
        better = ~(residual[retry] <= lm_res)
        pick = retry[better]
        quat_all[:, pick], pos_all[:, pick] = lm_quat[:, better], lm_pos[:, better]
        residual[pick] = lm_res[better]
        iterations[retry] += lm_it
    poses = _poses_from_state(quat_all, pos_all)
    _remeasure_residual(problem, poses, target_all, residual, tol_mm)
    return ForwardResult(poses=poses, converged=residual <= tol_mm, iterations=iterations,
                         residual_mm=residual)


def _remeasure_residual(problem: _Problem, poses: np.ndarray, target_all: np.ndarray, residual: np.ndarray,
                        tol_mm: float) -> None:
    """Measure ``residual`` (N,) again on the returned poses where rounding could decide the tolerance test.

    The residual was measured on the quaternion state; the Euler angles returned reproduce it
    to rounding (~1e-13 mm). Updated in place; a non-finite residual becomes inf.
    """
    n = poses.shape[0]
    recheck = np.flatnonzero(~(residual <= 0.5 * tol_mm)) if tol_mm >= 1e-11 else np.arange(n)
    if recheck.size:
        subset = poses[recheck]
        _, _, final_error = _evaluate(problem, _quat_from_poses(subset),
                                      np.ascontiguousarray(subset[:, :3].T), target_all[:, recheck])
        final = np.abs(final_error).max(axis=0)
        residual[recheck] = np.where(np.isfinite(final), final, np.inf)
