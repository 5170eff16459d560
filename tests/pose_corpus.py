"""The pose and uncoded-tracking corpus whose results are pinned in tests/data/pose_reference.npz.

Deterministic cases (fixed seeds, public API only) covering what the pose path and the
uncoded tracker do: the sample export, a noisy synthetic run with every kind of defect
(missing, first-listed target missing, collinear, coincident, outlier, 3-target,
sigma-less and anisotropic targets), rings of different sizes without a robot, a rigid
(non-circular) layout, all three uncertainty methods, and uncoded exports at 100, 99 and
95 % visibility. ``tools/make_pose_reference.py`` runs these cases on the code of the
release before the vectorised pose and tracking work (commit ef1b5b3) and stores the
results; ``tests/test_pose_reference.py`` compares today's code with them. The module
names no private function, so that both trees run it unchanged.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data"
BASE2CAM = [150.0, -2400.0, 900.0, -70.0, 5.0, 10.0]


def _robot():
    from metro.kinematics import StewartPlatform

    return StewartPlatform.from_toml(SAMPLE / "robots" / "lab_hexapod.toml")


def _rectangle():
    from metro.kinematics import TargetLayout

    return TargetLayout(
        base_ids=("B1", "B2", "B3", "B4", "B5"),
        base_positions_mm=[[400.0, 300, 0], [-400, 300, 0], [-400, -300, 0], [400, -300, 0], [0, 0, 120]],
        platform_ids=("P1", "P2", "P3", "P4", "P5"),
        platform_positions_mm=[[180.0, 120, 0], [-180, 120, 0], [-180, -120, 0], [180, -120, 0], [0, 40, 90]])


def _targets(robot, truth, layout):
    """Noise-free (F, n, 3) targets in the camera frame for platform2base poses ``truth``."""
    from metro.core import matrices_from_poses

    base_k, platform_k = robot.target_frames()
    base2cam = matrices_from_poses(BASE2CAM)[0]
    platform2cam = base2cam @ np.linalg.inv(base_k) @ matrices_from_poses(truth) @ platform_k
    base = layout.base_positions_mm @ base2cam[:3, :3].T + base2cam[:3, 3]
    platform = (np.einsum("fij,nj->fni", platform2cam[:, :3, :3], layout.platform_positions_mm)
                + platform2cam[:, None, :3, 3])
    return np.concatenate([np.broadcast_to(base, (truth.shape[0], *base.shape)), platform], axis=1)


def defect_table(n_frames: int = 400, seed: int = 25):
    """Noisy circle-layout run with every defect the pose path flags or works around."""
    from metro.kinematics import TargetLayout
    from metro.metrology import TargetTable

    robot, layout = _robot(), TargetLayout.circle()
    rng = np.random.default_rng(seed)
    truth = robot.home_pose + rng.uniform(-1, 1, (n_frames, 6)) * [30, 30, 20, 4, 4, 8]
    xyz = _targets(robot, truth, layout) + rng.normal(size=(n_frames, 8, 3)) * 0.01
    sigma = rng.uniform(0.005, 0.02, (n_frames, 8, 3))  # anisotropic, per coordinate
    sigma[rng.random((n_frames, 8)) < 0.05] = np.nan  # no export sigma: the instrument model
    xyz[rng.random((n_frames, 8)) < 0.03] = np.nan  # occlusions (3- and 2-target rings)
    xyz[50, 4:8] = np.c_[np.arange(4) * 10.0, np.zeros(4), np.zeros(4)]  # collinear platform
    xyz[60, 0:4] = 5.0  # coincident base
    xyz[70, 0] = np.nan  # base x target missing
    xyz[80, 4] = np.nan  # platform x target missing
    xyz[90, 6, 2] += 0.5  # outlier: gate
    xyz[100, 2, 0] -= 0.4
    visible = np.isfinite(xyz).all(axis=2)
    table = TargetTable.from_arrays(np.arange(n_frames) + 1000, np.arange(n_frames) * 0.01, layout.target_ids,
                                    np.nan_to_num(xyz), sigma_mm=sigma, visible=visible)
    return table, robot, layout


def sized_table(n_frames: int = 300, seed: int = 26):
    """Four base and six platform targets (no robot), frames with three platform targets."""
    from metro.metrology import TargetTable

    rng = np.random.default_rng(seed)
    angle = np.deg2rad(np.arange(6) * 60.0 + 7.0)
    platform_ring = np.c_[150 * np.cos(angle), 150 * np.sin(angle), np.zeros(6)]
    base_ring = np.c_[300 * np.cos(angle[:4] * 1.5), 300 * np.sin(angle[:4] * 1.5), np.zeros(4)]
    lift = np.c_[rng.normal(size=(n_frames, 2)) * 5, 400 + rng.normal(size=n_frames)]
    xyz = np.concatenate([np.broadcast_to(base_ring, (n_frames, 4, 3)), platform_ring[None] + lift[:, None]],
                         axis=1) + rng.normal(size=(n_frames, 10, 3)) * 0.01
    visible = np.ones((n_frames, 10), dtype=bool)
    visible[5:15, 6:9] = False
    ids = ["B1", "B2", "B3", "B4", "P1", "P2", "P3", "P4", "P5", "P6"]
    return TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, ids, xyz,
                                   sigma_mm=np.full(xyz.shape[:2], 0.01), visible=visible), ids


def rigid_table(n_frames: int = 300, seed: int = 27):
    """A non-circular (rectangle + off-plane target) layout: rigid frames."""
    from metro.metrology import TargetTable

    robot, layout = _robot(), _rectangle()
    rng = np.random.default_rng(seed)
    truth = robot.home_pose + rng.uniform(-1, 1, (n_frames, 6)) * [30, 30, 20, 4, 4, 8]
    xyz = _targets(robot, truth, layout) + rng.normal(size=(n_frames, 10, 3)) * 0.01
    visible = rng.random((n_frames, 10)) > 0.03
    xyz[40, 7, 1] += 0.6  # outlier
    return TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, layout.target_ids, xyz,
                                   sigma_mm=np.full(xyz.shape[:2], 0.01), visible=visible), robot, layout


def pose_cases():
    """``{name: (table, base_ids, platform_ids, keyword arguments of derive_poses)}``."""
    from metro.kinematics import TargetLayout
    from metro.metrology import InstrumentModel, read_targets

    robot = _robot()
    sample_layout = TargetLayout.from_toml(SAMPLE / "layouts" / "default.toml")
    sample = read_targets(SAMPLE / "exports" / "targets_points.csv")
    defect, _, circle = defect_table()
    sized, ids = sized_table()
    rigid, _, rectangle = rigid_table()
    bound = InstrumentModel(constant_mm=0.01, per_metre_mm=0.02, kind="bound")
    ring = (circle.base_ids, circle.platform_ids)
    return {
        "sample_linear": (sample, sample_layout.base_ids, sample_layout.platform_ids, {"robot": robot}),
        "defects_linear": (defect, *ring, {"robot": robot}),
        "defects_linear_layout_chunks": (defect, *ring,
                                         {"robot": robot, "layout": circle, "chunk_frames": 97}),
        "defects_none": (defect, *ring, {"robot": robot, "uncertainty": "none"}),
        "defects_mc": (defect, *ring,
                       {"robot": robot, "uncertainty": "mc", "mc_samples": 64, "rng": 5}),
        "defects_bound_instrument": (defect, *ring, {"robot": robot, "instrument": bound, "gate_k": 2.5}),
        "sizes_no_robot": (sized, ids[:4], ids[4:], {}),
        "rigid_linear": (rigid, rectangle.base_ids, rectangle.platform_ids,
                         {"robot": robot, "layout": rectangle}),
    }


def warning_text(warnings) -> str:
    """Warnings as one string, with this checkout's path replaced (the reference was made elsewhere)."""
    return "\n".join(warnings).replace(str(REPO), "<repo>")


def uncoded_export(n_epochs: int, visible_fraction: float, seed: int = 2026):
    """Uncoded 100 Hz export of benchmarks/bench_uncoded.py (8 points shuffled and renumbered every epoch)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_uncoded", REPO / "benchmarks" / "bench_uncoded.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench._export(n_epochs, visible_fraction, seed=seed)


def uncoded_cases():
    """``{name: (table, layout)}``: the sample uncoded export and the benchmark's motion."""
    from metro.kinematics import TargetLayout
    from metro.metrology import read_targets

    layout = TargetLayout.from_toml(SAMPLE / "exports" / "layout.toml")
    cases = {"sample": (read_targets(SAMPLE / "exports" / "targets_uncoded.csv"), layout)}
    for fraction in (1.0, 0.99, 0.95, 0.8):
        cases[f"visible_{round(fraction * 100)}"] = uncoded_export(3000, fraction, seed=int(fraction * 1000))
    return cases
