"""Simulator: a commanded trajectory run on the "real" robot and seen by a camera.

commanded poses -> nominal IK -> leg commands -> actuator effects (gain, servo lag,
backlash) -> + actuator zero errors -> + elastic deflection -> real-geometry FK
(warm-started at the commanded poses) -> + bounded random error -> actual poses ->
target positions in the camera frame (robot target2kinematic transforms, layout) ->
photogrammetric noise, occlusions.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from metro.core import (
    POSE_COLUMNS,
    atomic_path,
    file_sha256,
    matrices_from_poses,
    rotation_matrices,
    software_version,
)

from ._effects import (
    NonGeometricEffects,
    first_order_lag,
    gravity_leg_forces,
    play_operator,
)
from ._exceptions import KinematicsError, TrajectoryError
from ._geometric_errors import GeometricErrors
from ._layout import TargetLayout
from ._robot import StewartPlatform
from ._trajectories import circle_trajectory, sine_trajectory
from ._trajectory import Trajectory


@dataclass(frozen=True)
class CameraSetup:
    """Where the photogrammetry camera stands, relative to the robot base.

    The camera sits ``distance_mm`` from the look-at point, in the direction given
    by ``azimuth_deg`` (about base +z, from +x) and ``elevation_deg`` (above the
    base xy plane), and looks at that point.  Camera frame: z along the line of
    sight, x to the right (horizontal), y down in the image.

    Attributes
    ----------
    distance_mm : float
    azimuth_deg : float
    elevation_deg : float
        In (-89, 89) deg.
    look_at_mm : tuple of 3 floats, optional
        Point looked at, base kinematic frame; default: the robot's home position.
    """

    distance_mm: float = 2500.0
    azimuth_deg: float = -90.0
    elevation_deg: float = 30.0
    look_at_mm: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not (self.distance_mm > 0 and math.isfinite(self.distance_mm)):
            raise KinematicsError(f"camera.distance_mm: must be positive, got {self.distance_mm}")
        if not (-89.0 < self.elevation_deg < 89.0) or not math.isfinite(self.azimuth_deg):
            raise KinematicsError("camera: elevation_deg must lie in (-89, 89) and azimuth_deg "
                                  "be finite")
        if self.look_at_mm is not None:
            look = tuple(float(v) for v in self.look_at_mm)
            if len(look) != 3 or not all(math.isfinite(v) for v in look):
                raise KinematicsError("camera.look_at_mm: expected 3 finite numbers")
            object.__setattr__(self, "look_at_mm", look)

    def cam2base(self, robot: StewartPlatform) -> np.ndarray:
        """Camera frame -> base kinematic frame, (4, 4)."""
        look = np.asarray(self.look_at_mm if self.look_at_mm is not None else robot.home_pose[:3])
        az, el = np.deg2rad(self.azimuth_deg), np.deg2rad(self.elevation_deg)
        direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        position = look + self.distance_mm * direction
        z_axis = -direction
        x_axis = np.cross(z_axis, [0.0, 0.0, 1.0])
        x_axis /= np.linalg.norm(x_axis)
        y_axis = np.cross(z_axis, x_axis)
        out = np.eye(4)
        out[:3, :3] = np.column_stack([x_axis, y_axis, z_axis])
        out[:3, 3] = position
        return out


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Everything a simulated run produces (docs/architecture.md, "Simulator output").

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    commanded : numpy.ndarray, shape (N, 6)
        Commanded poses.
    leg_commands_mm : numpy.ndarray, shape (N, 6)
        Nominal IK of the commands.
    leg_actual_mm : numpy.ndarray, shape (N, 6)
        Geometric leg lengths reached (after dynamics, offsets and deflection).
    actual : numpy.ndarray, shape (N, 6)
        Ground-truth platform pose in the base kinematic frame.
    target_ids : tuple of str
        Base ids then platform ids (layout order).
    targets_cam_mm : numpy.ndarray, shape (N, n_targets, 3)
        Measured (noisy) coordinates in the camera frame; NaN where not visible.
    targets_true_cam_mm : numpy.ndarray, shape (N, n_targets, 3)
        Noise-free coordinates.
    target_sigma_mm : numpy.ndarray, shape (N, n_targets)
        Per-coordinate standard uncertainty of the noise used (0 without noise).
    visible : numpy.ndarray, shape (N, n_targets), bool
        False where occluded.
    layout : TargetLayout
    base2cam : numpy.ndarray, shape (4, 4)
        Base *target* frame -> camera.
    parameters : dict
        JSON-serialisable: everything needed to rerun, including the seed.
    """

    time_s: np.ndarray
    commanded: np.ndarray
    leg_commands_mm: np.ndarray
    leg_actual_mm: np.ndarray
    actual: np.ndarray
    target_ids: tuple[str, ...]
    targets_cam_mm: np.ndarray
    targets_true_cam_mm: np.ndarray
    target_sigma_mm: np.ndarray
    visible: np.ndarray
    layout: TargetLayout
    base2cam: np.ndarray
    parameters: dict

    def pose_error(self) -> np.ndarray:
        """Return the true pose error ``actual - commanded``, shape (N, 6) (mm, deg)."""
        return self.actual - self.commanded

    def summary(self) -> dict:
        """Return a JSON-serialisable digest: samples, duration, error ranges per DOF."""
        error = self.pose_error()
        return {
            "samples": int(self.time_s.size),
            "duration_s": float(self.time_s[-1] - self.time_s[0]),
            "targets": len(self.target_ids),
            "max_abs_error": {c: float(v) for c, v in zip(POSE_COLUMNS, np.abs(error).max(axis=0),
                                                           strict=True)},
            "mean_error": {c: float(v) for c, v in zip(POSE_COLUMNS, error.mean(axis=0),
                                                        strict=True)},
        }


