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

from ._circle import RingFit, cross0, dot0, fit_rings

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


def frame_sensitivity(frame: RingFrame, d_centre: np.ndarray, d_normal: np.ndarray) -> np.ndarray:
    """First-order change of a ring frame per target coordinate.

    A perturbed frame has origin ``c + dc`` and axes ``(I + [phi]x) R``.

    Parameters
    ----------
    frame : RingFrame
        The frames.
    d_centre, d_normal : numpy.ndarray, shape (3, 3, n, C)
        Circle sensitivities from :func:`metrology._circle.ring_sensitivity`.

    Returns
    -------
    numpy.ndarray, shape (6, 3, n, C)
        Rows ``dc`` (3) then ``phi`` (3), per coordinate ``k`` of target ``i``.
    """
    rot = np.nan_to_num(frame.rotation)
    y_axis, z_axis = rot[:, 1], rot[:, 2]  # -> (3, C)
    zc = z_axis[:, None, None, :]
    phi_tilt = cross0(np.broadcast_to(zc, d_normal.shape), d_normal)  # z x dz -> (3, 3, n, C)
    # rotation about z: y . d(first target - centre) minus the tilt of the projection, over the reach
    y_dc = dot0(y_axis[:, None, None, :], d_centre)  # -> (3, n, C)
    y_dz = dot0(y_axis[:, None, None, :], d_normal)
    y_first = np.zeros_like(y_dc)
    y_first[:, 0] = y_axis
    with np.errstate(invalid="ignore", divide="ignore"):
        spin = (y_first - y_dc - frame.height * y_dz) / frame.reach  # -> (3, n, C)
    spin = np.where(frame.ok, spin, 0.0)
    phi = phi_tilt + zc * spin[None]
    return np.concatenate([d_centre, phi], axis=0)  # frames without a frame: the caller drops them


def _matmul0(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Matrix product of (3, 3, C) stacks."""
    return a[:, 0, None] * b[None, 0] + a[:, 1, None] * b[None, 1] + a[:, 2, None] * b[None, 2]


def _apply0(matrix: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Apply a constant (3, 3) matrix to (3, ...) vectors."""
    return np.tensordot(matrix, vectors, axes=(1, 0))


def _apply_each(rotation: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Apply per-frame (3, 3, C) rotations to (3, ..., C) vectors."""
    shape = (3,) + (1,) * (vectors.ndim - 2) + (rotation.shape[-1],)
    out = rotation[:, 0].reshape(shape) * vectors[0]
    out = out + rotation[:, 1].reshape(shape) * vectors[1]
    return out + rotation[:, 2].reshape(shape) * vectors[2]


def euler_deg0(rotation: np.ndarray) -> np.ndarray:
    """Euler angles (alpha, beta, gamma) in degrees of (3, 3, C) rotations -> (3, C)."""
    alpha = np.arctan2(rotation[2, 1], rotation[2, 2])
    beta = np.arctan2(-rotation[2, 0], np.hypot(rotation[2, 1], rotation[2, 2]))
    gamma = np.arctan2(rotation[1, 0], rotation[0, 0])
    return np.stack([alpha, beta, gamma]) * _RAD2DEG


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
    return ChainGeometry(rotation=rotation, position_mm=position, angles_deg=euler_deg0(rotation),
                         base_to_result=to_base, lever_platform=lever_platform, lever_base=lever_base)


def _euler_rates(angles_deg: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Euler-angle changes (rad) from small rotations ``omega`` in the fixed frame.

    Inverse of ``omega = E(alpha, beta, gamma) d(alpha, beta, gamma)`` for
    ``R = Rz Ry Rx``; angles (3, C), omega (3, ..., C).
    """
    beta, gamma = np.deg2rad(angles_deg[1]), np.deg2rad(angles_deg[2])
    cb, sb, cg, sg = np.cos(beta), np.sin(beta), np.cos(gamma), np.sin(gamma)
    d_alpha = (cg * omega[0] + sg * omega[1]) / cb
    d_beta = -sg * omega[0] + cg * omega[1]
    d_gamma = omega[2] + sb * d_alpha
    return np.stack([d_alpha, d_beta, d_gamma])


def pose_sensitivity(chain: ChainGeometry, base_sens: np.ndarray, platform_sens: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian of the pose (mm, deg) with respect to the base and platform targets.

    Parameters
    ----------
    chain : ChainGeometry
        From :func:`compose`.
    base_sens, platform_sens : numpy.ndarray, shape (6, 3, n, C)
        Frame sensitivities from :func:`frame_sensitivity`.

    Returns
    -------
    base_jac, platform_jac : numpy.ndarray, shape (6, 3, n, C)
        ``d pose_d / d point_i,k`` for each ring.
    """
    to_base = np.nan_to_num(chain.base_to_result)
    lever_p = np.nan_to_num(chain.lever_platform)[:, None, None, :]
    lever_b = np.nan_to_num(chain.lever_base)[:, None, None, :]
    angles = np.nan_to_num(chain.angles_deg)
    d_c, phi = platform_sens[:3], platform_sens[3:]
    move_p = _apply_each(to_base, d_c - cross0(np.broadcast_to(lever_p, phi.shape), phi))
    turn_p = _apply_each(to_base, phi)
    d_c, phi = base_sens[:3], base_sens[3:]
    move_b = _apply_each(to_base, cross0(np.broadcast_to(lever_b, phi.shape), phi) - d_c)
    turn_b = -_apply_each(to_base, phi)
    base_jac = np.concatenate([move_b, _euler_rates(angles, turn_b) * _RAD2DEG])
    platform_jac = np.concatenate([move_p, _euler_rates(angles, turn_p) * _RAD2DEG])
    return base_jac, platform_jac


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
