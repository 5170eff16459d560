"""The index layout of the campaign store (schema_version 2), as a user and plain h5py see it.

Plain-h5py reading through the index's external links (units included); ``metro campaign
pack`` round trip equal on ``metro export``; a single-file campaign read as is, refused for
writes and upgraded; ``metro campaign check`` on a changed run file; a lock left by a killed
process; concurrent ingests from several processes; one open of the campaign per command.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from metro import metrology
from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent
EXPORTS = REPO / "sample_data" / "exports"
ROBOT = REPO / "sample_data" / "robots" / "lab_hexapod.toml"
INGEST = ["--commands", EXPORTS / "commands.csv", "--layout", EXPORTS / "layout.toml", "--robot", ROBOT]
ENV = {**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"}


def invoke(*args, code: int = 0) -> str:
    result = CliRunner().invoke(metro, [str(a) for a in args])
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    return result.output


def plain_walk(group, prefix=""):
    """Every object below ``group`` with plain h5py (``visititems`` stops at external links)."""
    for key in group:
        obj = group[key]
        yield prefix + key, obj
        if isinstance(obj, h5py.Group):
            yield from plain_walk(obj, prefix + key + "/")


@pytest.fixture(scope="module")
def posed(tmp_path_factory) -> Path:
    """A campaign with one run ingested with commands and posed (the sample export)."""
    path = tmp_path_factory.mktemp("index") / "campaign.h5"
    invoke("ingest", EXPORTS / "targets_points.csv", "-o", path, "--run", "r1", *INGEST, "--pose")
    return path


def _exports(campaign: Path, folder: Path) -> dict[str, bytes]:
    folder.mkdir()
    out = {}
    for what in ("targets", "poses", "errors"):
        target = folder / f"{what}.csv"
        invoke("export", campaign, "--run", "r1", "--what", what, "-o", target)
        out[what] = target.read_bytes()
    return out


def test_plain_h5py_reaches_every_run_dataset_with_its_unit(posed):
    store = metrology.Campaign(posed)
    run = store.read_run("r1")
    assert store.schema_version == 2
    assert (posed.parent / "campaign.h5.d").is_dir()
    with h5py.File(posed, "r") as handle:
        assert handle.attrs["schema_version"] == 2
        datasets = {name: obj for name, obj in plain_walk(handle) if isinstance(obj, h5py.Dataset)}
        for name, dset in datasets.items():
            assert "unit" in dset.attrs, name
        # the parts live in their own files, reached through the index's external links
        link = handle["runs/r1"].get("targets", getlink=True)
        assert isinstance(link, h5py.ExternalLink)
        assert link.filename.startswith("campaign.h5.d/runs/r1/")
        np.testing.assert_array_equal(handle["runs/r1/poses/pose"][...], run.poses.poses)
        np.testing.assert_array_equal(handle["runs/r1/targets/xyz_mm"][:, 0], run.targets.data["x_mm"])
        assert handle["runs/r1/poses/pose"].attrs["unit"] == "mm,mm,mm,deg,deg,deg"
        assert handle["runs/r1/targets/xyz_mm"].attrs["unit"] == "mm"
        assert handle["runs/r1/commands/time_s"].attrs["unit"] == "s"
    parts = {name.split("/")[2] for name in datasets if name.startswith("runs/r1/")}
    assert parts == {"targets", "poses", "commands", "errors"}


def test_pack_round_trip_is_equal_on_export(posed, tmp_path):
    packed = tmp_path / "archive.h5"
    output = invoke("campaign", "pack", posed, packed)
    assert "1 run(s) in one file" in output
    with h5py.File(packed, "r") as handle:  # self-contained: no external link left
        assert handle.attrs["schema_version"] == 1
        assert all(not isinstance(handle["runs/r1"].get(k, getlink=True), h5py.ExternalLink)
                   for k in handle["runs/r1"])
    assert _exports(posed, tmp_path / "a") == _exports(packed, tmp_path / "b")
    invoke("campaign", "pack", posed, packed, code=1)  # an existing file is never replaced


def test_single_file_campaign_is_read_refused_for_writes_and_upgraded(posed, tmp_path):
    old = tmp_path / "old.h5"
    metrology.pack_campaign(posed, old)  # the single-file layout (schema_version 1)
    before = _exports(old, tmp_path / "before")
    assert invoke("info", old).startswith(f"{old}: metro-campaign v1")
    refused = invoke("annotate", old, "--operator", "Someone", code=1)
    assert "single-file campaign (schema_version 1)" in refused
    assert "metro campaign upgrade" in refused
    output = invoke("campaign", "upgrade", old)
    assert "compared with the original: equal" in output
    assert metrology.Campaign(old).schema_version == 2
    assert _exports(old, tmp_path / "after") == before
    assert "0 mismatch(es)" in invoke("campaign", "check", old)
    invoke("annotate", old, "--operator", "Someone")  # now writable
    assert metrology.Campaign(old).metadata()["operator"] == "Someone"
    again = invoke("campaign", "upgrade", old, code=1)
    assert "already in the index layout" in again


def test_check_names_the_changed_run_file(posed, tmp_path):
    mine = metrology.Campaign(posed).copy_to(tmp_path / "c.h5")
    assert "0 mismatch(es)" in invoke("campaign", "check", mine.path)
    with h5py.File(mine.path, "a") as handle:  # an edit behind metro's back, through the link
        handle["runs/r1/poses/pose"][0, 0] += 1.0
    result = CliRunner().invoke(metro, ["campaign", "check", str(mine.path)])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    named = f"{mine.path}: run 'r1' poses: c.h5.d/runs/r1/poses."
    assert any(line.startswith(named) and "SHA-256 differs" in line for line in lines), result.output
    assert lines[-1] == "Error: 1 run file(s) differ from what the index recorded"


def test_a_lock_left_by_a_killed_process_does_not_block_the_next_write(posed, tmp_path):
    mine = metrology.Campaign(posed).copy_to(tmp_path / "c.h5")
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import time
        from metro.metrology import campaign_write_lock
        with campaign_write_lock({str(mine.path)!r}):
            print("held", flush=True)
            time.sleep(600)
        """)], env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        metrology.set_wait_policy(wait=False)
        with pytest.raises(metrology.CampaignBusyError, match=rf"pid {holder.pid}\b"):
            mine.update_metadata({"operator": "blocked"})
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait(30)
        lock_file = tmp_path / ".c.h5.lock"
        assert lock_file.read_text().startswith(f"{holder.pid}@")  # the killed holder's pid stays written
        mine.update_metadata({"operator": "after the kill"})  # no wait: the kernel released the lock
    finally:
        metrology.set_wait_policy(wait=True)
        holder.kill()
        holder.wait(30)
    assert metrology.Campaign(mine.path).metadata()["operator"] == "after the kill"


