"""The compiled pose kernel (numba) against the NumPy path: same poses, covariances, flags, warnings."""

from __future__ import annotations

import numpy as np
import pytest
from test_pose import synthetic_run

from metrology import InstrumentModel, MetrologyError, TargetTable, _engine, derive_poses
from metrology._pose import JIT_MIN_FRAMES, JIT_MIN_FRAMES_LOADED, _use_jit

pytestmark = pytest.mark.skipif(not _engine.available(), reason="numba not importable (or METRO_JIT=0)")


def _both(table, rings, **kwargs):
    numpy_series = derive_poses(table, rings.base_ids, rings.platform_ids, engine="numpy", **kwargs)
    jit_series = derive_poses(table, rings.base_ids, rings.platform_ids, engine="jit", **kwargs)
    return numpy_series, jit_series


def _assert_same(numpy_series, jit_series):
    np.testing.assert_array_equal(jit_series.flags, numpy_series.flags)
    np.testing.assert_array_equal(np.isnan(jit_series.poses), np.isnan(numpy_series.poses))
    np.testing.assert_allclose(jit_series.poses, numpy_series.poses, rtol=0, atol=1e-9)
    if numpy_series.covariance is None:
        assert jit_series.covariance is None
    else:
        scale = np.abs(np.nan_to_num(numpy_series.covariance)).max(axis=(1, 2), keepdims=True)
        scale[scale == 0] = 1.0  # frames without a pose (NaN covariance) compare by their NaN mask
        np.testing.assert_array_equal(np.isnan(jit_series.covariance), np.isnan(numpy_series.covariance))
        np.testing.assert_allclose(jit_series.covariance / scale, numpy_series.covariance / scale,
                                   rtol=0, atol=1e-10)
        np.testing.assert_allclose(jit_series.expanded_uncertainty, numpy_series.expanded_uncertainty,
                                   rtol=1e-9)
    assert jit_series.warnings == numpy_series.warnings
    numpy_params = {k: v for k, v in numpy_series.parameters.items() if k != "engine"}
    jit_params = {k: v for k, v in jit_series.parameters.items() if k != "engine"}
    assert jit_params == numpy_params
    assert (numpy_series.parameters["engine"], jit_series.parameters["engine"]) == ("numpy", "jit")


def test_kernel_equals_numpy_on_noisy_frames(sample_robot, rng):
    table, _, layout = synthetic_run(sample_robot, 3000, 0.01, rng)
    _assert_same(*_both(table, layout, robot=sample_robot))


def test_kernel_equals_numpy_without_robot_and_without_uncertainty(sample_robot, rng):
    table, _, layout = synthetic_run(sample_robot, 500, 0.01, rng, export_sigma=False)
    _assert_same(*_both(table, layout))
    _assert_same(*_both(table, layout, robot=sample_robot, uncertainty="none"))
    _assert_same(*_both(table, layout, robot=sample_robot, instrument=InstrumentModel(kind="bound")))


def test_kernel_equals_numpy_on_broken_frames(sample_robot, rng):
    """Occluded, too few, missing first target, collinear, coincident and outlier frames."""
    table, _, layout = synthetic_run(sample_robot, 400, 0.005, rng)
    data = table.data
    drop = ((data["frame"] == 10) & data["target_id"].isin(["P2", "P3"])) | (
        (data["frame"] == 20) & (data["target_id"] == "P4")) | (
        (data["frame"] == 30) & (data["target_id"] == "B1")) | (
        (data["frame"] == 35) & (data["target_id"] == "B3")) | (
        (data["frame"] == 36) & data["target_id"].isin(["B2", "P1"]))
    data = data.loc[~drop].reset_index(drop=True)
    outlier = data["frame"].isin([40, 41, 300]) & (data["target_id"] == "P3")
    data.loc[outlier, "z_mm"] += 0.5
    collinear = (data["frame"] == 50) & data["target_id"].str.startswith("P")
    data.loc[collinear, ["x_mm", "y_mm", "z_mm"]] = np.c_[np.arange(4) * 10.0, np.zeros(4), np.zeros(4)]
    coincident = (data["frame"] == 60) & data["target_id"].str.startswith("B")
    data.loc[coincident, ["x_mm", "y_mm", "z_mm"]] = 5.0
    data.loc[(data["frame"] == 70) & (data["target_id"] == "B2"), "sigma_x_mm"] = np.nan
    broken = TargetTable(data)
    numpy_series, jit_series = _both(broken, layout, robot=sample_robot, layout=layout)
    _assert_same(numpy_series, jit_series)
    assert (~numpy_series.valid).sum() >= 8  # the broken frames are really flagged on both paths
    assert any("suspect target (distances vs the layout): P3" in w for w in jit_series.warnings)


