"""``ingest_run(pose=...)`` / ``metro ingest --pose``: the poses in the same write as the ingest.

The campaign must hold what ``ingest`` followed by ``pose`` gives (every dataset of
the poses and errors bit for bit, the same provenance apart from the clock), and a
failure of the pose step must leave no file behind and an existing campaign untouched.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from metro import metrology, workflows
from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent
EXPORTS = REPO / "sample_data" / "exports"
POINTS = str(EXPORTS / "targets_points.csv")
ROBOT = REPO / "sample_data" / "robots" / "lab_hexapod.toml"
FILES = workflows.RunFiles(layout=EXPORTS / "layout.toml", robot=ROBOT, commands=EXPORTS / "commands.csv")
INPUTS = {"files": FILES}


def _datasets(path: Path, group: str) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as handle:
        handle[group].visititems(lambda name, item: out.__setitem__(name, item[()])
                                 if isinstance(item, h5py.Dataset) else None)
    return out


def _pose_parameters(path: Path) -> dict:
    store = metrology.Campaign(path)
    provenance = store.read_run("r1", parts=()).attrs["pose_provenance"]
    return {k: v for k, v in provenance.items() if k != "created_utc"}


@pytest.mark.parametrize("uncertainty", ["linear", "none"])
def test_one_step_stores_what_ingest_then_pose_stores(tmp_path, uncertainty):
    two, one = tmp_path / "two.h5", tmp_path / "one.h5"
    workflows.ingest_run(two, EXPORTS / "targets_points.csv", "r1", **INPUTS)
    separate = workflows.pose_run(two, "r1", uncertainty=uncertainty)
    result = workflows.ingest_run(one, EXPORTS / "targets_points.csv", "r1", **INPUTS,
                                  pose=metrology.PoseOptions(uncertainty=uncertainty))
    assert result.parts == ["targets", "commands", "poses", "errors"]
    np.testing.assert_array_equal(result.pose.poses.poses, separate.poses.poses)
    for group in ("runs/r1/targets", "runs/r1/poses", "runs/r1/errors", "runs/r1/commands"):
        mine, reference = _datasets(one, group), _datasets(two, group)
        assert mine.keys() == reference.keys()
        for name in reference:
            np.testing.assert_array_equal(mine[name], reference[name], err_msg=f"{group}/{name}")
    assert _pose_parameters(one) == _pose_parameters(two)


def test_pose_failure_writes_nothing_and_keeps_an_existing_campaign(tmp_path):
    fresh = tmp_path / "fresh.h5"
    with pytest.raises(metrology.MetrologyError, match="no --base-targets/--platform-targets given"):
        workflows.ingest_run(fresh, POINTS, "r1", pose=metrology.PoseOptions())
    assert not fresh.exists()
    existing = tmp_path / "existing.h5"
    workflows.ingest_run(existing, EXPORTS / "targets_points.csv", "r0", **INPUTS)
    before = hashlib.sha256(existing.read_bytes()).hexdigest()
    options = metrology.PoseOptions(base_ids=("B1", "B2", "B3", "B4"), platform_ids=("P1", "P2", "X9"))
    with pytest.raises(metrology.MetrologyError):
        workflows.ingest_run(existing, EXPORTS / "targets_points.csv", "r1", pose=options)
    assert hashlib.sha256(existing.read_bytes()).hexdigest() == before
    with pytest.raises(metrology.MetrologyError, match="align"):
        workflows.ingest_run(existing, EXPORTS / "targets_points.csv", "r1",
                             pose=metrology.PoseOptions(align="sideways"))
    assert hashlib.sha256(existing.read_bytes()).hexdigest() == before


def test_cli_ingest_with_pose_prints_what_pose_prints(tmp_path):
    runner = CliRunner()

    def run(*args):
        result = runner.invoke(metro, [str(a) for a in args])
        assert result.exit_code == 0, result.output
        return result.output

    common = ["--run", "r1", "--layout", str(FILES.layout), "--robot", str(ROBOT), "--commands",
              str(FILES.commands)]
    two, one = tmp_path / "two.h5", tmp_path / "one.h5"
    run("ingest", POINTS, "-o", two, *common)
    posed = run("pose", two, "--run", "r1")
    both = run("ingest", POINTS, "-o", one, *common, "--pose")
    assert "stored targets, commands, poses, errors" in both
    pose_lines = [line.replace(str(two), "CAMPAIGN") for line in posed.splitlines()]
    assert [line.replace(str(one), "CAMPAIGN") for line in both.splitlines()][-len(pose_lines):] == pose_lines
    exported = {}
    for name, path in (("one", one), ("two", two)):
        out = tmp_path / f"{name}.csv"
        run("export", path, "--run", "r1", "--what", "poses", "-o", out)
        exported[name] = out.read_bytes()
    assert exported["one"] == exported["two"]


def test_cli_pose_options_without_pose_are_a_usage_error(tmp_path):
    result = CliRunner().invoke(metro, ["ingest", POINTS, "-o", str(tmp_path / "c.h5"), "--run", "r1",
                                        "--uncertainty", "mc", "--seed", "3"])
    assert result.exit_code == 2
    assert "--uncertainty, --seed: pose option(s) apply with --pose only" in result.output
    assert not (tmp_path / "c.h5").exists()


def test_cli_output_cut_by_a_closed_pipe_ends_quietly(tmp_path):
    """``metro info C.h5 | head -1``: no 'Broken pipe' error, no traceback (status 141, like cat).

    The closed pipe is simulated: the command's output call raises BrokenPipeError, as
    a write to a pipe whose reader has gone does.
    """
    import subprocess
    import sys

    campaign = tmp_path / "c.h5"
    workflows.ingest_run(campaign, POINTS, "r1", **INPUTS)
    script = ("import sys, click, metro.cli.main\n"
              "def gone(*args, **kwargs):\n"
              "    raise BrokenPipeError(32, 'Broken pipe')\n"
              "click.echo = gone\n"
              f"sys.argv = ['metro', 'info', {str(campaign)!r}]\n"
              "metro.cli.main.main()\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO,
                            timeout=120)
    assert result.returncode == 141, result.stderr
    assert "Broken pipe" not in result.stderr
    assert "Traceback" not in result.stderr


def test_measure_then_store_is_the_ingest(tmp_path):
    """The pure half (what a campaign worker runs) and the writing half give ``ingest --pose``'s file."""
    import pickle

    measured = workflows.read_measurement(POINTS, "r1", **INPUTS)
    assert measured.pose is None
    assert list(tmp_path.iterdir()) == []  # nothing written
    posed = workflows.pose_measurement(measured, metrology.PoseOptions())
    posed = pickle.loads(pickle.dumps(posed))  # crosses a process boundary
    in_one = workflows.read_measurement(POINTS, "r1", **INPUTS, pose=metrology.PoseOptions())
    np.testing.assert_array_equal(posed.poses.poses, in_one.poses.poses)
    assert posed.provenance["sources"] == in_one.provenance["sources"]
    assert {s.get("role") for s in posed.provenance["sources"]} == {None, "commands", "layout", "robot"}
    reference = tmp_path / "ingest.h5"
    workflows.ingest_run(reference, POINTS, "r1", **INPUTS, pose=metrology.PoseOptions())
    stored = tmp_path / "stored.h5"
    metrology.Campaign.create(stored)
    workflows.store_measurements(stored, [posed])
    for group in ("runs/r1/targets", "runs/r1/poses", "runs/r1/errors", "runs/r1/commands"):
        mine, expected = _datasets(stored, group), _datasets(reference, group)
        assert mine.keys() == expected.keys()
        for name in expected:
            np.testing.assert_array_equal(mine[name], expected[name], err_msg=f"{group}/{name}")
    assert _pose_parameters(stored) == _pose_parameters(reference)
