"""The base layer: one pose convention, hashes, rigid fits, timestamps, atomic writes."""

from __future__ import annotations

import hashlib
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from metro import core
from metro.core import (
    euler_deg_from_matrices,
    file_sha256,
    kabsch,
    matrices_from_poses,
    poses_from_matrices,
    rotation_matrices,
    utc_timestamp,
)


def random_angles(rng, n):
    """Euler angles (n, 3) deg: general, and within 1e-7 deg of gimbal lock (beta = +-90 deg)."""
    general = np.column_stack([rng.uniform(-179, 179, n), rng.uniform(-89, 89, n), rng.uniform(-179, 179, n)])
    near = general.copy()
    near[:, 1] = np.sign(rng.uniform(-1, 1, n)) * (90.0 - 10.0 ** rng.uniform(-7, -2, n))
    return np.concatenate([general, near])


# The formulas each layout used before issue #12 gave them one implementation:
# kinematics (..., 3, 3), the FK state (five entries from quaternions, (6, n) rows)
# and the metrology frames (3, 3, C) with a constant 180/pi.
def _old_stacked(rot):
    alpha = np.arctan2(rot[..., 2, 1], rot[..., 2, 2])
    beta = np.arctan2(-rot[..., 2, 0], np.hypot(rot[..., 2, 1], rot[..., 2, 2]))
    gamma = np.arctan2(rot[..., 1, 0], rot[..., 0, 0])
    return np.rad2deg(np.stack([alpha, beta, gamma], axis=-1))


def _old_component(rotation):
    alpha = np.arctan2(rotation[2, 1], rotation[2, 2])
    beta = np.arctan2(-rotation[2, 0], np.hypot(rotation[2, 1], rotation[2, 2]))
    gamma = np.arctan2(rotation[1, 0], rotation[0, 0])
    return np.stack([alpha, beta, gamma]) * (180.0 / np.pi)


def _old_fk_state(quat, pos):
    w, x, y, z = quat
    r21, r22 = 2.0 * (y * z + w * x), w * w - x * x - y * y + z * z
    r20, r10 = 2.0 * (x * z - w * y), 2.0 * (x * y + w * z)
    r00 = w * w + x * x - y * y - z * z
    out = np.empty((6, quat.shape[1]))
    out[:3] = pos
    np.arctan2(r21, r22, out=out[3])
    np.arctan2(-r20, np.hypot(r21, r22), out=out[4])
    np.arctan2(r10, r00, out=out[5])
    np.rad2deg(out[3:], out=out[3:])
    return np.ascontiguousarray(out.T)


def test_euler_matches_scipy_and_round_trips():
    rng = np.random.default_rng(1)
    angles = random_angles(rng, 500)
    rot = rotation_matrices(angles)
    np.testing.assert_allclose(rot, Rotation.from_euler("xyz", angles, degrees=True).as_matrix(), atol=1e-14)
    general = angles[:500]
    np.testing.assert_allclose(euler_deg_from_matrices(rot[:500]), general, atol=1e-9)
    poses = np.column_stack([rng.uniform(-100, 100, (500, 3)), general])
    np.testing.assert_allclose(poses_from_matrices(matrices_from_poses(poses)), poses, atol=1e-9)


def test_euler_is_bit_identical_to_every_former_layout():
    rng = np.random.default_rng(2)
    angles = random_angles(rng, 2000)
    rot = rotation_matrices(angles)  # (N, 3, 3)
    assert np.array_equal(euler_deg_from_matrices(rot), _old_stacked(rot))
    component = np.moveaxis(rot, 0, -1)  # (3, 3, C), as metrology/_frames holds it
    assert np.array_equal(np.ascontiguousarray(euler_deg_from_matrices(component.transpose(2, 0, 1)).T),
                          _old_component(component))


def test_fk_state_conversion_is_bit_identical():
    # private on purpose: the FK's internal quaternion state is not public; its round trip is the property
    # under test
    from metro.kinematics._fk import _poses_from_state, _quat_from_poses  # the adapter under test

    rng = np.random.default_rng(3)
    angles = random_angles(rng, 1000)
    poses = np.column_stack([rng.uniform(-50, 50, (len(angles), 3)), angles])
    quat = _quat_from_poses(poses)
    pos = np.ascontiguousarray(poses[:, :3].T)
    assert np.array_equal(_poses_from_state(quat, pos), _old_fk_state(quat, pos))


