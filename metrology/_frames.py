"""Target frames from fitted circles, ``platform2base``, and their first-order sensitivities.

Convention (METHODS.md section 1): origin = circle centre; z = plane normal with
the listed targets counter-clockwise seen from +z; x = direction from the centre
to the first listed target, projected into the plane; y = z x x. Then

    platform2base = base_target2kinematic . inv(base2cam) . platform2cam . inv(platform_target2kinematic)

The hot-path arrays use the component layout of :mod:`metrology._circle`
(vectors (3, C), rotations (3, 3, C), frame axis last).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from metro.core import euler_deg_from_matrices

from ._circle import RingFit, cross0, dot0, fit_rings, ring_gains

_RAD2DEG = 180.0 / np.pi


@dataclass(frozen=True, eq=False)
class RingFrame:
    """Target frames of one ring in component layout.

    Attributes
    ----------
    rotation : numpy.ndarray, shape (3, 3, C)
        ``target2cam`` rotation; columns x, y, z of the target frame in the camera frame.
    origin : numpy.ndarray, shape (3, C)
        Circle centre in the camera frame.
    ok : numpy.ndarray, shape (C,), bool
        A frame exists (circle fitted and first listed target present).
    first_present : numpy.ndarray, shape (C,), bool
        The first listed target (x axis) was measured.
    height : numpy.ndarray, shape (C,)
        Out-of-plane offset of the first target (enters the sensitivity).
    reach : numpy.ndarray, shape (C,)
        In-plane distance of the first target from the centre.
    """

    rotation: np.ndarray
    origin: np.ndarray
    ok: np.ndarray
    first_present: np.ndarray
    height: np.ndarray
    reach: np.ndarray


def ring_frame(fit: RingFit, points: np.ndarray) -> RingFrame:
    """Build ``target2cam`` frames from ring fits (x toward the first listed target).

    Parameters
    ----------
    fit : RingFit
        Circle fits of ``points``.
    points : numpy.ndarray, shape (3, n, C)
        The ring's targets in listed order.

    Returns
    -------
    RingFrame
    """
    z_axis = fit.normal
    first_present = fit.use[0]
    toward = points[:, 0] - fit.centre  # -> (3, C)
    height = dot0(toward, z_axis)
    in_plane = toward - height * z_axis
    reach = np.sqrt(dot0(in_plane, in_plane))
    with np.errstate(invalid="ignore", divide="ignore"):
        x_axis = in_plane / reach
    y_axis = cross0(z_axis, x_axis)
    ok = fit.ok & first_present & (reach > 0)
    rotation = np.stack([x_axis, y_axis, z_axis], axis=1)  # -> (3, 3, C): columns x, y, z
    rotation = np.where(ok, rotation, np.nan)
    return RingFrame(rotation=rotation, origin=np.where(ok, fit.centre, np.nan), ok=ok,
                     first_present=first_present, height=height, reach=reach)


def _matmul0(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Matrix product of (3, 3, C) stacks."""
    return a[:, 0, None] * b[None, 0] + a[:, 1, None] * b[None, 1] + a[:, 2, None] * b[None, 2]


