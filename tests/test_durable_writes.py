"""Outputs are durable (fsync before and after the rename), and ``pose_run`` keeps a run's poses
unless asked to replace them, for every caller (issue #13, docs/reliability.md)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

from metro import core, kinematics, metrology, workflows

REPO = Path(__file__).resolve().parent.parent


def _record_calls(monkeypatch) -> list[tuple[str, str]]:
    """Record os.fsync (with the path of its descriptor) and os.replace, in order, letting them run."""
    calls: list[tuple[str, str]] = []
    fsync, replace = os.fsync, os.replace

    def recorded_fsync(fd):
        calls.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        return fsync(fd)

    def recorded_replace(src, dst):
        calls.append(("replace", f"{src} -> {dst}"))
        return replace(src, dst)

    monkeypatch.setattr(os, "fsync", recorded_fsync)
    monkeypatch.setattr(os, "replace", recorded_replace)
    return calls


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names descriptors through /proc")
def test_an_output_is_written_then_fsynced_then_renamed_then_its_folder_fsynced(tmp_path, monkeypatch):
    calls = _record_calls(monkeypatch)
    target = tmp_path / "out.csv"
    with core.atomic_path(target) as tmp:
        tmp.write_text("x_mm\n1.0\n", encoding="utf-8")
        assert calls == []  # nothing synced or renamed while the body writes
    assert calls == [("fsync", str(tmp)), ("replace", f"{tmp} -> {target}"), ("fsync", str(tmp_path))]
    assert target.read_text(encoding="utf-8") == "x_mm\n1.0\n"


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names descriptors through /proc")
def test_a_folder_of_outputs_syncs_its_file_system_once_before_and_each_folder_after(tmp_path, monkeypatch):
    """Where libc has syncfs (Linux), the staged files are flushed by one call, not one per file."""
    if core._atomic._SYNCFS is None:
        pytest.skip("no syncfs on this platform (the per-file flush is tested below)")
    calls = _record_calls(monkeypatch)
    syncfs = core._atomic._SYNCFS

    def recorded_syncfs(fd):
        calls.append(("syncfs", os.readlink(f"/proc/self/fd/{fd}")))
        return syncfs(fd)

    monkeypatch.setattr(core._atomic, "_SYNCFS", recorded_syncfs)
    out = tmp_path / "report"
    with core.atomic_directory(out) as staging:
        (staging / "report.html").write_text("<html/>", encoding="utf-8")
        (staging / "figures").mkdir()
        (staging / "figures" / "a.png").write_bytes(b"png")
        with core.atomic_path(staging / "figures" / "b.png") as tmp:  # staged: renamed only
            tmp.write_bytes(b"png")
    kinds = [kind for kind, _ in calls]
    assert kinds == ["replace", "syncfs", "replace", "replace", "replace", "fsync", "fsync", "fsync"]
    assert calls[1][1].startswith(str(tmp_path / ".report."))  # the staging folder's file system
    assert [p for _, p in calls[5:]] == [str(out / "figures"), str(out), str(tmp_path)]
    assert (out / "figures" / "a.png").read_bytes() == b"png"
    assert (out / "figures" / "b.png").read_bytes() == b"png"


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names descriptors through /proc")
def test_a_folder_of_outputs_syncs_each_file_before_and_each_folder_after(tmp_path, monkeypatch):
    """Without syncfs, each staged file is flushed before the renames."""
    monkeypatch.setattr(core._atomic, "_SYNCFS", None)
    calls = _record_calls(monkeypatch)
    out = tmp_path / "report"
    with core.atomic_directory(out) as staging:
        (staging / "report.html").write_text("<html/>", encoding="utf-8")
        (staging / "figures").mkdir()
        (staging / "figures" / "a.png").write_bytes(b"png")
    kinds = [kind for kind, _ in calls]
    assert kinds == ["fsync", "fsync", "replace", "replace", "fsync", "fsync", "fsync"]
    synced_before = {Path(p).name for _, p in calls[:2]}
    assert synced_before == {"report.html", "a.png"}
    assert [p for _, p in calls[4:]] == [str(out / "figures"), str(out), str(tmp_path)]
    assert (out / "figures" / "a.png").read_bytes() == b"png"


def test_a_failed_write_is_neither_synced_nor_renamed(tmp_path, monkeypatch):
    calls = _record_calls(monkeypatch)

    def fail_half_way():
        with core.atomic_path(tmp_path / "out.csv") as tmp:
            tmp.write_text("half", encoding="utf-8")
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError):
        fail_half_way()
    assert calls == []
    assert list(tmp_path.iterdir()) == []


def test_the_campaign_write_goes_through_the_synced_commit(tmp_path, monkeypatch):
    calls = _record_calls(monkeypatch)
    campaign = tmp_path / "c.h5"
    metrology.Campaign.create(campaign, {"operator": "pytest"})
    renamed = [i for i, (kind, _) in enumerate(calls) if kind == "replace" and _.endswith(f"-> {campaign}")]
    assert len(renamed) == 1
    i = renamed[0]
    source = calls[i][1].split(" -> ")[0]
    assert calls[i - 1] == ("fsync", source)
    assert calls[i + 1] == ("fsync", str(tmp_path))


# ------------------------------------------------------------------ pose_run keeps poses
def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def posed(tmp_path_factory):
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.circle_trajectory("xy", 20.0, 1.0, cycles=1, samples_per_cycle=40, center=robot)
    folder = tmp_path_factory.mktemp("posed")
    paths = metrology.write_simulated_run(kinematics.simulate(robot, trajectory, seed=5), folder / "sim",
                                          formats=["points"])
    campaign = folder / "c.h5"
    workflows.ingest_run(campaign, [paths["points"]], "r1",
                         files=workflows.RunFiles(commands=paths["commands"], layout=paths["layout"]))
    workflows.pose_run(campaign, "r1")
    return campaign


def test_pose_run_keeps_existing_poses_unless_replace(posed, tmp_path):
    campaign = tmp_path / "c.h5"
    metrology.Campaign(posed).copy_to(campaign)  # the index and its run files
    before = _sha(campaign)
    with pytest.raises(workflows.PosesExistError, match=r"run 'r1' already has poses$") as caught:
        workflows.pose_run(campaign, "r1", uncertainty="none")
    assert isinstance(caught.value, metrology.CampaignError)  # a domain error the CLI shows in one line
    assert "--" not in str(caught.value)  # the lab's words; the command line adds its option
    assert _sha(campaign) == before
    result = workflows.pose_run(campaign, "r1", uncertainty="none", replace=True)
    assert result.poses.summary()["uncertainty_method"] == "none"
    assert metrology.Campaign(campaign).read_run("r1").poses is not None


# ------------------------------------------------------ body-pose runs in a campaign manifest
def _body_manifest(folder: Path, platform_body: str, base_body: str) -> Path:
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.circle_trajectory("xy", 20.0, 1.0, cycles=1, samples_per_cycle=40, center=robot)
    paths = metrology.write_simulated_run(kinematics.simulate(robot, trajectory, seed=8), folder / "sim",
                                          formats=["qualisys-6d-tsv"])
    manifest = folder / "campaign.toml"
    manifest.write_text(f"""
