"""Ctrl-C (SIGINT) sent to real metro processes at several points: exit 130, one honest line,
the campaign byte-identical or holding the completed run (issue #13, docs/reliability.md)."""

from __future__ import annotations

import hashlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from metro import kinematics, metrology, workflows

REPO = Path(__file__).resolve().parent.parent
METRO = [sys.executable, "-c", "import sys; sys.argv[0] = 'metro'; from metro.cli.main import main; main()"]


def sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A posed campaign (run r0, 200 frames) and a larger points export (20,000 frames)."""
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.circle_trajectory("xy", 20.0, 1.0, cycles=2, samples_per_cycle=100, center=robot)
    out = tmp_path_factory.mktemp("interrupts")
    paths = metrology.write_simulated_run(kinematics.simulate(robot, trajectory, seed=3), out / "small",
                                          formats=["points"])
    workflows.ingest_run(out / "c.h5", [paths["points"]], "r0",
                         files=workflows.RunFiles(commands=paths["commands"], layout=paths["layout"]))
    workflows.pose_run(out / "c.h5", "r0")
    arrays = metrology.read_targets(paths["points"]).as_arrays()
    reps = 100
    frame = np.arange(len(arrays.frame) * reps)
    big = metrology.TargetTable.from_arrays(frame, frame * 0.01, arrays_ids(paths["points"]),
                                            np.tile(arrays.xyz_mm, (reps, 1, 1)))
    metrology.write_points_csv(big, out / "big.csv")
    return {"dir": out, "layout": Path(paths["layout"]), "big": out / "big.csv"}


def arrays_ids(path) -> list[str]:
    return list(metrology.read_targets(path).target_ids)


@pytest.fixture
def work(data, tmp_path):
    campaign = tmp_path / "c.h5"
    metrology.Campaign(data["dir"] / "c.h5").copy_to(campaign)  # the index and its run files
    return campaign


def _opened(pid: int, name: str) -> bool:
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
        return any(os.path.realpath(f"/proc/{pid}/fd/{fd}").endswith(name) for fd in fds)
    except OSError:
        return False


def interrupt(args, folder: Path, when: str, campaign: Path | None = None, delay_s: float = 0.0):
    """Start ``metro ARGS``, send SIGINT at point ``when``; return (rc, stdout, stderr).

    Points: ``open:NAME`` (the process has NAME open: parsing or reading), ``tmp`` (a
    temporary output exists: the write is in progress), ``committed`` (the campaign was
    just replaced: the run is stored, the process not yet finished).
    """
    inode = campaign.stat().st_ino if campaign is not None and campaign.exists() else None
    proc = subprocess.Popen([*METRO, *map(str, args)], cwd=folder, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"})
    deadline = time.monotonic() + 240
    while proc.poll() is None and time.monotonic() < deadline:
        if when.startswith("open:") and _opened(proc.pid, when[5:]):
            break
        if when == "tmp" and any(folder.rglob(".*.tmp")):  # the index's or a run file's (CAMPAIGN.d/)
            break
        if when == "committed" and campaign.exists() and campaign.stat().st_ino != inode:
            break
        time.sleep(0.0005)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


# periodic progress: "ingest: 5 s, reading ...", "report: 1/2 page(s), 5 s, running"
PROGRESS = re.compile(r"\w+: (\d+/\d+ \S+, )?\d+ s, ")


def check_unchanged_or_stored(rc, err, campaign, before, run):
    assert rc == 130, err
    # besides the periodic progress lines of a long step, exactly the one line
    lines = [line for line in err.strip().splitlines() if not PROGRESS.match(line)]
    assert len(lines) == 1, err
    if lines[0] == f"interrupted; {campaign.name} unchanged":
        assert sha(campaign) == before
    else:
        assert lines[0] == f"interrupted after run {run!r} was stored in {campaign.name}"
        assert run in metrology.Campaign(campaign).run_names()
    assert not list(campaign.parent.rglob(".*.tmp"))  # nothing half-written left behind (run files too)
    return lines[0]


@pytest.mark.parametrize("when", ["open:big.csv", "tmp"])
def test_sigint_during_ingest_leaves_the_campaign_unchanged(data, work, when):
    before = sha(work)
    args = ["ingest", data["big"], "-o", work.name, "--run", "r1", "--layout", data["layout"]]
    rc, _, err = interrupt(args, work.parent, when, work)
    line = check_unchanged_or_stored(rc, err, work, before, "r1")
    assert line.endswith("unchanged")


def test_sigint_right_after_ingest_stored_the_run_says_so(data, work):
    small = data["dir"] / "small" / "targets_points.csv"
    rc, _, err = interrupt(["ingest", small, "-o", work.name, "--run", "r1", "--layout", data["layout"]],
                           work.parent, "committed", work)
    if rc == 0:
        pytest.skip("the process ended before the signal arrived")  # rare: the point is a few ms wide
    line = check_unchanged_or_stored(rc, err, work, "", "r1")
    assert line == "interrupted after run 'r1' was stored in c.h5"
    assert metrology.Campaign(work).read_run("r1").targets is not None


@pytest.mark.parametrize("when", [pytest.param("open:c.h5", marks=pytest.mark.slow), "tmp"])
def test_sigint_during_pose(data, work, when):
    # the run to pose is ingested in this process (what `metro ingest` calls); only the pose is interrupted
    workflows.ingest_run(work, [data["big"]], "big", files=workflows.RunFiles(layout=data["layout"]))
    before = sha(work)
    rc, _, err = interrupt(["pose", work.name, "--run", "big"], work.parent, when, work)
    check_unchanged_or_stored(rc, err, work, before, "big")


def test_sigint_during_train_writes_no_model(data, work):
    before = sha(work)
    args = ["train", work.name, "--runs", "r0", "-o", "model.pt", "--epochs", "100000",
            "--no-progress"]
    rc, _, err = interrupt(args, work.parent, "open:c.h5", work, delay_s=1.0)
    assert rc == 130, err
    # besides the training rule said before the epochs ("train: residual network: kept only if ..."),
    # exactly the one line
    lines = [line for line in err.strip().splitlines() if not line.startswith("train: residual network:")]
    assert lines == ["interrupted; model.pt unchanged"]
    assert not (work.parent / "model.pt").exists()
    assert sha(work) == before
    assert not list(work.parent.glob(".*.tmp"))


@pytest.mark.parametrize("when", [pytest.param("open:c.h5", marks=pytest.mark.slow), "tmp"])
def test_sigint_during_report_writes_no_report(data, work, when):
    before = sha(work)
    rc, _, err = interrupt(["report", work.name, "-o", "rep", "--format", "pdf"], work.parent, when, work)
    assert rc == 130, err
    # besides the periodic progress lines ("report: 1/2 page(s), 5 s"), exactly the one line
    lines = [line for line in err.strip().splitlines() if not re.match(r"report: \d+/\d+ ", line)]
    assert lines == ["interrupted; rep unchanged"]
    assert not list(work.parent.glob("rep*"))
    assert not list(work.parent.glob(".*.tmp"))
    assert sha(work) == before