def _occlusion_mask(occlusions: Mapping[str, ArrayLike] | None, ids: tuple[str, ...],
                    n: int) -> np.ndarray:
    visible = np.ones((n, len(ids)), dtype=bool)
    for target, frames in (occlusions or {}).items():
        if target not in ids:
            raise KinematicsError(f"occlusions: unknown target id {target!r} "
                                  f"(layout has {', '.join(ids)})")
        idx = np.asarray(frames)
        if idx.dtype == bool:
            if idx.shape != (n,):
                raise KinematicsError(f"occlusions[{target!r}]: boolean mask must have shape ({n},)")
        elif idx.size and (not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= n):
            raise KinematicsError(f"occlusions[{target!r}]: frame indices must be integers in [0, {n})")
        visible[idx, ids.index(target)] = False
    return visible


def simulate(robot: StewartPlatform, trajectory: Trajectory,
             errors: GeometricErrors | None = None,
             effects: NonGeometricEffects | None = None,
             layout: TargetLayout | None = None, camera: CameraSetup | None = None,
             seed: int = 0, occlusions: Mapping[str, ArrayLike] | None = None,
             trajectory_info: Mapping[str, object] | None = None) -> SimulationResult:
    """Run a commanded trajectory on the real robot and simulate its measurement.

    Parameters
    ----------
    robot : StewartPlatform
        The nominal robot: the controller's model.
    trajectory : Trajectory
        Commanded poses over time.
    errors : GeometricErrors, optional
        Geometric errors of the real robot (default: none).
    effects : NonGeometricEffects, optional
        Default ``NonGeometricEffects()``: no non-geometric error, measurement noise on.
    layout : TargetLayout, optional
        Default :meth:`TargetLayout.circle` (the sample_data/layouts/default.toml layout).
    camera : CameraSetup, optional
    seed : int
        Seeds the random pose error and the measurement noise (separate streams).
    occlusions : mapping of str to array_like, optional
        Target id -> frame indices (or a boolean mask over frames) where it is hidden.
    trajectory_info : mapping, optional
        How the trajectory was made (kind, amplitude, ...), stored in ``parameters``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    TrajectoryError
        A commanded pose is beyond the stroke or not finite.
    KinematicsError
        The real robot's forward kinematics fails for a sample.
    """
    errors = errors if errors is not None else GeometricErrors.zeros()
    effects = effects if effects is not None else NonGeometricEffects()
    layout = layout if layout is not None else TargetLayout.circle()
    camera = camera if camera is not None else CameraSetup()
    time_s, commanded = trajectory.time_s, trajectory.poses
    if time_s.size == 0:
        raise TrajectoryError("trajectory: no samples")
    if not np.all(np.isfinite(time_s)) or np.any(np.diff(time_s) <= 0):
        raise TrajectoryError("trajectory: time_s must be finite and increasing")
    leg_commands = robot.check_reachable(commanded, name="trajectory")
    robot.check_workspace(commanded)  # SingularityWarning near singular commanded poses
    real = errors.apply(robot)

    leg_actual = _leg_actual(robot, real, time_s, commanded, leg_commands, effects)
    solved = real.forward(leg_actual, initial=commanded)
    if not solved.all_converged:
        row = int(solved.failures()[0])
        raise KinematicsError(
            f"simulate: forward kinematics of the real robot did not converge at sample {row} "
            f"(t = {time_s[row]:.6g} s, residual {solved.residual_mm[row]:.3g} mm)")
    actual = solved.poses

    pose_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    if effects.random_error_mm is not None:
        actual = actual.copy()
        bound = effects.random_error_mm
        actual[:, :3] += pose_rng.uniform(-bound, bound, (actual.shape[0], 3))
        if effects.random_error_deg > 0:
            actual[:, 3:] += pose_rng.uniform(-effects.random_error_deg, effects.random_error_deg,
                                              (actual.shape[0], 3))

    base2cam, true_cam = _targets_in_camera(robot, camera, layout, actual)
    n = time_s.size
    measured, sigma = _measured_targets(true_cam, effects, noise_rng)
    ids = layout.target_ids
    visible = _occlusion_mask(occlusions, ids, n)
    measured[~visible] = np.nan

    parameters = {
        "seed": int(seed),
        "software_version": software_version(),
        "robot": {"name": robot.name, "toml": robot.to_toml()},
        "errors": {"source": errors.source, "vector_mm": errors.as_vector().tolist(),
                   "order": "da_1x..da_6z, db_1x..db_6z, dl_1..dl_6"},
        "effects": effects.to_dict(),
        "layout": layout.to_toml(),
        "camera": {**asdict(camera), "look_at_mm": None if camera.look_at_mm is None
                   else list(camera.look_at_mm)},
        "trajectory": dict(trajectory_info) if trajectory_info else
        {"kind": "array", "samples": int(n)},
        "occlusions": {k: np.flatnonzero(~visible[:, ids.index(k)]).tolist()
                       for k in (occlusions or {})},
    }
    return SimulationResult(
        time_s=time_s.copy(), commanded=commanded.copy(), leg_commands_mm=leg_commands,
        leg_actual_mm=leg_actual, actual=actual, target_ids=ids, targets_cam_mm=measured,
        targets_true_cam_mm=true_cam, target_sigma_mm=sigma, visible=visible, layout=layout,
        base2cam=base2cam, parameters=parameters)