def test_eight_runs_from_four_processes_at_once_are_all_stored(tmp_path):
    campaign = tmp_path / "c.h5"
    invoke("ingest", EXPORTS / "targets_points.csv", "-o", campaign, "--run", "first", *INGEST)
    script = textwrap.dedent("""
        import sys
        from metro import workflows
        campaign, points, commands, layout, robot, *runs = sys.argv[1:]
        for run in runs:
            workflows.ingest_run(campaign, points, run,
                                 files=workflows.RunFiles(commands=commands, layout=layout, robot=robot))
        """)
    inputs = [str(p) for p in (campaign, EXPORTS / "targets_points.csv", EXPORTS / "commands.csv",
                               EXPORTS / "layout.toml", ROBOT)]
    workers = [subprocess.Popen([sys.executable, "-c", script, *inputs, f"w{i}a", f"w{i}b"], env=ENV,
                                stderr=subprocess.PIPE, text=True) for i in range(4)]
    errors = [w.communicate(timeout=300)[1] for w in workers]
    assert [w.returncode for w in workers] == [0] * 4, errors
    store = metrology.Campaign(campaign)
    expected = sorted(["first", *(f"w{i}{s}" for i in range(4) for s in "ab")])
    assert store.run_names() == expected
    reference = store.read_run("first").targets.data
    for name in expected:
        assert store.run_parts(name) == ["targets", "commands"]
        np.testing.assert_array_equal(store.read_run(name).targets.data["x_mm"], reference["x_mm"])
    result = metrology.check_campaign(campaign)
    assert result.ok
    assert result.files == 18
    assert result.leftovers == ()


