"""The 6-UPS Stewart platform: description, closed-form inverse kinematics, Jacobian."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import tomllib
from numpy.typing import ArrayLike

from ._errors import RobotDescriptionError
from ._poses import check_poses, euler_rate_matrices, matrices_from_poses, rotation_matrices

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
    """

    base_joints_mm: np.ndarray
    platform_joints_mm: np.ndarray
    min_length_mm: np.ndarray = field(default_factory=lambda: np.zeros(6))
    max_length_mm: np.ndarray = field(default_factory=lambda: np.full(6, np.inf))
    home_pose: np.ndarray | None = None
    base_target2kinematic: np.ndarray = field(default_factory=lambda: np.zeros(6))
    platform_target2kinematic: np.ndarray = field(default_factory=lambda: np.zeros(6))
    name: str = "hexapod"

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
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise RobotDescriptionError(f"{path}: no such file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise RobotDescriptionError(f"{path}: not valid TOML ({exc})") from None
        try:
            return cls.from_dict(doc)
        except RobotDescriptionError as exc:
            raise RobotDescriptionError(f"{path}: {exc}") from None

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
            f"platform_mm = {rows(self.platform_joints_mm)}", "",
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
        """Return a copy with other joint centres (stroke, home and frames kept)."""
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
        rot = rotation_matrices(arr[:, 3:6])
        platform_in_base = np.einsum("nij,kj->nki", rot, self.platform_joints_mm)  # (N, 6, 3)
        legs = arr[:, None, :3] + platform_in_base - self.base_joints_mm[None]
        unit = legs / np.linalg.norm(legs, axis=-1, keepdims=True)
        moment = np.cross(platform_in_base, unit)  # (N, 6, 3)
        rate_map = euler_rate_matrices(arr[:, 3:6])  # (N, 3, 3)
        jac = np.empty(arr.shape[:1] + (6, 6))
        jac[..., :3] = unit
        jac[..., 3:] = np.einsum("nki,nij->nkj", moment, rate_map) * _DEG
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