def _leg_actual(robot: StewartPlatform, real: StewartPlatform, time_s: np.ndarray, commanded: np.ndarray,
                leg_commands: np.ndarray, effects: NonGeometricEffects) -> np.ndarray:
    """Return the leg lengths the real robot reaches, (N, 6) mm: actuator effects, zero offsets, deflection.

    The controller drives each leg to its commanded length; gain error, servo lag and backlash
    change what the actuator does, the real robot's zero offsets are added, and the legs
    deflect under the payload's weight.
    """
    drive = leg_commands.copy()
    if effects.leg_gain_error is not None:
        home_lengths = robot.inverse(robot.home_pose)
        drive = home_lengths + (1.0 + np.asarray(effects.leg_gain_error)) * (drive - home_lengths)
    if effects.servo_gain_per_s is not None:
        drive = first_order_lag(time_s, drive, effects.servo_gain_per_s, effects.dead_time_s,
                                effects.servo_substeps)
    if effects.backlash_mm is not None:
        drive = play_operator(drive, effects.backlash_mm)
    leg_actual = drive + real.length_offset_mm
    if effects.leg_stiffness_n_per_mm is not None and effects.payload_kg > 0:
        # Loads at the commanded pose: the actual pose differs by ~1 mm, a
        # second-order change of the (already small) deflection.
        forces = gravity_leg_forces(real.twist_jacobian(commanded),
                                    rotation_matrices(commanded[:, 3:6]), effects.payload_kg,
                                    effects.payload_center_mm, effects.gravity_m_per_s2)
        leg_actual = leg_actual + forces / np.asarray(effects.leg_stiffness_n_per_mm)
    return leg_actual


