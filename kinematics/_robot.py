"""The 6-UPS Stewart platform: description, closed-form inverse kinematics, Jacobian."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from metro.core import euler_rate_matrices, matrices_from_poses, rotation_matrices

from ._exceptions import KinematicsError, RobotDescriptionError, SingularityWarning, TrajectoryError
from ._fk import ForwardResult, forward_kinematics
from ._poses import check_poses
from ._toml import build_from_toml

if TYPE_CHECKING:
    from ._fk import ForwardResult

_DEG = math.pi / 180.0


def _check_joints(value: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RobotDescriptionError(f"{name}: expected 6 rows of 3 numbers ({exc})") from None
    if arr.shape != (6, 3):
        raise RobotDescriptionError(f"{name}: expected shape (6, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise RobotDescriptionError(f"{name}: holds a non-finite value")
    return arr


def _check_pose6(value: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RobotDescriptionError(f"{name}: expected 6 numbers ({exc})") from None
    if arr.shape != (6,):
        raise RobotDescriptionError(f"{name}: expected 6 numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise RobotDescriptionError(f"{name}: holds a non-finite value")
    return arr


def _per_leg(value: object, name: str) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
    except (TypeError, ValueError):
        raise RobotDescriptionError(f"{name}: expected a number or 6 numbers") from None
    if not np.all(np.isfinite(arr)):
        raise RobotDescriptionError(f"{name}: holds a non-finite value")
    return arr


@dataclass(frozen=True, eq=False)
class StewartPlatform:
    """A 6-UPS parallel robot of arbitrary 6-6 geometry.

    Leg ``i`` joins the universal joint centre ``b_i`` (base frame) to the
    spherical joint centre ``a_i`` (platform frame); its length for a pose with
    position ``p`` and rotation ``R`` is ``|p + R a_i - b_i|`` (paper eq. 3).

    Parameters
    ----------
    base_joints_mm : array_like, shape (6, 3)
        Universal joint centres ``b_i`` in the base kinematic frame, mm.
    platform_joints_mm : array_like, shape (6, 3)
        Spherical joint centres ``a_i`` in the platform kinematic frame, mm.
    min_length_mm, max_length_mm : float or array_like (6,), optional
        Leg stroke limits; unlimited when omitted.
    home_pose : array_like, shape (6,), optional
        Home pose (mm, deg); default: platform raised to the mid-stroke height.
    base_target2kinematic, platform_target2kinematic : array_like (6,), optional
        Fixed transforms, as poses, taking coordinates in the frame built from the
        base (platform) targets into the base (platform) kinematic frame.
    name : str
        Human-readable name.
    length_offset_mm : array_like, shape (6,), optional
        Actuator zero errors: a commanded length ``l_cmd`` gives the geometric leg
        length ``l_cmd + length_offset_mm`` (default zeros; see docs/conventions.md).
    """

    base_joints_mm: np.ndarray
    platform_joints_mm: np.ndarray
    min_length_mm: np.ndarray = field(default_factory=lambda: np.zeros(6))
    max_length_mm: np.ndarray = field(default_factory=lambda: np.full(6, np.inf))
    home_pose: np.ndarray | None = None
    base_target2kinematic: np.ndarray = field(default_factory=lambda: np.zeros(6))
    platform_target2kinematic: np.ndarray = field(default_factory=lambda: np.zeros(6))
    name: str = "hexapod"
    length_offset_mm: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "base_joints_mm", _check_joints(self.base_joints_mm, "base_joints_mm"))
        set_(self, "platform_joints_mm",
             _check_joints(self.platform_joints_mm, "platform_joints_mm"))
        lo = np.broadcast_to(np.asarray(self.min_length_mm, dtype=float), (6,)).copy()
        hi = np.broadcast_to(np.asarray(self.max_length_mm, dtype=float), (6,)).copy()
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo < 0) or np.any(hi <= lo):
            raise RobotDescriptionError(
                "stroke: need 0 <= min_length_mm < max_length_mm for every leg")
        set_(self, "length_offset_mm", _per_leg(self.length_offset_mm, "joints.length_offset_mm"))
        set_(self, "min_length_mm", lo)
        set_(self, "max_length_mm", hi)
        set_(self, "base_target2kinematic",
             _check_pose6(self.base_target2kinematic, "frames.base_target2kinematic"))
        set_(self, "platform_target2kinematic",
             _check_pose6(self.platform_target2kinematic, "frames.platform_target2kinematic"))
        if self.home_pose is None:
            set_(self, "home_pose", self._default_home())
        else:
            set_(self, "home_pose", _check_pose6(self.home_pose, "home.pose"))
        home_lengths = self.inverse(self.home_pose)[0]
        if np.any(home_lengths <= 1e-6):
            leg = int(np.argmin(home_lengths)) + 1
            raise RobotDescriptionError(f"home.pose: leg {leg} has zero length")

    def _default_home(self) -> np.ndarray:
        # Height at which the mean leg length is mid-stroke (or 1.5x the base radius).
        radial = np.linalg.norm(self.base_joints_mm[:, :2] - self.platform_joints_mm[:, :2],
                                axis=1)
        if np.all(np.isfinite(self.max_length_mm)):
            mid = 0.5 * (self.min_length_mm + self.max_length_mm)
            height = float(np.mean(np.sqrt(np.maximum(mid**2 - radial**2, 1.0))))
        else:
            height = 1.5 * float(np.mean(np.linalg.norm(self.base_joints_mm[:, :2], axis=1)))
        dz = float(np.mean(self.base_joints_mm[:, 2] - self.platform_joints_mm[:, 2]))
        return np.array([0.0, 0.0, height + dz, 0.0, 0.0, 0.0])

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_toml(cls, path: str | Path) -> StewartPlatform:
        """Load a robot description (see docs/robot-description.md).

        Parameters
        ----------
        path : str or Path
            The TOML file.

        Returns
        -------
        StewartPlatform
        """
        return build_from_toml(path, cls.from_dict, RobotDescriptionError)

    @classmethod
    def from_dict(cls, doc: dict) -> StewartPlatform:
        """Build a robot from the parsed TOML mapping (same layout as the file)."""
        def section(name: str, required: bool = True) -> dict:
            value = doc.get(name)
            if value is None:
                if required:
                    raise RobotDescriptionError(f"missing section [{name}]")
                return {}
            if not isinstance(value, dict):
                raise RobotDescriptionError(f"[{name}] must be a table")
            return value

        joints = section("joints")
        for key in ("base_mm", "platform_mm"):
            if key not in joints:
                raise RobotDescriptionError(f"missing field joints.{key}")
        stroke = section("stroke", required=False)
        home = section("home", required=False)
        frames = section("frames", required=False)
        meta = section("robot", required=False)
        kwargs: dict = {
            "base_joints_mm": _check_joints(joints["base_mm"], "joints.base_mm"),
            "platform_joints_mm": _check_joints(joints["platform_mm"], "joints.platform_mm"),
            "name": str(meta.get("name", "hexapod")),
        }
        if "length_offset_mm" in joints:
            kwargs["length_offset_mm"] = _per_leg(joints["length_offset_mm"],
                                                  "joints.length_offset_mm")
        if "min_length_mm" in stroke:
            kwargs["min_length_mm"] = _per_leg(stroke["min_length_mm"], "stroke.min_length_mm")
        if "max_length_mm" in stroke:
            kwargs["max_length_mm"] = _per_leg(stroke["max_length_mm"], "stroke.max_length_mm")
        if "pose" in home:
            kwargs["home_pose"] = _check_pose6(home["pose"], "home.pose")
        if "base_target2kinematic" in frames:
            kwargs["base_target2kinematic"] = frames["base_target2kinematic"]
        if "platform_target2kinematic" in frames:
            kwargs["platform_target2kinematic"] = frames["platform_target2kinematic"]
        return cls(**kwargs)

    def to_toml(self) -> str:
        """Serialise the description in the documented TOML format.

        Returns
        -------
        str
            TOML text that :meth:`from_toml` reads back to an equal robot.
        """
        def vec(v: np.ndarray) -> str:
            return "[" + ", ".join(repr(float(x)) for x in v) + "]"

        def rows(m: np.ndarray) -> str:
            return "[\n" + "".join(f"    {vec(r)},\n" for r in m) + "]"

        lines = [
            "[robot]", f'name = "{self.name}"', "",
            "[joints]",
            "# universal joint centres b_i, base kinematic frame, mm",
            f"base_mm = {rows(self.base_joints_mm)}",
            "# spherical joint centres a_i, platform kinematic frame, mm",
            f"platform_mm = {rows(self.platform_joints_mm)}",
            "# actuator zero errors: geometric length = commanded length + offset, mm",
            f"length_offset_mm = {vec(self.length_offset_mm)}", "",
        ]
        if np.any(self.min_length_mm > 0) or np.any(np.isfinite(self.max_length_mm)):
            lines += ["[stroke]", f"min_length_mm = {vec(self.min_length_mm)}"]
            if np.all(np.isfinite(self.max_length_mm)):
                lines.append(f"max_length_mm = {vec(self.max_length_mm)}")
            lines.append("")
        lines += ["[home]", "# x_mm, y_mm, z_mm, alpha_deg, beta_deg, gamma_deg",
                  f"pose = {vec(self.home_pose)}", "",
                  "[frames]",
                  f"base_target2kinematic = {vec(self.base_target2kinematic)}",
                  f"platform_target2kinematic = {vec(self.platform_target2kinematic)}", ""]
        return "\n".join(lines)

    def with_joints(self, base_joints_mm: ArrayLike, platform_joints_mm: ArrayLike
                    ) -> StewartPlatform:
        """Return a copy with other joint centres (stroke, home, frames and offsets kept)."""
        return replace(self, base_joints_mm=np.asarray(base_joints_mm, dtype=float),
                       platform_joints_mm=np.asarray(platform_joints_mm, dtype=float))

    # ----------------------------------------------------------- kinematics
    def leg_vectors(self, poses: ArrayLike) -> np.ndarray:
        """Leg vectors ``p + R a_i - b_i`` in the base frame.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)

        Returns
        -------
        numpy.ndarray, shape (N, 6, 3)
        """
        arr = check_poses(poses)
        rot = rotation_matrices(arr[:, 3:6])  # -> (N, 3, 3)
        platform_in_base = np.einsum("nij,kj->nki", rot, self.platform_joints_mm)
        return arr[:, None, :3] + platform_in_base - self.base_joints_mm[None]

    def inverse(self, poses: ArrayLike) -> np.ndarray:
        """Closed-form inverse kinematics: leg lengths for platform poses.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)
            Platform poses (mm, deg) in the base kinematic frame.

        Returns
        -------
        numpy.ndarray, shape (N, 6)
            Leg lengths in mm.

        Examples
        --------
        >>> import numpy as np
        >>> b = np.array([[100.0 * np.cos(t), 100.0 * np.sin(t), 0.0]
        ...               for t in np.deg2rad([0, 60, 120, 180, 240, 300])])
        >>> robot = StewartPlatform(base_joints_mm=b, platform_joints_mm=0.5 * b)
        >>> robot.inverse([0, 0, 100, 0, 0, 0]).round(3)
        array([[111.803, 111.803, 111.803, 111.803, 111.803, 111.803]])
        """
        return np.linalg.norm(self.leg_vectors(poses), axis=-1)

    def jacobian(self, poses: ArrayLike) -> np.ndarray:
        """Analytic Jacobian of the leg lengths with respect to the pose.

        Row ``i`` is ``[u_i, ((R a_i) x u_i) E pi/180]`` with ``u_i`` the unit leg
        vector and ``E`` the Euler-rate map, so the units are mm/mm and mm/deg.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)

        Returns
        -------
        numpy.ndarray, shape (N, 6, 6)
            ``J[n, i, j] = d length_i / d pose_j``.
        """
        arr = check_poses(poses)
        jac = self.twist_jacobian(arr)  # [u_i, (R a_i) x u_i] -> (N, 6, 6)
        rate_map = euler_rate_matrices(arr[:, 3:6])  # (N, 3, 3)
        jac[..., 3:] = np.einsum("nki,nij->nkj", jac[..., 3:], rate_map) * _DEG
        return jac

    def twist_jacobian(self, poses: ArrayLike) -> np.ndarray:
        """Jacobian of the leg lengths with respect to the platform twist.

        Row ``i`` is ``[u_i, (R a_i) x u_i]``: leg rates for the velocity of the
        platform origin (mm/s) and the angular velocity (rad/s), both in the base
        frame.  Its transpose maps leg forces to the wrench at the platform origin.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)

        Returns
        -------
        numpy.ndarray, shape (N, 6, 6)
        """
        arr = check_poses(poses)
        rot = rotation_matrices(arr[:, 3:6])
        lever = np.einsum("nij,kj->nki", rot, self.platform_joints_mm)  # -> (N, 6, 3)
        legs = arr[:, None, :3] + lever - self.base_joints_mm[None]
        jac = np.empty(legs.shape[:2] + (6,))
        unit = jac[..., :3]
        np.divide(legs, np.sqrt(np.einsum("nki,nki->nk", legs, legs))[..., None], out=unit)
        rx, ry, rz = lever[..., 0], lever[..., 1], lever[..., 2]
        ux, uy, uz = unit[..., 0], unit[..., 1], unit[..., 2]
        jac[..., 3] = ry * uz - rz * uy  # (R a_i) x u_i, written out: np.cross is slow here
        jac[..., 4] = rz * ux - rx * uz
        jac[..., 5] = rx * uy - ry * ux
        return jac

    def within_stroke(self, lengths_mm: ArrayLike) -> np.ndarray:
        """Per-sample flag: every leg length within its stroke limits.

        Parameters
        ----------
        lengths_mm : array_like, shape (N, 6)

        Returns
        -------
        numpy.ndarray, shape (N,), bool
        """
        lengths = np.atleast_2d(np.asarray(lengths_mm, dtype=float))
        return np.all((lengths >= self.min_length_mm) & (lengths <= self.max_length_mm), axis=1)

    def target_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Homogeneous transforms ``base_target2kinematic`` and ``platform_target2kinematic``.

        Returns
        -------
        tuple of numpy.ndarray, each shape (4, 4)
        """
        return (matrices_from_poses(self.base_target2kinematic)[0],
                matrices_from_poses(self.platform_target2kinematic)[0])

    # ------------------------------------------------------ forward kinematics
    def forward(self, lengths_mm: ArrayLike, initial: ArrayLike | None = None,
                tol_mm: float = 1e-10, max_iterations: int = 200,
                workers: int | None = None) -> ForwardResult:
        """Forward kinematics: platform poses for geometric leg lengths (batched).

        Damped Newton (preconditioned Newton-chord, falling back to a step-limited
        Levenberg-Marquardt iteration) on the analytic Jacobian, vectorised over the
        samples.  It converges to the assembly mode nearest the initial guess; a pose
        is marked converged only when its largest leg residual is at most ``tol_mm``.

        Parameters
        ----------
        lengths_mm : array_like, shape (N, 6) or (6,)
            Geometric leg lengths ``|p + R a_i - b_i|`` (add ``length_offset_mm`` to
            commanded lengths first).
        initial : array_like, shape (6,) or (N, 6), optional
            One initial pose for every sample, or one per sample; default: home.
        tol_mm : float
            Convergence tolerance on the largest leg-length residual.
        max_iterations : int
            Iteration limit of the robust fallback.
        workers : int, optional
            Threads for large batches (blocks of 8192 poses); default 1 (threads pay
            off only on idle cores).

        Returns
        -------
        ForwardResult
            ``poses`` (N, 6), ``converged`` (N,), ``iterations`` (N,), ``residual_mm`` (N,).

        Examples
        --------
        >>> import numpy as np
        >>> b = np.array([[100.0 * np.cos(t), 100.0 * np.sin(t), 0.0]
        ...               for t in np.deg2rad([0, 50, 120, 170, 240, 290])])
        >>> robot = StewartPlatform(base_joints_mm=b, platform_joints_mm=0.5 * b[[1, 2, 3, 4, 5, 0]])
        >>> pose = np.array([[3.0, -2.0, 110.0, 2.0, -1.0, 4.0]])
        >>> result = robot.forward(robot.inverse(pose))
        >>> bool(result.converged[0]), bool(np.allclose(result.poses, pose, atol=1e-9))
        (True, True)
        """
        start = self.home_pose if initial is None else initial
        return forward_kinematics(self.base_joints_mm, self.platform_joints_mm, lengths_mm,
                                  start, tol_mm=tol_mm, max_iterations=max_iterations,
                                  workers=workers)

    def forward_trajectory(self, lengths_mm: ArrayLike, initial: ArrayLike | None = None,
                           tol_mm: float = 1e-10, max_iterations: int = 200,
                           chunk: int = 32, max_chunk: int = 4096) -> ForwardResult:
        """Forward kinematics along a time series, warm-started block by block.

        The series is solved in consecutive blocks.  Each block starts from a
        first-order prediction off the last solved pose of the block before
        (``q_last + J(q_last)^-1 (l_n - l_last)``), so the solution follows the
        assembly mode of ``initial`` along a continuous motion; within a block the
        solve is batched.  Blocks start at ``chunk`` samples and double (up to
        ``max_chunk``) while every pose converges within 4 iterations; they halve
        when convergence gets harder, and a block with a failure is solved again
        in blocks of ``chunk``.

        Parameters
        ----------
        lengths_mm : array_like, shape (N, 6)
            Geometric leg lengths in time order.
        initial : array_like, shape (6,), optional
            Pose near the first sample; default: home.
        tol_mm, max_iterations
            As in :meth:`forward`.
        chunk, max_chunk : int
            Smallest and largest block, in samples.

        Returns
        -------
        ForwardResult
        """
        lengths = np.atleast_2d(np.asarray(lengths_mm, dtype=float))
        if lengths.ndim != 2 or lengths.shape[1] != 6:
            raise KinematicsError(
                f"forward_trajectory: lengths must have shape (N, 6), got {np.shape(lengths_mm)}")
        if not 1 <= chunk <= max_chunk:
            raise KinematicsError(f"forward_trajectory: need 1 <= chunk <= max_chunk, got "
                                  f"{chunk} and {max_chunk}")
        last = check_poses(self.home_pose if initial is None else initial,
                           "forward_trajectory: initial")
        if last.shape[0] != 1:
            raise KinematicsError("forward_trajectory: initial must be one pose")
        last_lengths: np.ndarray | None = None
        parts = []
        lo, size = 0, chunk
        while lo < lengths.shape[0]:
            block = lengths[lo:lo + size]
            if last_lengths is None:
                guess = last
            else:
                jac = self.jacobian(last)[0]
                try:
                    delta = np.linalg.solve(jac, (block - last_lengths).T).T  # -> (m, 6)
                except np.linalg.LinAlgError:
                    delta = np.zeros_like(block)
                guess = last + delta
            part = self.forward(block, initial=guess, tol_mm=tol_mm,
                                max_iterations=max_iterations)
            if not part.all_converged and size > chunk:
                size = chunk  # solve this stretch again in small steps
                continue
            parts.append(part)
            lo += block.shape[0]
            easy = part.all_converged and int(part.iterations.max()) <= 4
            size = min(max_chunk, 2 * size) if easy else max(chunk, size // 2)
            ok = np.flatnonzero(part.converged)
            if ok.size:
                last = part.poses[ok[-1]][None]
                last_lengths = block[ok[-1]]
        return ForwardResult(
            poses=np.concatenate([p.poses for p in parts]),
            converged=np.concatenate([p.converged for p in parts]),
            iterations=np.concatenate([p.iterations for p in parts]),
            residual_mm=np.concatenate([p.residual_mm for p in parts]))

    # ------------------------------------------------- workspace and conditioning
    @property
    def platform_radius_mm(self) -> float:
        """Mean distance of the spherical joints from the platform origin, mm."""
        return float(np.mean(np.linalg.norm(self.platform_joints_mm, axis=1)))

    def condition_number(self, poses: ArrayLike) -> np.ndarray:
        """Condition number of the dimensionless Jacobian at each pose.

        The Jacobian of the leg lengths with respect to the platform twist (velocity of
        the platform origin and angular velocity) has rows ``[u_i, ((R a_i) x u_i) / r]``
        with ``r`` the platform joint radius, so every entry is dimensionless.  It
        grows without bound at a singular pose.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)

        Returns
        -------
        numpy.ndarray, shape (N,)
        """
        jac = self.twist_jacobian(poses)
        jac[:, :, 3:] /= self.platform_radius_mm
        singular_values = np.linalg.svd(jac, compute_uv=False)  # -> (N, 6)
        with np.errstate(divide="ignore"):
            return singular_values[:, 0] / singular_values[:, -1]

    def check_workspace(self, poses: ArrayLike, max_condition: float = 1000.0,
                        warn: bool = True) -> WorkspaceCheck:
        """Stroke limits and conditioning at each pose.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)
        max_condition : float
            Condition number (see :meth:`condition_number`) above which a pose counts
            as near singular.
        warn : bool
            Emit a :class:`SingularityWarning` when any pose is near singular.

        Returns
        -------
        WorkspaceCheck
        """
        arr = check_poses(poses)
        lengths = self.inverse(arr)
        margin = np.minimum(lengths - self.min_length_mm, self.max_length_mm - lengths).min(axis=1)
        cond = self.condition_number(arr)
        near = ~(cond <= max_condition)
        if warn and near.any():
            row = int(np.flatnonzero(near)[0])
            warnings.warn(f"{int(near.sum())} pose(s) near a singularity (first: row {row}, "
                          f"condition number {cond[row]:.3g} > {max_condition:g})",
                          SingularityWarning, stacklevel=2)
        return WorkspaceCheck(lengths_mm=lengths, within_stroke=margin >= 0,
                              stroke_margin_mm=margin, condition_number=cond,
                              near_singular=near)

    def check_reachable(self, poses: ArrayLike, name: str = "poses", row_word: str = "row",
                        row_offset: int = 0) -> np.ndarray:
        """Return the leg lengths of the poses, or raise naming the first pose out of stroke.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)
        name : str
            What the poses are, for the message (a file name, for instance).
        row_word, row_offset : str, int
            How the message names pose ``k``: ``f"{row_word} {k + row_offset}"`` (for a
            CSV file: ``"line"`` and 2).

        Returns
        -------
        numpy.ndarray, shape (N, 6)
            Leg lengths in mm.

        Raises
        ------
        TrajectoryError
            If a pose needs a leg outside ``[min_length_mm, max_length_mm]``.
        """
        arr = check_poses(poses, name)
        lengths = self.inverse(arr)
        outside = (lengths < self.min_length_mm) | (lengths > self.max_length_mm)
        if outside.any():
            row, leg = (int(v) for v in np.argwhere(outside)[0])
            limit = ("min", self.min_length_mm[leg]) if lengths[row, leg] < self.min_length_mm[leg] \
                else ("max", self.max_length_mm[leg])
            raise TrajectoryError(
                f"{name}: {row_word} {row + row_offset}: pose {np.round(arr[row], 4).tolist()} "
                f"is beyond the stroke "
                f"(leg {leg + 1} = {lengths[row, leg]:.3f} mm, {limit[0]} {limit[1]:.3f} mm)")
        return lengths


@dataclass(frozen=True, eq=False)
class WorkspaceCheck:
    """Per-pose stroke and conditioning check (:meth:`StewartPlatform.check_workspace`).

    Attributes
    ----------
    lengths_mm : numpy.ndarray, shape (N, 6)
        Leg lengths.
    within_stroke : numpy.ndarray, shape (N,), bool
        Every leg within its stroke.
    stroke_margin_mm : numpy.ndarray, shape (N,)
        Smallest distance of any leg to its nearest limit; negative outside.
    condition_number : numpy.ndarray, shape (N,)
        Condition number of the dimensionless Jacobian.
    near_singular : numpy.ndarray, shape (N,), bool
        ``condition_number`` above the threshold given.
    """

    lengths_mm: np.ndarray
    within_stroke: np.ndarray
    stroke_margin_mm: np.ndarray
    condition_number: np.ndarray
    near_singular: np.ndarray