def test_a_command_opens_the_campaign_once(tmp_path, monkeypatch):
    campaign = tmp_path / "c.h5"
    invoke("ingest", EXPORTS / "targets_points.csv", "-o", campaign, "--run", "r0", *INGEST)
    real = h5py.File
    opened: list[tuple[str, str]] = []

    def counting(name, mode="r", *args, **kwargs):
        opened.append((os.path.realpath(os.fspath(name)), mode))
        return real(name, mode, *args, **kwargs)

    monkeypatch.setattr(h5py, "File", counting)
    index = os.path.realpath(campaign)
    for command in (["ingest", EXPORTS / "targets_points.csv", "-o", campaign, "--run", "r1", *INGEST],
                    ["pose", campaign, "--run", "r1"],
                    ["annotate", campaign, "--operator", "A. Tester"],
                    ["info", campaign]):                     # summary and refinement history
        opened.clear()
        invoke(*command)
        reads = [path for path, mode in opened if mode == "r"]
        # the index is read once; each run file written once (a new name each), nothing opened twice
        assert reads.count(index) == 1, (command[0], opened)
        assert len(opened) == len(set(opened)), (command[0], opened)
        assert all(mode in ("r", "w") for _, mode in opened), opened
    assert metrology.Campaign(campaign).read_run("r1").poses is not None


def test_a_replaced_part_leaves_no_file_behind(posed, tmp_path):
    mine = metrology.Campaign(posed).copy_to(tmp_path / "c.h5")
    folder = tmp_path / "c.h5.d" / "runs" / "r1"
    before = sorted(p.name for p in folder.iterdir())
    invoke("pose", mine.path, "--run", "r1", "--replace")
    after = sorted(p.name for p in folder.iterdir())
    assert len(after) == len(before)  # the new poses and errors files replaced the old ones
    assert [n for n in after if n.startswith("targets.")] == [n for n in before if n.startswith("targets.")]
    assert {n for n in after if n.startswith("poses.")} != {n for n in before if n.startswith("poses.")}
    assert metrology.check_campaign(mine.path).ok


@pytest.mark.slow
def test_dask_workers_write_the_demo_campaigns_runs(tmp_path):
    distributed = pytest.importorskip("distributed")
    from metro import batch

    manifest = REPO / "sample_data" / "campaign" / "campaign.toml"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster.scheduler_address) as client:
        workers = set(client.run(os.getpid).values())
        result = batch.run_campaign(manifest, tmp_path / "dask",
                                    executor=batch.DaskExecutor(scheduler=cluster.scheduler_address))
    assert result.ok, batch.format_summary(result)
    assert len(workers) == 2
    assert os.getpid() not in workers
    store = metrology.Campaign(tmp_path / "dask" / "campaign.h5")
    model = store._model()
    writers = set()
    for path, relative in model.links.items():
        if path.endswith("/targets"):
            with h5py.File(store.path.parent / relative, "r") as handle:
                writers.add(int(str(handle.attrs["written_by"]).rpartition(":")[2]))
    assert writers
    assert writers <= workers
    assert metrology.check_campaign(store.path).ok


def test_annotating_a_run_writes_the_index_only(posed, tmp_path):
    mine = metrology.Campaign(posed).copy_to(tmp_path / "c.h5")
    folder = tmp_path / "c.h5.d"
    files = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    mine.update_run_attrs("r1", {"operator_note": "re-measured after warm-up"})
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == files
    attrs = metrology.Campaign(mine.path).read_run("r1", parts=()).attrs
    assert attrs["operator_note"] == "re-measured after warm-up"
    with pytest.raises(metrology.CampaignError, match="no run 'nope'"):
        mine.update_run_attrs("nope", {"x": 1})


def test_upgrade_of_a_file_that_is_no_campaign_leaves_nothing_beside_it(tmp_path):
    stray = tmp_path / "notes.txt"
    stray.write_text("not a campaign\n", encoding="utf-8")
    done = CliRunner().invoke(metro, ["campaign", "upgrade", str(stray)])
    assert done.exit_code == 1
    assert "notes.txt: not an HDF5 campaign file" in done.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]  # no lock sidecar, no run folder


def test_an_index_copied_without_its_folder_says_what_is_missing(posed, tmp_path):
    """Copying campaign.h5 alone: each command names the missing .d folder in one line (not a KeyError)."""
    import shutil

    alone = tmp_path / "campaign.h5"
    shutil.copy2(posed, alone)
    expected = (f"Error: {alone}: its run data folder campaign.h5.d/ is missing: a campaign is this index "
                "file and that folder beside it (copy both, or make one self-contained file with metro "
                "campaign pack)")
    for args in (["info", alone], ["campaign", "check", alone],
                 ["export", alone, "--run", "r1", "--what", "poses", "-o", tmp_path / "poses.csv"]):
        assert invoke(*args, code=1).strip().splitlines() == [expected]
    assert not (tmp_path / "poses.csv").exists()