def _targets_in_camera(robot: StewartPlatform, camera: CameraSetup, layout: TargetLayout,
                       actual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``base2cam`` (4, 4) and every target's true position in the camera frame, (N, T, 3) mm."""
    base_target2kin, platform_target2kin = robot.target_frames()
    kin2cam = np.linalg.inv(camera.cam2base(robot))
    base2cam = kin2cam @ base_target2kin
    platform2base = matrices_from_poses(actual)  # -> (N, 4, 4)
    platform_target2cam = kin2cam @ platform2base @ platform_target2kin  # -> (N, 4, 4)
    n = actual.shape[0]
    base_cam = layout.base_positions_mm @ base2cam[:3, :3].T + base2cam[:3, 3]  # -> (nb, 3)
    platform_cam = (np.einsum("nij,kj->nki", platform_target2cam[:, :3, :3],
                              layout.platform_positions_mm)
                    + platform_target2cam[:, None, :3, 3])  # -> (N, np, 3)
    true_cam = np.concatenate([np.broadcast_to(base_cam, (n, *base_cam.shape)), platform_cam], axis=1)
    return base2cam, true_cam


def _measured_targets(true_cam: np.ndarray, effects: NonGeometricEffects,
                      noise_rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Return the measured target positions (N, T, 3) mm and their standard uncertainty (N, T) mm.

    The instrument figure grows with the distance to the camera (at the origin); it is a
    standard uncertainty (normal noise) or, with ``noise_is_bound``, a bound (uniform noise).
    """
    distance_m = np.linalg.norm(true_cam, axis=-1) / 1000.0  # camera at the origin
    figure = effects.noise_floor_mm + effects.noise_per_m_mm * distance_m  # -> (N, T)
    if not effects.measurement_noise:
        return true_cam.copy(), np.zeros_like(figure)
    if effects.noise_is_bound:
        return (true_cam + noise_rng.uniform(-1.0, 1.0, true_cam.shape) * figure[..., None],
                figure / math.sqrt(3.0))
    return true_cam + noise_rng.standard_normal(true_cam.shape) * figure[..., None], figure


def write_ground_truth(result: SimulationResult, out_dir: str | Path) -> dict[str, Path]:
    """Write ``commands.csv``, ``truth.csv``, ``layout.toml`` and ``simulation.json``.

    ``commands.csv`` is the trajectory CSV of the commanded poses with the extra
    columns ``l1_mm ... l6_mm`` (nominal IK); ``truth.csv`` the actual poses.  Each
    file is written atomically.

    Parameters
    ----------
    result : SimulationResult
    out_dir : str or Path

    Returns
    -------
    dict of str to Path
        ``{"commands": ..., "truth": ..., "layout": ..., "simulation": ...}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"commands": out / "commands.csv", "truth": out / "truth.csv",
             "layout": out / "layout.toml", "simulation": out / "simulation.json"}
    legs = {f"l{i + 1}_mm": result.leg_commands_mm[:, i] for i in range(6)}
    Trajectory(result.time_s, result.commanded).to_csv(paths["commands"], extra=legs)
    Trajectory(result.time_s, result.actual).to_csv(paths["truth"])
    result.layout.to_toml(paths["layout"])
    document = {"parameters": result.parameters, "summary": result.summary(),
                "base2cam": result.base2cam.tolist(), "target_ids": list(result.target_ids)}
    with atomic_path(paths["simulation"]) as tmp:
        tmp.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    return paths


def load_trajectory(path: str | Path, robot: StewartPlatform) -> Trajectory:
    """Read a trajectory CSV and check every pose against the robot's stroke.

    Parameters
    ----------
    path : str or Path
    robot : StewartPlatform

    Returns
    -------
    Trajectory

    Raises
    ------
    TrajectoryError
        Naming the file and the first offending line.
    """
    trajectory = Trajectory.from_csv(path)
    robot.check_reachable(trajectory.poses, name=str(path), row_word="line", row_offset=2)
    return trajectory


def sample_data_dir() -> Path:
    """Return metro's shipped ``sample_data`` folder (robots, errors, layouts, specs, campaign).

    The folder is package data of ``metro`` (``metro/sample_data`` in a wheel, the
    repository's ``sample_data/`` in an editable install), found through
    :mod:`importlib.resources`, never through a path relative to the source tree.
    ``metro sample-data DEST`` copies it to a folder of the user's.
    """
    return Path(str(resources.files("metro") / "sample_data"))


@dataclass(frozen=True)
class TrajectorySpec:
    """The commanded trajectory of a simulated run (``metro simulate``'s trajectory options).

    Attributes
    ----------
    source : str
        ``"sine"`` or ``"circle"`` (generated about the robot's home pose), or the path of a
        trajectory CSV (time_s, x_mm ... gamma_deg).
    axis : str
        Sine: the degree of freedom (:data:`AXES`).
    amplitude_mm, amplitude_deg : float
        Sine amplitude on x, y, z (mm) or on alpha, beta, gamma (deg).
    plane : str
        Circle: the plane (:data:`PLANES`).
    radius_mm : float
        Circle: the radius.
    frequency_hz, cycles, samples_per_cycle
        Timing of both generators.

    Examples
    --------
    >>> TrajectorySpec(axis="gamma").amplitude
    2.0
    """

    source: str = "sine"
    axis: str = "x"
    amplitude_mm: float = 20.0
    amplitude_deg: float = 2.0
    plane: str = "xy"
    radius_mm: float = 20.0
    frequency_hz: float = 0.1
    cycles: float = 10
    samples_per_cycle: int = 40

    @property
    def amplitude(self) -> float:
        """The sine amplitude in the axis's unit (deg for alpha, beta, gamma; else mm)."""
        return self.amplitude_deg if self.axis in ("alpha", "beta", "gamma") else self.amplitude_mm


def trajectory_from_spec(spec: TrajectorySpec, robot: StewartPlatform) -> tuple[Trajectory, dict]:
    """Build the commanded trajectory ``spec`` names: a sine, a circle or a CSV file's.

    Generated trajectories are centred on the robot's home pose; a CSV file is read
    with :func:`load_trajectory` (stroke-checked, errors name the line).

    Parameters
    ----------
    spec : TrajectorySpec
    robot : StewartPlatform

    Returns
    -------
    tuple of (Trajectory, dict)
        The trajectory and a JSON-serialisable description of it.
    """
    timing = {"frequency_hz": spec.frequency_hz, "cycles": spec.cycles,
              "samples_per_cycle": spec.samples_per_cycle}
    if spec.source == "sine":
        trajectory = sine_trajectory(spec.axis, spec.amplitude, center=robot, **timing)
        info = {"kind": "sine", "axis": spec.axis, "amplitude": spec.amplitude,
                "amplitude_unit": "deg" if spec.axis in ("alpha", "beta", "gamma") else "mm", **timing}
    elif spec.source == "circle":
        trajectory = circle_trajectory(spec.plane, spec.radius_mm, center=robot, **timing)
        info = {"kind": "circle", "plane": spec.plane, "radius_mm": spec.radius_mm, **timing}
    else:
        trajectory = load_trajectory(spec.source, robot)
        digest = file_sha256(spec.source)
        return trajectory, {"kind": "file", "path": str(spec.source), "sha256": digest,
                            "samples": len(trajectory)}
    robot.check_reachable(trajectory.poses, name=f"{spec.source} trajectory")
    return trajectory, info
