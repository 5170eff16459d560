"""Write a simulated run as a real lab run would leave it: target exports in every format + ground truth."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._exceptions import IngestError
from .._instrument_poses import InstrumentPoses
from ._c3d import write_c3d
from ._epochs import write_points_per_epoch
from ._optitrack import write_optitrack_csv
from ._points import write_points_csv
from ._qualisys import write_qualisys_6d_tsv, write_qualisys_tsv
from ._table import TargetTable
from ._tracker import write_tracker_csv
from ._trc import write_trc
from ._vicon import write_vicon_csv

ALL_FORMATS: tuple[str, ...] = ("points", "points-per-epoch", "qualisys-tsv", "vicon-csv", "c3d",
                                "qualisys-6d-tsv", "optitrack-csv", "tracker-csv", "trc")

#: export file (or directory) name per format, as listed in docs/architecture.md
EXPORT_NAMES: dict[str, str] = {
    "points": "targets_points.csv",
    "points-per-epoch": "targets_epochs",
    "qualisys-tsv": "targets_qualisys.tsv",
    "vicon-csv": "targets_vicon.csv",
    "c3d": "targets.c3d",
    "qualisys-6d-tsv": "bodies_qualisys_6d.tsv",
    "optitrack-csv": "bodies_optitrack.csv",
    "tracker-csv": "probe_tracker.csv",
    "trc": "targets.trc",
}
#: body names of the simulated 6-DoF exports
BASE_BODY, PLATFORM_BODY = "base", "platform"


def table_from_simulation(result) -> TargetTable:
    """Return the measured targets of a :class:`kinematics.SimulationResult` as a table.

    Occluded targets are absent rows.

    Parameters
    ----------
    result : kinematics.SimulationResult

    Returns
    -------
    TargetTable
        Frames ``0 .. N-1``, the result's times, per-coordinate sigmas.
    """
    time_s = np.asarray(result.time_s, dtype=float)
    return TargetTable.from_arrays(np.arange(time_s.shape[0]), time_s, list(result.target_ids),
                                   np.asarray(result.targets_cam_mm, dtype=float),
                                   np.asarray(result.target_sigma_mm, dtype=float),
                                   np.asarray(result.visible, dtype=bool), format="simulation")


def bodies_from_simulation(result) -> dict[str, InstrumentPoses]:
    """Return the true poses of the base and platform kinematic frames in the camera frame, as bodies.

    A body counts as tracked in a frame where at least 3 of its targets are visible
    (as a mocap system needs); elsewhere its pose is NaN. The poses are the ground
    truth (no instrument noise), so ``platform2base`` composed from them is
    ``result.actual`` exactly.

    Parameters
    ----------
    result : kinematics.SimulationResult

    Returns
    -------
    dict of str to InstrumentPoses
        ``"base"`` and ``"platform"``, ``body2camera`` poses, instrument frame ``"camera"``.
    """
    import tomllib

    from metro.core import matrices_from_poses, poses_from_matrices
    from metro.kinematics import StewartPlatform

    robot = StewartPlatform.from_dict(tomllib.loads(result.parameters["robot"]["toml"]))
    base_target2kin, _ = robot.target_frames()
    kin2cam = np.asarray(result.base2cam, dtype=float) @ np.linalg.inv(base_target2kin)
    time_s = np.asarray(result.time_s, dtype=float)
    n = time_s.shape[0]
    frame = np.arange(n)
    ids = list(result.target_ids)
    visible = np.asarray(result.visible, dtype=bool)
    layout = result.layout
    groups = {BASE_BODY: list(layout.base_ids), PLATFORM_BODY: list(layout.platform_ids)}
    transforms = {BASE_BODY: np.broadcast_to(kin2cam, (n, 4, 4)),
                  PLATFORM_BODY: kin2cam @ matrices_from_poses(result.actual)}
    bodies = {}
    for name, members in groups.items():
        seen = visible[:, [ids.index(t) for t in members]].sum(axis=1)
        poses = poses_from_matrices(transforms[name])
        poses[seen < 3] = np.nan
        bodies[name] = InstrumentPoses(body=name, frame=frame, time_s=time_s, poses=poses,
                                       instrument_frame="camera", format="simulation",
                                       uncertainty_note="simulated ground truth: no instrument noise")
    return bodies


def write_simulated_run(result, out_dir: str | os.PathLike[str],
                        formats: Sequence[str] = ALL_FORMATS) -> dict[str, Path]:
    """Write the target exports and the ground truth of a simulated run.

    Exports (names in :data:`EXPORT_NAMES`): ``targets_points.csv`` (``;``
    delimiter, decimal comma, vendor-style header), ``targets_epochs/`` (one
    ``Name X Y Z SX SY SZ`` file per epoch), ``targets_qualisys.tsv`` (missing
    markers as zeros, as QTM writes them), ``targets_vicon.csv`` (empty cells) and
    ``targets.c3d`` (residual -1). Occluded targets (``visible == False``) are
    absent in each. The 6-DoF exports carry the true poses of the ``base`` and
    ``platform`` bodies (:func:`bodies_from_simulation`): ``bodies_qualisys_6d.tsv``
    (QTM 6D), ``bodies_optitrack.csv`` (Motive: both rigid bodies and every target as
    a marker, in metres) and ``probe_tracker.csv`` (Leica tracker CSV of the platform
    probe), ``targets.trc`` (TRC markers in mm, empty cells). Ground truth: ``commands.csv``,
    ``truth.csv``, ``layout.toml``,
    ``simulation.json`` through :func:`kinematics.write_ground_truth`. Every file is
    written atomically.

    Parameters
    ----------
    result : kinematics.SimulationResult
    out_dir : path-like
    formats : sequence of str
        Subset of :data:`ALL_FORMATS`.

    Returns
    -------
    dict of str to Path
        Keys: the format names written plus ``commands``, ``truth``, ``layout``, ``simulation``.
    """
    unknown = [f for f in formats if f not in ALL_FORMATS]
    if unknown:
        raise IngestError(f"write_simulated_run: unknown format(s) {', '.join(unknown)}; expected "
                          f"{', '.join(ALL_FORMATS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = table_from_simulation(result)
    ids = list(result.target_ids)
    bodies = bodies_from_simulation(result) if set(formats) & {"qualisys-6d-tsv", "optitrack-csv",
                                                                "tracker-csv"} else {}
    written: dict[str, Path] = {}
    for name in formats:
        path = out / EXPORT_NAMES[name]
        if name == "points":
            write_points_csv(table, path, delimiter=";", decimal=",", header_style="vendor")
        elif name == "points-per-epoch":
            write_points_per_epoch(table, path)
        elif name == "qualisys-tsv":
            write_qualisys_tsv(table, path, ids=ids, missing="zeros")
        elif name == "vicon-csv":
            write_vicon_csv(table, path, ids=ids)
        elif name == "qualisys-6d-tsv":
            write_qualisys_6d_tsv(list(bodies.values()), path, digits=9)
        elif name == "optitrack-csv":
            write_optitrack_csv(path, bodies=list(bodies.values()), table=table, ids=ids, digits=12)
        elif name == "tracker-csv":
            write_tracker_csv(bodies[PLATFORM_BODY], path, digits=9)
        elif name == "trc":
            write_trc(table, path, ids=ids, digits=10)
        else:
            write_c3d(table, path, ids=ids)
        written[name] = path
    written.update(_ground_truth(result, out))
    return written


def _ground_truth(result, out: Path) -> dict[str, Path]:
    from metro import kinematics

    if hasattr(kinematics, "write_ground_truth"):
        return dict(kinematics.write_ground_truth(result, out))
    import json

    from metro.core import atomic_path
    from metro.kinematics import Trajectory

    paths = {"commands": out / "commands.csv", "truth": out / "truth.csv", "layout": out / "layout.toml",
             "simulation": out / "simulation.json"}
    legs = {f"l{i + 1}_mm": result.leg_commands_mm[:, i] for i in range(6)}
    Trajectory(result.time_s, result.commanded).to_csv(paths["commands"], extra=legs)
    Trajectory(result.time_s, result.actual).to_csv(paths["truth"])
    result.layout.to_toml(paths["layout"])
    with atomic_path(paths["simulation"]) as tmp:
        tmp.write_text(json.dumps({"parameters": result.parameters}, indent=2) + "\n", encoding="utf-8")
    return paths