def test_kernel_handles_rings_of_different_sizes(sample_robot, rng):
    """Six platform targets (a ring of 4 base + 6 platform), some frames with only 3 of them."""
    n_frames = 200
    angle = np.deg2rad(np.arange(6) * 60.0 + 7.0)
    platform_ring = np.c_[150 * np.cos(angle), 150 * np.sin(angle), np.zeros(6)]
    base_ring = np.c_[300 * np.cos(angle[:4] * 1.5), 300 * np.sin(angle[:4] * 1.5), np.zeros(4)]
    lift = np.c_[rng.normal(size=(n_frames, 2)) * 5, 400 + rng.normal(size=n_frames)]
    xyz = np.concatenate([np.broadcast_to(base_ring, (n_frames, 4, 3)),
                          platform_ring[None] + lift[:, None]], axis=1)
    xyz = xyz + rng.normal(size=xyz.shape) * 0.01
    xyz[5:15, 6:9] = np.nan
    ids = ["B1", "B2", "B3", "B4", "P1", "P2", "P3", "P4", "P5", "P6"]
    table = TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, ids, xyz,
                                    sigma_mm=np.full(xyz.shape[:2], 0.01))
    numpy_series = derive_poses(table, ids[:4], ids[4:], engine="numpy")
    jit_series = derive_poses(table, ids[:4], ids[4:], engine="jit")
    _assert_same(numpy_series, jit_series)


def test_engine_choice(monkeypatch):
    assert not _use_jit("numpy", "linear", 10**6)
    assert _use_jit("jit", "linear", 10)
    monkeypatch.setattr(_engine, "_LOADED", set())
    assert _use_jit("auto", "linear", JIT_MIN_FRAMES)
    assert not _use_jit("auto", "linear", JIT_MIN_FRAMES - 1)
    monkeypatch.setattr(_engine, "_LOADED", {"pose"})  # loaded in this process: shorter series pay off
    assert _use_jit("auto", "linear", JIT_MIN_FRAMES_LOADED)
    assert not _use_jit("auto", "linear", JIT_MIN_FRAMES_LOADED - 1)
    assert not _use_jit("auto", "mc", 10**6)
    with pytest.raises(MetrologyError, match="Monte Carlo uncertainty runs on the NumPy path"):
        _use_jit("jit", "mc", 10)
    monkeypatch.setattr(_engine, "available", lambda: False)
    assert not _use_jit("auto", "linear", 10**6)
    with pytest.raises(MetrologyError, match="numba is not importable"):
        _use_jit("jit", "linear", 10)


def test_unknown_engine_is_refused(sample_robot, rng):
    table, _, layout = synthetic_run(sample_robot, 5, 0.01, rng)
    with pytest.raises(MetrologyError, match="engine: expected auto, numpy or jit"):
        derive_poses(table, layout.base_ids, layout.platform_ids, engine="fortran")


def _read_back(table, folder):
    """The table as a campaign stores and reads it."""
    from metrology import Campaign

    Campaign.create(folder / "c.h5").write_run("r", targets=table)
    return Campaign(folder / "c.h5").read_run("r", parts=["targets"]).targets


def test_table_read_back_from_a_campaign_is_posed_from_views(sample_robot, rng, tmp_path):
    """The (rows, 3) buffers read from HDF5 reach the kernel as read-only views, not copies."""
    table, _, layout = synthetic_run(sample_robot, 300, 0.01, rng)
    stored = _read_back(table, tmp_path)
    ids = [*layout.base_ids, *layout.platform_ids]
    _, _, xyz_view, sigma_view = stored._dense(ids, components_first=False, view=True)
    _, _, xyz_copy, sigma_copy = stored._dense(ids, components_first=False)
    assert not xyz_view.flags.writeable
    assert not sigma_view.flags.writeable
    assert np.shares_memory(xyz_view, stored.data["x_mm"].to_numpy())
    assert not np.shares_memory(xyz_copy, stored.data["x_mm"].to_numpy())
    np.testing.assert_array_equal(xyz_view, xyz_copy)
    np.testing.assert_array_equal(sigma_view, sigma_copy)
    _assert_same(*_both(stored, layout, robot=sample_robot))
    np.testing.assert_array_equal(
        derive_poses(stored, layout.base_ids, layout.platform_ids, robot=sample_robot, engine="jit").poses,
        derive_poses(table, layout.base_ids, layout.platform_ids, robot=sample_robot, engine="jit").poses)


def test_no_view_when_the_requested_order_differs(sample_robot, rng, tmp_path):
    table, _, layout = synthetic_run(sample_robot, 50, 0.01, rng)
    stored = _read_back(table, tmp_path)
    ids = [*layout.platform_ids, *layout.base_ids]  # not the stored order: a gather, a copy
    _, _, xyz, _ = stored._dense(ids, components_first=False, view=True)
    assert xyz.flags.writeable
    assert not np.shares_memory(xyz, stored.data["x_mm"].to_numpy())
    _, _, reference, _ = stored._dense(ids, components_first=False)
    np.testing.assert_array_equal(xyz, reference)
