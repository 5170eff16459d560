"""Campaign write path (index layout): a replaced part's file is removed and closed, nothing leaks."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from metro.metrology import Campaign, PoseSeries, RunWrite, TargetTable

PROC_FD = Path("/proc/self/fd")


def _table(rng, n_frames=200):
    ids = ["B1", "B2", "B3", "P1", "P2"]
    xyz = rng.normal(size=(n_frames, len(ids), 3)) * 100.0
    return TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, ids, xyz)


def _poses(n=20, value=0.0):
    return PoseSeries(frame=np.arange(n), time_s=np.arange(n) * 0.01, poses=np.full((n, 6), value),
                      covariance=None, expanded_uncertainty=None, flags=np.zeros(n, int))


def _held() -> set[str]:
    return {os.path.realpath(PROC_FD / name) for name in os.listdir(PROC_FD)}


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.skipif(not PROC_FD.is_dir(), reason="needs /proc/self/fd")
def test_a_replaced_part_is_removed_the_others_untouched_and_nothing_held_open(tmp_path, rng):
    campaign = Campaign.create(tmp_path / "c.h5")
    campaign.write_run("r", targets=_table(rng), poses=_poses())
    folder = tmp_path / "c.h5.d" / "runs" / "r"
    (targets_file,) = folder.glob("targets.*.h5")
    (old_poses,) = folder.glob("poses.*.h5")
    targets_bytes = targets_file.read_bytes()
    index_inode = campaign.path.stat().st_ino
    campaign.write_run("r", poses=_poses(value=1.0))
    assert campaign.path.stat().st_ino != index_inode  # a new index was renamed into place
    assert not old_poses.exists()  # the replaced part's file is gone ...
    assert targets_file.read_bytes() == targets_bytes  # ... and the other part was not rewritten
    (new_poses,) = folder.glob("poses.*.h5")
    assert not {str(old_poses), str(new_poses), str(campaign.path)} & _held()
    run = campaign.read_run("r")
    assert run.targets is not None
    np.testing.assert_array_equal(run.poses.poses, np.ones((20, 6)))


@pytest.mark.skipif(not PROC_FD.is_dir(), reason="needs /proc/self/fd")
def test_failed_write_keeps_the_campaign_and_closes_its_files(tmp_path, rng):
    campaign = Campaign.create(tmp_path / "c.h5")
    campaign.write_run("r", targets=_table(rng))
    before = campaign.path.read_bytes()
    files = _files(tmp_path / "c.h5.d")
    inode = campaign.path.stat().st_ino

    def boom():
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError, match="interrupted"):
        campaign.write_run("r", poses=_poses(), provenance=boom)  # the poses' file staged, then the failure
    assert campaign.path.read_bytes() == before
    assert campaign.path.stat().st_ino == inode
    assert _files(tmp_path / "c.h5.d") == files  # the staged file removed
    assert not any(path.startswith(str(tmp_path)) for path in _held())


def test_a_part_computed_while_the_first_is_written_joins_its_run_in_one_commit(tmp_path, rng):
    """write_runs: a callable entry runs while the parts before it are written; one commit holds both."""
    campaign = Campaign.create(tmp_path / "c.h5")
    table = _table(rng)
    seen = []

    def poses():
        seen.append(campaign.run_names())  # nothing committed yet: the targets are still being staged
        return RunWrite(name="r", poses=_poses(), attrs={"pose_provenance": {"p": 1}})

    campaign.write_runs([RunWrite(name="r", targets=table, attrs={"a": 2}, replace=True), poses])
    assert seen == [[]]
    run = campaign.read_run("r")
    np.testing.assert_array_equal(run.targets.data["x_mm"].to_numpy(), table.data["x_mm"].to_numpy())
    np.testing.assert_array_equal(run.poses.poses, _poses().poses)
    assert {k: run.attrs[k] for k in ("a", "pose_provenance")} == {"a": 2, "pose_provenance": {"p": 1}}


@pytest.mark.skipif(not PROC_FD.is_dir(), reason="needs /proc/self/fd")
def test_a_failing_part_computed_while_the_first_is_written_leaves_the_campaign_as_it_was(tmp_path, rng):
    campaign = Campaign.create(tmp_path / "c.h5")
    campaign.write_run("r", targets=_table(rng))
    before = campaign.path.read_bytes()
    files = _files(tmp_path / "c.h5.d")

    def poses():
        raise RuntimeError("no valid frame")

    with pytest.raises(RuntimeError, match="no valid frame"):
        campaign.write_runs([RunWrite(name="r2", targets=_table(rng), replace=True), poses])
    assert campaign.path.read_bytes() == before
    assert _files(tmp_path / "c.h5.d") == files  # the targets written meanwhile removed
    assert not any(path.startswith(str(tmp_path)) for path in _held())