def _apply_each(rotation: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Apply per-frame (3, 3, C) rotations to (3, ..., C) vectors."""
    shape = (3,) + (1,) * (vectors.ndim - 2) + (rotation.shape[-1],)
    out = rotation[:, 0].reshape(shape) * vectors[0]
    out = out + rotation[:, 1].reshape(shape) * vectors[1]
    return out + rotation[:, 2].reshape(shape) * vectors[2]


@dataclass(frozen=True, eq=False)
class ChainGeometry:
    """``platform2base`` of many frames in component layout, with what the Jacobian needs."""

    rotation: np.ndarray  # (3, 3, C) platform kinematic -> base kinematic
    position_mm: np.ndarray  # (3, C)
    angles_deg: np.ndarray  # (3, C)
    base_to_result: np.ndarray  # (3, 3, C): R_Kb R_b^T, maps camera-frame vectors into the base frame
    lever_platform: np.ndarray  # (3, C): R_p s, platform kinematic origin relative to the ring centre
    lever_base: np.ndarray  # (3, C): o - c_b, platform kinematic origin relative to the base centre


def compose(base: RingFrame, platform: RingFrame, base_target2kinematic: np.ndarray,
            platform_target2kinematic: np.ndarray) -> ChainGeometry:
    """Compose ``platform2base`` from the two ring frames and the fixed target transforms.

    Parameters
    ----------
    base, platform : RingFrame
        ``base2cam`` and ``platform2cam``.
    base_target2kinematic, platform_target2kinematic : numpy.ndarray, shape (4, 4)
        Fixed transforms from the target frames to the kinematic frames.

    Returns
    -------
    ChainGeometry
    """
    kb_rot, kb_pos = base_target2kinematic[:3, :3], base_target2kinematic[:3, 3]
    kp_rot, kp_pos = platform_target2kinematic[:3, :3], platform_target2kinematic[:3, 3]
    kinematic_origin = -kp_rot.T @ kp_pos  # platform kinematic origin in the platform target frame
    lever_platform = _apply_each(platform.rotation, kinematic_origin[:, None] * np.ones_like(platform.ok))
    origin_cam = platform.origin + lever_platform  # -> (3, C)
    base_t = np.swapaxes(base.rotation, 0, 1)  # R_b^T
    to_base = np.tensordot(kb_rot, base_t, axes=(1, 0))  # R_Kb R_b^T -> (3, 3, C)
    lever_base = origin_cam - base.origin
    position = _apply_each(to_base, lever_base) + kb_pos[:, None]
    rotation = np.tensordot(_matmul0(to_base, platform.rotation), kp_rot.T, axes=(1, 0))
    rotation = np.moveaxis(rotation, -1, 1)  # tensordot put the contracted axis last -> (3, 3, C)
    angles_deg = np.ascontiguousarray(euler_deg_from_matrices(rotation.transpose(2, 0, 1)).T)  # -> (3, C)
    return ChainGeometry(rotation=rotation, position_mm=position, angles_deg=angles_deg,
                         base_to_result=to_base, lever_platform=lever_platform, lever_base=lever_base)


def _skew(vectors: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]x`` of (C, 3) vectors -> (C, 3, 3)."""
    out = np.zeros(vectors.shape[:1] + (3, 3))
    out[:, 0, 1], out[:, 0, 2] = -vectors[:, 2], vectors[:, 1]
    out[:, 1, 0], out[:, 1, 2] = vectors[:, 2], -vectors[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -vectors[:, 1], vectors[:, 0]
    return out


def _euler_rate_inverse(angles_deg: np.ndarray) -> np.ndarray:
    """``E^-1`` (C, 3, 3): Euler-angle changes (rad) from small rotations in the fixed frame.

    ``R = Rz Ry Rx`` and ``omega = E d(alpha, beta, gamma)``; angles (3, C) in degrees.
    """
    beta, gamma = np.deg2rad(angles_deg[1]), np.deg2rad(angles_deg[2])
    cb, sb, cg, sg = np.cos(beta), np.sin(beta), np.cos(gamma), np.sin(gamma)
    out = np.zeros(beta.shape + (3, 3))
    out[:, 0, 0], out[:, 0, 1] = cg / cb, sg / cb
    out[:, 1, 0], out[:, 1, 1] = -sg, cg
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = cg * sb / cb, sg * sb / cb, 1.0
    return out


def ring_frame_jacobian(fit: RingFit, frame: RingFrame, points: np.ndarray) -> np.ndarray:
    """First-order change of a ring frame with respect to its target coordinates.

    A perturbed frame has origin ``c + dc`` and axes ``(I + [phi]x) R``. The circle
    parameters move by ``-G (d residual / d p) dp`` (:func:`metrology._circle.ring_gains`);
    the frame's spin about z also follows the first target directly.

    Parameters
    ----------
    fit : RingFit
    frame : RingFrame
        From :func:`ring_frame`.
    points : numpy.ndarray, shape (3, n, C)

    Returns
    -------
    numpy.ndarray, shape (C, 6, 3 n)
        Rows ``dc`` (3) then ``phi`` (3); column ``3 i + k`` is coordinate ``k`` of target ``i``.
    """
    gains = ring_gains(fit, points)
    n_targets, n_frames = points.shape[1], points.shape[2]
    # frame-first copies (C, ...) so that the products below run on contiguous memory
    normal = np.ascontiguousarray(np.nan_to_num(fit.normal).T)  # -> (C, 3)
    axis_u, axis_v = np.ascontiguousarray(fit.axis_u.T), np.ascontiguousarray(fit.axis_v.T)
    y_axis = np.ascontiguousarray(np.nan_to_num(frame.rotation[:, 1]).T)
    radial = np.ascontiguousarray(gains.radial.transpose(2, 1, 0))  # -> (C, n, 3)
    plane = np.ascontiguousarray(gains.plane.transpose(2, 0, 1))  # -> (C, 3, n)
    in_plane = np.ascontiguousarray(gains.in_plane.transpose(2, 0, 1))
    # d theta / d p, theta = (c_n, t_u, t_v, c_u, c_v, r): -G_i (x) (n | radial_i)
    d_theta = np.empty((n_frames, 6, n_targets, 3))
    np.multiply(plane[..., None], normal[:, None, None, :], out=d_theta[:, :3])
    np.multiply(in_plane[..., None], radial[:, None, :, :], out=d_theta[:, 3:])
    np.negative(d_theta, out=d_theta)
    # theta -> (dc, phi): dc = c_n n + c_u u + c_v v; tilt z x dz = t_u v - t_v u;
    # spin about z: -(y . dc + h y . dz) / reach (+ y . dp_first / reach, added below)
    y_u, y_v = (y_axis * axis_u).sum(1), (y_axis * axis_v).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_reach = np.where(frame.ok, 1.0 / frame.reach, 0.0)
    height = np.nan_to_num(frame.height)
    spin = np.zeros((n_frames, 6))
    spin[:, 1], spin[:, 2] = -height * y_u * inv_reach, -height * y_v * inv_reach
    spin[:, 3], spin[:, 4] = -y_u * inv_reach, -y_v * inv_reach
    to_frame = np.zeros((n_frames, 6, 6))
    to_frame[:, :3, 0], to_frame[:, :3, 3], to_frame[:, :3, 4] = normal, axis_u, axis_v
    to_frame[:, 3:, 1], to_frame[:, 3:, 2] = axis_v, -axis_u
    to_frame[:, 3:] += normal[:, :, None] * spin[:, None, :]
    jac = np.matmul(to_frame, d_theta.reshape(n_frames, 6, 3 * n_targets))
    jac[:, 3:, 0:3] += normal[:, :, None] * (y_axis * inv_reach[:, None])[:, None, :]
    return jac


def pose_jacobians(chain: ChainGeometry, base_jac: np.ndarray, platform_jac: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian of the pose (mm, deg) with respect to the base and platform targets.

    Parameters
    ----------
    chain : ChainGeometry
        From :func:`compose`.
    base_jac, platform_jac : numpy.ndarray, shape (C, 6, 3 n)
        Ring frame Jacobians from :func:`ring_frame_jacobian`.

    Returns
    -------
    base, platform : numpy.ndarray, shape (C, 6, 3 n)
        ``d pose / d point`` for each ring.
    """
    to_base = np.nan_to_num(chain.base_to_result).transpose(2, 0, 1)  # M = R_Kb R_b^T -> (C, 3, 3)
    turn = np.matmul(_euler_rate_inverse(np.nan_to_num(chain.angles_deg)), to_base) * _RAD2DEG
    n_frames = to_base.shape[0]
    # platform: dp = M (dc - [l_p]x phi), dangles = E^-1 M phi ; base: dp = M (-dc + [l_b]x phi),
    # dangles = -E^-1 M phi
    platform_map = np.zeros((n_frames, 6, 6))
    platform_map[:, :3, :3] = to_base
    platform_map[:, :3, 3:] = -np.matmul(to_base, _skew(np.nan_to_num(chain.lever_platform).T))
    platform_map[:, 3:, 3:] = turn
    base_map = np.zeros((n_frames, 6, 6))
    base_map[:, :3, :3] = -to_base
    base_map[:, :3, 3:] = np.matmul(to_base, _skew(np.nan_to_num(chain.lever_base).T))
    base_map[:, 3:, 3:] = -turn
    return np.matmul(base_map, base_jac), np.matmul(platform_map, platform_jac)


def poses_from_targets(base_points_mm: ArrayLike, platform_points_mm: ArrayLike,
                       base_target2kinematic: np.ndarray | None = None,
                       platform_target2kinematic: np.ndarray | None = None) -> np.ndarray:
    """``platform2base`` poses from (F, n, 3) target arrays (no flags, no uncertainty).

    A convenience over the hot-path functions; :func:`metrology.derive_poses` is the
    full pipeline with flags and uncertainty.

    Parameters
    ----------
    base_points_mm, platform_points_mm : array_like, shape (F, n, 3)
        Targets in listed order in the camera frame (NaN for missing).
    base_target2kinematic, platform_target2kinematic : numpy.ndarray (4, 4), optional
        Fixed target-to-kinematic transforms (identity by default).

    Returns
    -------
    numpy.ndarray, shape (F, 6)
        Poses (mm, deg); NaN where a frame cannot be built.

    Examples
    --------
    >>> import numpy as np
    >>> angle = np.deg2rad([0, 90, 180, 270])
    >>> ring = np.c_[200 * np.cos(angle), 200 * np.sin(angle), np.zeros(4)]
    >>> platform = ring + [1.0, 2.0, 500.0]
    >>> poses_from_targets(ring[None], platform[None]).round(9).tolist()
    [[1.0, 2.0, 500.0, 0.0, 0.0, 0.0]]
    """
    eye = np.eye(4)
    frames = []
    for points_mm in (base_points_mm, platform_points_mm):
        points = np.ascontiguousarray(np.asarray(points_mm, dtype=float).transpose(2, 1, 0))
        fit = fit_rings(points, np.isfinite(points).all(axis=0))
        frames.append(ring_frame(fit, points))
    chain = compose(frames[0], frames[1], eye if base_target2kinematic is None else base_target2kinematic,
                    eye if platform_target2kinematic is None else platform_target2kinematic)
    return np.concatenate([chain.position_mm, chain.angles_deg]).T + 0.0


# --------------------------------------------------------------------------- fused first-order covariance
def _ring_factors(fit: RingFit, frame: RingFrame, points: np.ndarray, sigma: np.ndarray, lever: np.ndarray,
                  p: np.ndarray, q: np.ndarray) -> None:
    """Factors ``P, Q`` of one ring's camera-frame covariance of ``(dc + phi x l, phi)``: ``K = P Q^T``.

    The circle's plane block moves with a target through ``n`` only, its in-plane block
    through the target's radial unit vector ``r_i`` only, and the frame's spin about z
    also through ``e = y / reach`` for the first target (:func:`ring_frame_jacobian`). So
    a change ``dp_ik`` moves ``w = (dc + phi x l, phi)`` by ``-(n_k X_i + r_ik Y_i) +
    [i = 0] e_k Z``, with 6-vectors ``X_i`` (plane gains), ``Y_i`` (in-plane gains) and
    ``Z = (n x l, n)``, and ``K = sum_ik sigma_ik^2 w w^T`` needs only the weights
    ``n^T S_i n``, ``r_i^T S_i r_i``, ``n^T S_i r_i`` (and three of ``e`` for the first
    target): ``P = [X_1..X_n, Y_1..Y_n, Z]`` and ``Q = P W`` with that (2n+1) weight matrix.

    Parameters
    ----------
    fit, frame
        Ring fit and frame of ``points``.
    points, sigma : numpy.ndarray, shape (3, n, C)
        Targets and per-coordinate standard uncertainties (NaN contributes 0).
    lever : numpy.ndarray, shape (3, C)
        ``l``: the platform kinematic origin relative to this ring's centre.
    p, q : numpy.ndarray, shape (6, 2 n + 1, C)
        Written with ``P`` and ``Q`` (views into both rings' factors: no copy to join them).
    """
    gains = ring_gains(fit, points)
    gp, gr, radial = gains.plane, gains.in_plane, gains.radial  # -> (3, n, C) each
    normal, axis_u, axis_v = fit.normal, fit.axis_u, fit.axis_v  # NaN in frames without a ring
    n_targets = gp.shape[1]
    var = np.fmax(sigma * sigma, 0.0)  # NaN (no sigma, no target) -> 0
    n_col = normal[:, None]
    w_nn = dot0(var, n_col * n_col)  # -> (n, C)
    w_rr = dot0(var, radial * radial)
    w_nr = dot0(var, n_col * radial)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_reach = np.where(frame.ok, 1.0 / frame.reach, 0.0)
    e = frame.rotation[:, 1] * inv_reach  # -> (3, C)
    e_u, e_v = dot0(e, axis_u), dot0(e, axis_v)
    # spin about z: psi = s - h (e.u t_u + e.v t_v) - (e.u c_u + e.v c_v), s = e . dp_first
    spin_plane = -frame.height * (e_u * gp[1] + e_v * gp[2])  # -> (n, C)
    spin_radial = -(e_u * gr[0] + e_v * gr[1])
    tilt = gp[1] * axis_v[:, None] - gp[2] * axis_u[:, None] + spin_plane * n_col  # phi per n_k -> (3, n, C)
    lever_col = lever[:, None]
    n_cross_l = cross0(normal, lever)  # -> (3, C)
    x, y, z = p[:, :n_targets], p[:, n_targets:-1], p[:, -1]
    x[:3] = gp[0] * n_col + cross0(tilt, lever_col)
    x[3:] = tilt
    y[:3] = gr[0] * axis_u[:, None] + gr[1] * axis_v[:, None] + spin_radial * n_cross_l[:, None]
    y[3:] = spin_radial * n_col
    z[:3] = n_cross_l
    z[3:] = normal
    lead = var[:, 0] * e  # S_0 e -> (3, C)
    zeta, xi_n, xi_r = dot0(lead, e), dot0(lead, normal), dot0(lead, radial[:, 0])
    np.multiply(x, w_nn, out=q[:, :n_targets])
    q[:, :n_targets] += y * w_nr
    np.multiply(x, w_nr, out=q[:, n_targets:-1])
    q[:, n_targets:-1] += y * w_rr
    q[:, 0] -= z * xi_n
    q[:, n_targets] -= z * xi_r
    q[:, -1] = z * zeta - x[:, 0] * xi_n - y[:, 0] * xi_r


def _symmetric_product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``K = P Q^T`` (6, 6, C) of factors (6, J, C) with a symmetric product: the upper triangle, mirrored."""
    k = np.empty((6, 6, p.shape[-1]))
    for a in range(6):
        for b in range(a, 6):
            np.einsum("jc,jc->c", p[a], q[b], out=k[a, b])
            k[b, a] = k[a, b]
    return k


def _euler_rate_turn(to_base: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
    """``E^-1 M`` in deg per rad, (3, 3, C): Euler-angle changes from small camera-frame rotations.

    ``E^-1`` of :func:`_euler_rate_inverse` applied to the rows of ``M`` (3, 3, C).
    """
    beta, gamma = np.deg2rad(angles_deg[1]), np.deg2rad(angles_deg[2])
    inv_cb, sb, cg, sg = 1.0 / np.cos(beta), np.sin(beta), np.cos(gamma), np.sin(gamma)
    turn = np.empty_like(to_base)
    np.multiply((cg * to_base[0] + sg * to_base[1]), inv_cb * _RAD2DEG, out=turn[0])
    np.multiply((cg * to_base[1] - sg * to_base[0]), _RAD2DEG, out=turn[1])
    turn[2] = sb * turn[0] + to_base[2] * _RAD2DEG
    return turn


def pose_covariance(chain: ChainGeometry, rings: list[tuple[RingFit, RingFrame, np.ndarray, np.ndarray]],
                    out: np.ndarray | None = None) -> np.ndarray:
    """First-order pose covariance ``sum_g J_g diag(sigma_g^2) J_g^T``, fused.

    Equal to :func:`pose_jacobians` of :func:`ring_frame_jacobian` fed to
    :func:`metrology._uncertainty.covariance_from_jacobian`, without forming the
    (C, 6, 3 n) Jacobians: both rings' camera-frame covariances of ``(dc + phi x l, phi)``
    (:func:`_ring_factors`, one product over their factors) are mapped once by
    ``B = blockdiag(M, E^-1 M)``, ``M = R_Kb R_b^T``: ``C = B K B^T``.

    Parameters
    ----------
    chain : ChainGeometry
        From :func:`compose`.
    rings : list of (RingFit, RingFrame, points, sigma)
        Base ring then platform ring; points and sigma (3, n, C).
    out : numpy.ndarray, shape (C, 6, 6), optional
        Where to write the result (the caller's block of the run's covariances).

    Returns
    -------
    numpy.ndarray, shape (C, 6, 6)
        Covariance of (x, y, z mm, alpha, beta, gamma deg); NaN in frames without a pose.
    """
    to_base = chain.base_to_result  # M -> (3, 3, C)
    turn = _euler_rate_turn(to_base, chain.angles_deg)
    widths = [2 * points.shape[1] + 1 for _, _, points, _ in rings]
    p = np.empty((6, sum(widths), to_base.shape[-1]))  # both rings' factors side by side
    q = np.empty_like(p)
    columns = (slice(0, widths[0]), slice(widths[0], None))
    levers = (chain.lever_base, chain.lever_platform)
    for (fit, frame, points, sigma), lever, at in zip(rings, levers, columns, strict=True):
        _ring_factors(fit, frame, points, sigma, lever, p[:, at], q[:, at])
    k = _symmetric_product(p, q)
    half = np.empty_like(k)  # B K
    half[:3] = _apply_each(to_base, k[:3])
    half[3:] = _apply_each(turn, k[3:])
    half = half.transpose(1, 0, 2)  # (B K)^T = K B^T
    cov = np.empty_like(k)
    cov[:3] = _apply_each(to_base, half[:3])
    cov[3:] = _apply_each(turn, half[3:])
    if out is None:
        out = np.empty((cov.shape[-1], 6, 6))
    # symmetrised and moved to the frame-first layout one (a, b) entry at a time: the frame rows of
    # the (6, 6, C) array are read contiguously (a whole-array transposing copy reads 64 KiB apart)
    for a in range(6):
        for b in range(a, 6):
            entry = cov[a, b] + cov[b, a]
            entry *= 0.5
            out[:, a, b] = entry
            out[:, b, a] = entry
    return out

