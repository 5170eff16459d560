"""Campaign HDF5 store: round trips, units, atomic writes, schema checks, plain-h5py access."""

from __future__ import annotations

import hashlib

import h5py
import numpy as np
import pytest

from metro import metrology
from metro.kinematics import Trajectory
from metro.metrology import Campaign, CampaignError, PoseErrorSeries, PoseSeries, TargetTable


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _table(rng, n_frames=50):
    ids = ["B1", "B2", "B3", "P1", "P2"]
    xyz = rng.normal(size=(n_frames, len(ids), 3)) * 100.0
    visible = np.ones((n_frames, len(ids)), bool)
    visible[3, 4] = False
    return TargetTable.from_arrays(np.arange(n_frames) + 10, np.arange(n_frames) * 0.01, ids, xyz,
                                   sigma_mm=np.full((n_frames, len(ids)), 0.005), visible=visible,
                                   source=["a.csv"], format="points", warnings=["1 target missing"])


def _poses(rng, n=20):
    cov = np.einsum("nij,nkj->nik", a := rng.normal(size=(n, 6, 6)), a)
    return PoseSeries(frame=np.arange(n), time_s=np.arange(n) * 0.01, poses=rng.normal(size=(n, 6)),
                      covariance=cov, expanded_uncertainty=2 * np.sqrt(np.diagonal(cov, 0, 1, 2)),
                      flags=np.where(np.arange(n) == 3, 1, 0), uncertainty_method="linear",
                      warnings=["frame 3: too few"], parameters={"base_ids": ["B1"], "gate_k": 3.0})


@pytest.fixture
def campaign(tmp_path):
    return Campaign.create(tmp_path / "c.h5", {"campaign": "test", "operator": "op",
                                              "uncertainty_assumption": {"kind": "standard"}})


def test_create_root_attrs_and_metadata(campaign):
    root = campaign.root_attrs()
    assert root["schema"] == "metro-campaign"
    assert root["schema_version"] == metrology.SCHEMA_VERSION
    assert root["creator"].startswith("metro ")
    meta = campaign.metadata()
    assert meta["campaign"] == "test"
    assert meta["uncertainty_assumption"] == {"kind": "standard"}
    assert campaign.run_names() == []
    with pytest.raises(CampaignError, match="already exists"):
        Campaign.create(campaign.path)


def test_run_round_trip(campaign, rng):
    table = _table(rng)
    poses = _poses(rng)
    commands = Trajectory(np.arange(30) * 0.01, rng.normal(size=(30, 6)))
    truth = Trajectory(np.arange(20) * 0.01, rng.normal(size=(20, 6)))
    errors = PoseErrorSeries(time_s=poses.time_s, commanded=poses.poses * 0, measured=poses.poses,
                         error=poses.poses, valid=np.arange(20) > 1, alignment="offset", offset_s=0.25,
                         frame=poses.frame)
    campaign.write_run("run1", targets=table, poses=poses, commands=commands, truth=truth, errors=errors,
                       provenance={"sources": [{"path": "a.csv", "sha256": "00"}]},
                       attrs={"trajectory_kind": "sine", "amplitude_mm": 20.0})
    run = campaign.read_run("run1")
    assert run.attrs["provenance"]["sources"][0]["path"] == "a.csv"
    assert run.attrs["trajectory_kind"] == "sine"
    assert run.attrs["amplitude_mm"] == 20.0
    for col in table.data.columns:
        np.testing.assert_array_equal(run.targets.data[col].to_numpy(), table.data[col].to_numpy())
    assert run.targets.format == "points"
    assert run.targets.source == ["a.csv"]
    assert run.targets.warnings == ["1 target missing"]
    np.testing.assert_array_equal(run.poses.poses, poses.poses)
    np.testing.assert_array_equal(run.poses.covariance, poses.covariance)
    np.testing.assert_array_equal(run.poses.flags, poses.flags)
    assert run.poses.flag_reasons == poses.flag_reasons
    assert run.poses.parameters == {"base_ids": ["B1"], "gate_k": 3.0}
    np.testing.assert_array_equal(run.commands.poses, commands.poses)
    np.testing.assert_array_equal(run.truth.time_s, truth.time_s)
    np.testing.assert_array_equal(run.errors.valid, errors.valid)
    assert run.errors.alignment == "offset"
    assert run.errors.offset_s == 0.25
    assert campaign.run_parts("run1") == ["targets", "poses", "commands", "errors", "truth"]


def test_partial_writes_keep_other_parts_and_replace(campaign, rng):
    campaign.write_run("r", targets=_table(rng))
    campaign.write_run("r", poses=_poses(rng))
    assert campaign.run_parts("r") == ["targets", "poses"]
    campaign.write_run("r", targets=_table(rng, 7), replace=True)
    assert campaign.run_parts("r") == ["targets"]
    assert len(campaign.read_run("r").targets) == 7 * 5 - 1  # one target hidden in frame 3
    with pytest.raises(CampaignError, match="no run 'nope'"):
        campaign.read_run("nope")
    campaign.delete_run("r")
    assert campaign.run_names() == []
    with pytest.raises(CampaignError, match="no run 'r' to delete"):
        campaign.delete_run("r")