def test_frames_compose_angles_are_bit_identical():
    # private on purpose: the pose chain's internal frame layout; derive_poses returns only poses
    from metro.metrology._frames import RingFrame, compose  # the adapter under test

    rng = np.random.default_rng(4)
    count = 300
    rotations = [np.moveaxis(Rotation.random(count, random_state=seed).as_matrix(), 0, -1) for seed in (5, 6)]
    frames = [RingFrame(rotation=r, origin=rng.normal(0, 500, (3, count)), ok=np.ones(count, bool),
                        first_present=np.ones(count, bool), height=np.zeros(count), reach=np.ones(count))
              for r in rotations]
    fixed = matrices_from_poses([[1.0, -2.0, 30.0, 0.5, -1.0, 45.0], [0.0, 0.0, -12.0, 0.0, 0.0, -90.0]])
    chain = compose(frames[0], frames[1], fixed[0], fixed[1])
    assert chain.angles_deg.shape == (3, count)
    assert np.array_equal(chain.angles_deg, _old_component(chain.rotation))


def test_file_sha256_of_files_and_folders(tmp_path):
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    data = tmp_path / "d" / "x.bin"
    data.parent.mkdir()
    payload = np.random.default_rng(0).bytes(3_000_000)
    data.write_bytes(payload)
    assert file_sha256(empty) == hashlib.sha256(b"").hexdigest()
    assert file_sha256(data) == hashlib.sha256(payload).hexdigest()
    before = file_sha256(tmp_path / "d")
    (tmp_path / "d" / "y.txt").write_text("y")
    assert file_sha256(tmp_path / "d") != before
    with pytest.raises(FileNotFoundError):
        file_sha256(tmp_path / "missing.csv")


def test_kabsch_recovers_motions_and_broadcasts():
    rng = np.random.default_rng(7)
    source = rng.normal(0, 100, (5, 3))
    rot = Rotation.random(4, random_state=8).as_matrix()  # (4, 3, 3)
    shift = rng.normal(0, 50, (4, 3))
    target = np.einsum("kij,mj->kmi", rot, source) + shift[:, None, :]
    fit = kabsch(source, target)
    np.testing.assert_allclose(fit.rotation, rot, atol=1e-12)
    np.testing.assert_allclose(fit.translation_mm, shift, atol=1e-10)
    np.testing.assert_allclose(fit.rms_mm, 0.0, atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(fit.rotation), 1.0)
    moved = fit.transform @ np.append(source[0], 1.0)
    np.testing.assert_allclose(moved[:, :3], target[:, 0], atol=1e-10)
    mirrored = kabsch(source, source * [1.0, 1.0, -1.0])  # a reflection: best proper rotation instead
    np.testing.assert_allclose(np.linalg.det(mirrored.rotation), 1.0)
    assert mirrored.rms_mm > 1.0
    # a batch mixing motions and reflections: each fit as on its own
    mixed = np.stack([target[0], source * [1.0, 1.0, -1.0], target[1]])
    batch = kabsch(source, mixed)
    for k in range(3):
        single = kabsch(source, mixed[k])
        np.testing.assert_allclose(batch.rotation[k], single.rotation, atol=1e-12)
        np.testing.assert_allclose(batch.rms_mm[k], single.rms_mm, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(batch.rotation), 1.0)


def test_utc_timestamp_format():
    moment = datetime(2026, 12, 16, 23, 0, 1, tzinfo=timezone(timedelta(hours=2)))
    assert utc_timestamp(moment) == "2026-12-16T21:00:01Z"
    parsed = datetime.strptime(utc_timestamp(), core.UTC_FORMAT).replace(tzinfo=timezone.utc)
    assert abs((datetime.now(timezone.utc) - parsed).total_seconds()) < 5


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")

    def write_half() -> None:
        with core.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError):
        write_half()
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_every_domain_error_derives_from_metro_error():
    from metro import kinematics, metrology, models, reports

    errors = (kinematics.KinematicsError, metrology.MetrologyError, models.ModelError, reports.ReportError)
    for error in errors:
        assert issubclass(error, core.MetroError)