[campaign]
name = "bodies"

[plan]
steps = ["ingest", "pose"]

[[runs]]
name = "b1"
files = ["{paths['qualisys-6d-tsv']}"]
commands = "{paths['commands']}"
platform_body = "{platform_body}"
base_body = "{base_body}"
""", encoding="utf-8")
    return manifest


def test_a_manifest_run_of_instrument_body_poses_goes_through_the_ingest_workflow(tmp_path):
    from metro.batch import Manifest, format_summary, run_campaign

    manifest = _body_manifest(tmp_path, "platform", "base")
    assert Manifest.from_toml(manifest).runs[0].platform_body == "platform"
    result = run_campaign(manifest, tmp_path / "out")
    assert result.ok, format_summary(result)
    by_runner = metrology.Campaign(tmp_path / "out" / "campaign.h5").read_run("b1")
    run = Manifest.from_toml(manifest).runs[0]
    workflows.ingest_run(tmp_path / "by_hand.h5", [run.files[0]], "b1",
                         files=workflows.RunFiles(commands=run.commands),
                         bodies=workflows.BodyOptions("platform", "base"))
    by_hand = metrology.Campaign(tmp_path / "by_hand.h5").read_run("b1")
    assert by_runner.targets is None  # the instrument's poses, no targets fitted
    assert by_runner.attrs["pose_provenance"]["parameters"] == by_hand.attrs["pose_provenance"]["parameters"]
    np.testing.assert_array_equal(by_runner.poses.poses, by_hand.poses.poses)
    np.testing.assert_array_equal(by_runner.errors.error, by_hand.errors.error)
    np.testing.assert_array_equal(by_runner.poses.flags, by_hand.poses.flags)


def test_validate_refuses_an_unknown_body_as_run_fails_it(tmp_path):
    from click.testing import CliRunner

    from metro.batch import format_summary, run_campaign
    from metro.cli.main import metro

    manifest = _body_manifest(tmp_path, "platfrom", "base")
    checked = CliRunner().invoke(metro, ["campaign", "validate", str(manifest)])
    assert checked.exit_code == 1
    last = checked.output.strip().splitlines()[-1]
    assert last.startswith(f"Error: {manifest}: runs[0].platform_body (b1): ")
    assert last.endswith("no body 'platfrom'; the export holds 'base', 'platform'")
    result = run_campaign(manifest, tmp_path / "out")  # the run fails that run, for the same reason
    assert not result.ok
    reason = result.failed_runs[0].reason
    assert reason.startswith("ingest: "), format_summary(result)
    assert reason.endswith("no body 'platfrom'; the export holds 'base', 'platform'"), format_summary(result)
    bad_base = _body_manifest(tmp_path / "b", "platform", "bsae")
    checked = CliRunner().invoke(metro, ["campaign", "validate", str(bad_base)])
    assert checked.exit_code == 1
    assert "runs[0].base_body (b1)" in checked.output