def test_rewrites_do_not_grow_the_file(campaign, rng):
    table = _table(rng, 2000)
    campaign.write_run("r", targets=table)
    size = campaign.path.stat().st_size
    for _ in range(3):
        campaign.write_run("r", targets=table)
    assert campaign.path.stat().st_size <= size * 1.01


def test_predictions_and_generic_groups(campaign, rng):
    campaign.write_run("r", poses=_poses(rng))
    err = rng.normal(size=(20, 6))
    campaign.write_predictions("r", "cnn-gru", err, {"model_sha256": "ab", "model_kind": "cnn-gru"})
    run = campaign.read_run("r")
    np.testing.assert_array_equal(run.predictions["cnn-gru"], err)
    assert run.prediction_attrs["cnn-gru"]["model_kind"] == "cnn-gru"
    campaign.write_group("/calibration/c1", {"delta_a_mm": (np.ones((6, 3)), "mm"),
                                            "fit/residual_mm": (np.arange(4.0), "mm"),
                                            "names": (np.array(["a", "bb"]), "1")},
                         attrs={"method": "ik", "params": {"n": 42}})
    group = campaign.read_group("/calibration/c1")
    np.testing.assert_array_equal(group.datasets["delta_a_mm"], np.ones((6, 3)))
    assert group.units["fit/residual_mm"] == "mm"
    assert list(group.datasets["names"]) == ["a", "bb"]
    assert group.attrs == {"method": "ik", "params": {"n": 42}}
    with pytest.raises(CampaignError, match="must be"):
        campaign.write_group("/models/x", {"w": np.zeros(3)})
    with pytest.raises(CampaignError, match="no run"):
        campaign.write_predictions("nope", "m", err)


def _plain_walk(group, prefix=""):
    """Every object below ``group`` with plain h5py (``visititems`` does not follow external links)."""
    for key in group:
        obj = group[key]
        yield prefix + key, obj
        if isinstance(obj, h5py.Group):
            yield from _plain_walk(obj, prefix + key + "/")


def test_every_dataset_has_a_unit_and_series_are_chunked(campaign, rng):
    campaign.write_run("r", targets=_table(rng), poses=_poses(rng))
    seen = []
    # default "auto": gzip + shuffle on integer, text, time and sigma series, the noisy floats unfiltered
    noisy = {"runs/r/targets/xyz_mm", "runs/r/poses/pose", "runs/r/poses/covariance",
             "runs/r/poses/expanded_uncertainty"}
    regular = {f"runs/r/targets/{name}" for name in ("frame", "time_s", "target_id", "sigma_mm")} | {
        f"runs/r/poses/{name}" for name in ("frame", "time_s", "flags")}
    with h5py.File(campaign.path, "r") as handle:
        for name, obj in _plain_walk(handle):  # plain h5py: the index's external links are followed
            if isinstance(obj, h5py.Dataset):
                seen.append(name)
                assert "unit" in obj.attrs, name
                assert obj.chunks is not None, name
                assert obj.compression in (None, "gzip"), name
                assert obj.shuffle == (obj.compression == "gzip"), name
                if name in noisy:
                    assert obj.compression is None, name
                if name in regular:
                    assert obj.compression == "gzip", name
        # plain h5py access: coordinates and ids readable without metro
        assert handle["runs/r/targets/xyz_mm"].shape[1] == 3
        assert handle["runs/r/targets/target_id"][0] == b"B1"
    assert "runs/r/poses/covariance" in seen


def test_unknown_schema_version_and_foreign_files_are_refused(tmp_path, campaign):
    with h5py.File(campaign.path, "a") as handle:
        handle.attrs["schema_version"] = 99
    with pytest.raises(CampaignError, match="unknown campaign schema_version 99"):
        campaign.run_names()
    before = _sha(campaign.path)
    with pytest.raises(CampaignError, match="schema_version"):
        campaign.write_run("r", truth=Trajectory([0.0], [[0.0] * 6]))
    assert _sha(campaign.path) == before
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(CampaignError, match="not an HDF5 campaign"):
        Campaign(junk).metadata()
    with pytest.raises(CampaignError, match="no such campaign"):
        Campaign(tmp_path / "missing.h5").run_names()


def test_wrong_unit_is_refused(campaign, rng):
    campaign.write_run("r", targets=_table(rng))
    with h5py.File(campaign.path, "a") as handle:
        handle["runs/r/targets/xyz_mm"].attrs["unit"] = "m"
    with pytest.raises(CampaignError, match=r"xyz_mm: unit 'm', expected 'mm'"):
        campaign.read_run("r")


def test_failed_write_leaves_the_campaign_byte_identical(campaign, rng):
    campaign.write_run("r", targets=_table(rng))
    folder = campaign.path.with_name("c.h5.d")
    files_before = {p: _sha(p) for p in folder.rglob("*") if p.is_file()}
    before = _sha(campaign.path)

    def boom():
        raise RuntimeError("interrupted")

    # the poses' file is written, then the provenance fails: nothing is committed
    with pytest.raises(RuntimeError):
        campaign.write_run("r", poses=_poses(rng), provenance=boom)
    assert _sha(campaign.path) == before
    assert {p: _sha(p) for p in folder.rglob("*") if p.is_file()} == files_before  # no temporary left
    # only the index, its run folder and the write-lock sidecar (docs/reliability.md)
    assert sorted(p.name for p in campaign.path.parent.iterdir()) == [".c.h5.lock", "c.h5", "c.h5.d"]
    assert campaign.read_run("r").poses is None


@pytest.mark.parametrize("compression", ["gzip", "none"])
def test_other_compressions_round_trip(tmp_path, rng, compression):
    camp = Campaign.create(tmp_path / "c.h5")
    writer = Campaign(camp.path, compression=compression)
    table = _table(rng)
    writer.write_run("r", targets=table)
    with h5py.File(camp.path, "r") as handle:
        dset = handle["runs/r/targets/xyz_mm"]
        assert dset.compression == (None if compression == "none" else compression)
        assert dset.chunks is not None
    np.testing.assert_array_equal(camp.read_run("r").targets.data["x_mm"], table.data["x_mm"])
    with pytest.raises(CampaignError, match="compression: expected one of auto, gzip, none"):
        Campaign(camp.path, compression="zstd")


def test_write_runs_in_one_step_equals_separate_writes(tmp_path):
    import h5py

    from metro.kinematics import Trajectory
    from metro.metrology import Campaign

    time_s = np.linspace(0.0, 1.0, 11)
    trajectories = {f"r{i}": Trajectory(time_s=time_s, poses=np.full((11, 6), float(i)))
                    for i in range(3)}
    one, separate = tmp_path / "one.h5", tmp_path / "separate.h5"
    for path in (one, separate):
        Campaign.create(path, {"campaign": "c"})
    Campaign(one).write_runs([{"name": n, "commands": t, "attrs": {"k": n}}
                              for n, t in trajectories.items()])
    for n, t in trajectories.items():
        Campaign(separate).write_run(n, commands=t, attrs={"k": n})
    a, b = Campaign(one), Campaign(separate)
    assert a.run_names() == b.run_names() == sorted(trajectories)
    for n in trajectories:
        np.testing.assert_array_equal(a.read_run(n).commands.poses, b.read_run(n).commands.poses)
    with h5py.File(one) as h5:
        assert h5["runs/r2"].attrs["k"] == "r2"


@pytest.mark.parametrize("compression", ["auto", "gzip", "none"])
def test_constant_series_are_stored_as_fill_values(tmp_path, rng, compression):
    """One value everywhere (no exported sigmas, one sigma for all) costs no chunk, reads back exactly."""
    n_frames, ids = 2000, ["B1", "B2", "B3", "P1", "P2", "P3"]
    xyz = rng.normal(size=(n_frames, len(ids), 3)) * 100.0
    frames, time_s = np.arange(n_frames), np.arange(n_frames) * 0.01
    without = TargetTable.from_arrays(frames, time_s, ids, xyz)  # sigmas: NaN everywhere
    uniform = TargetTable.from_arrays(frames, time_s, ids, xyz,
                                      sigma_mm=np.full((n_frames, len(ids)), 0.02))
    mixed_zeros = np.zeros((n_frames, len(ids)))
    mixed_zeros[5, 2] = -0.0  # the same value, other bits: stored as is
    Campaign.create(tmp_path / "c.h5")
    store = Campaign(tmp_path / "c.h5", compression=compression)
    store.write_runs([{"name": "without", "targets": without}, {"name": "uniform", "targets": uniform}])
    store.write_group("/extra", {"zeros": (mixed_zeros, "mm"), "short": (np.full(100, 7.0), "mm")})
    with h5py.File(tmp_path / "c.h5", "r") as handle:
        for run, value in (("without", np.nan), ("uniform", 0.02)):
            dset = handle[f"runs/{run}/targets/sigma_mm"]
            assert dset.id.get_storage_size() == 0  # no chunk written
            assert dset.attrs["unit"] == "mm"
            np.testing.assert_array_equal(dset[...], np.full((n_frames * len(ids), 3), value))
        assert handle["runs/uniform/targets/xyz_mm"].id.get_storage_size() > 0
        zeros = handle["extra/zeros"]
        assert zeros.id.get_storage_size() > 0
        assert np.signbit(zeros[5, 2])
        assert not np.signbit(zeros[5, 1])
        assert handle["extra/short"].id.get_storage_size() > 0
    back = Campaign(tmp_path / "c.h5").read_run("uniform").targets
    np.testing.assert_array_equal(back.data["sigma_x_mm"].to_numpy(), 0.02)
    assert np.isnan(Campaign(tmp_path / "c.h5").read_run("without").targets.data["sigma_y_mm"]).all()
