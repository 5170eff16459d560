"""Nothing lost, ever (issue #13, docs/reliability.md): output guards, the campaign write
lock with real concurrent processes, modes and links, a full disk, stale temporaries."""

from __future__ import annotations

import errno
import hashlib
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from test_compensation_cli import campaign_file as calibration_campaign  # noqa: F401, F811 - a fixture

from metro import core, kinematics, metrology
from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent
METRO = [sys.executable, "-c", "import sys; from metro.cli.main import main; sys.argv[0] = 'metro'; main()"]


def sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def invoke(*args):
    return CliRunner().invoke(metro, [str(a) for a in args], catch_exceptions=False)


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"}


def start(*args) -> subprocess.Popen:
    return subprocess.Popen([*METRO, *[str(a) for a in args]], cwd=REPO, env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """A simulated circle run (200 frames) in the point-list format, with commands and layout."""
    robot = kinematics.StewartPlatform.from_toml(REPO / "sample_data" / "robots" / "lab_hexapod.toml")
    trajectory = kinematics.circle_trajectory("xy", 20.0, 1.0, cycles=2, samples_per_cycle=100, center=robot)
    result = kinematics.simulate(robot, trajectory, seed=3)
    out = tmp_path_factory.mktemp("sim")
    paths = metrology.write_simulated_run(result, out, formats=["points"])
    robot_path = out / "robot.toml"
    robot_path.write_text(robot.to_toml(), encoding="utf-8")
    return {**{k: Path(v) for k, v in paths.items()}, "robot": robot_path, "dir": out}


def ingest(sim, campaign, run, *more):
    return invoke("ingest", sim["points"], "-o", campaign, "--run", run, "--commands", sim["commands"],
                  "--layout", sim["layout"], *more)


@pytest.fixture
def campaign(sim, tmp_path):
    path = tmp_path / "c.h5"
    assert ingest(sim, path, "r1").exit_code == 0
    return path


# ----------------------------------------------------------------------------- 1. output onto input
@pytest.mark.parametrize("command", [
    lambda c, s: ["export", c, "--run", "r1", "--what", "poses", "-o", c],
    lambda c, s: ["export", c, "--run", "r1", "--what", "targets", "-o", c],
    lambda c, s: ["train", c, "--runs", "r1", "-o", c],
    lambda c, s: ["calibrate", c, "--runs", "r1", "--robot", s["robot"], "-o", c],
    lambda c, s: ["calibrate", c, "--runs", "r1", "--robot", s["robot"], "-o", s["robot"]],
    lambda c, s: ["report", c, "-o", c],
    lambda c, s: ["ingest", c, "-o", c, "--run", "again"],
    lambda c, s: ["ingest", s["points"], "-o", c, "--run", "r2", "--commands", c],
])
def test_no_command_writes_onto_one_of_its_inputs(sim, campaign, command):
    args = command(campaign, sim)
    before = {p: sha(p) for p in (campaign, sim["robot"], sim["points"])}
    result = invoke(*args)
    assert result.exit_code != 0
    assert "output is also an input of this command" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert {p: sha(p) for p in before} == before


def test_output_onto_input_through_a_symlink_is_refused(sim, campaign, tmp_path):
    link = tmp_path / "link.csv"
    link.symlink_to(campaign)
    before = sha(campaign)
    result = invoke("export", campaign, "--run", "r1", "--what", "targets", "-o", link)
    assert result.exit_code != 0
    assert "output is also an input" in result.output
    assert sha(campaign) == before


def test_predict_and_compensate_refuse_their_trajectory_as_output(sim, tmp_path):
    commands = tmp_path / "commands.csv"
    commands.write_bytes(sim["commands"].read_bytes())
    model = tmp_path / "model.pt"
    model.write_bytes(b"not read: the guard comes first")
    before = sha(commands)
    for args in (["predict", model, "--trajectory", commands, "-o", commands],
                 ["predict", model, "--trajectory", commands, "-o", model],
                 ["compensate", model, "--trajectory", commands, "--method", "dual-loop", "-o", commands]):
        result = invoke(*args)
        assert result.exit_code != 0
        assert "output is also an input" in result.output, result.output
    assert sha(commands) == before


def test_a_campaign_must_have_an_hdf5_name(sim, tmp_path):
    result = ingest(sim, tmp_path / "out.csv", "r1")
    assert result.exit_code == 2
    assert "a campaign is an HDF5 file" in result.output
    assert not (tmp_path / "out.csv").exists()


# ----------------------------------------------------------------------------- 2. concurrent writers
@pytest.mark.parametrize("trials", [2, pytest.param(10, marks=pytest.mark.slow)])
def test_two_ingests_at_once_both_runs_are_stored_every_time(sim, tmp_path, trials):
    """Real processes, repeated: two `metro ingest` of different runs into one campaign at once."""
    for trial in range(trials):
        path = tmp_path / f"c{trial}.h5"
        if trial % 2:  # odd trials: the campaign exists; even: both race to create it
            assert ingest(sim, path, "first").exit_code == 0
        procs = [start("ingest", sim["points"], "-o", path, "--run", f"run{k}", "--commands", sim["commands"],
                       "--layout", sim["layout"]) for k in (1, 2)]
        outs = [p.communicate(timeout=120) for p in procs]
        assert [p.returncode for p in procs] == [0, 0], outs
        names = set(metrology.Campaign(path).run_names())
        assert {"run1", "run2"} <= names, (trial, names, outs)
        assert ("first" in names) == bool(trial % 2)


def test_a_second_writer_waits_and_says_so(sim, campaign):
    with metrology.campaign_write_lock(campaign):
        proc = start("ingest", sim["points"], "-o", campaign, "--run", "r2", "--layout", sim["layout"])
        first = proc.stderr.readline()  # blocks until the waiting writer speaks
        while first.startswith("ingest: "):  # a progress line of a slow read (a loaded machine)
            first = proc.stderr.readline()
        assert first.strip() == (f"{campaign}: another metro process (pid {os.getpid()}) is writing this "
                                 f"campaign; waiting for it")
        time.sleep(0.3)
        assert proc.poll() is None  # still waiting for us ...
        assert metrology.Campaign(campaign).run_names() == ["r1"]  # ... and readers keep working
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert metrology.Campaign(campaign).run_names() == ["r1", "r2"]


def test_no_wait_fails_clearly_and_changes_nothing(sim, campaign):
    before = sha(campaign)
    with metrology.campaign_write_lock(campaign):
        proc = start("ingest", sim["points"], "-o", campaign, "--run", "r2", "--no-wait")
        out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert err.strip().splitlines() == [
        f"Error: {campaign}: another metro process (pid {os.getpid()}) is writing this campaign; "
        f"nothing was changed (try again when it is done)"]
    assert sha(campaign) == before


def test_the_lock_is_reentrant_in_one_thread_and_exclusive_between_threads(campaign):
    order = []

    def other():
        with metrology.campaign_write_lock(campaign):
            order.append("other")

    metrology.set_wait_policy(on_wait=lambda message: order.append("waiting"))
    try:
        with metrology.campaign_write_lock(campaign), metrology.campaign_write_lock(campaign):
            thread = threading.Thread(target=other)
            thread.start()
            time.sleep(metrology.QUIET_WAIT_S + 0.5)  # a waiter says so after the quiet wait of a commit
            order.append("holder")
        thread.join(10)
    finally:
        metrology.set_wait_policy()
    assert order == ["waiting", "holder", "other"]


# ----------------------------------------------------------------------------- 5. modes and links
def test_read_only_campaign_is_refused_never_replaced(sim, campaign):
    os.chmod(campaign, 0o444)
    before = sha(campaign)
    inode = campaign.stat().st_ino
    result = ingest(sim, campaign, "r2")
    assert result.exit_code == 1
    assert result.output.strip() == f"Error: {campaign}: read-only (mode 0444); not replaced (make it " \
                                    f"writable first or write elsewhere)"
    assert sha(campaign) == before
    assert campaign.stat().st_ino == inode
    assert oct(campaign.stat().st_mode & 0o777) == "0o444"


def test_replaced_file_keeps_its_mode(sim, campaign):
    os.chmod(campaign, 0o640)
    assert ingest(sim, campaign, "r2").exit_code == 0
    assert campaign.stat().st_mode & 0o777 == 0o640


def test_symlinked_campaign_is_written_through(sim, campaign, tmp_path):
    link = tmp_path / "elsewhere" / "link.h5"
    link.parent.mkdir()
    link.symlink_to(campaign)
    assert ingest(sim, link, "r2").exit_code == 0
    assert link.is_symlink()
    assert link.resolve() == campaign.resolve()
    assert metrology.Campaign(campaign).run_names() == ["r1", "r2"]
    assert sorted(p.name for p in link.parent.iterdir()) == ["link.h5"]  # nothing beside the link
    assert (campaign.parent / f"{campaign.name}.d").is_dir()  # the run files beside the real index


def test_other_outputs_are_written_through_links_too(tmp_path):
    target = tmp_path / "real.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    with core.atomic_path(link) as tmp:
        tmp.write_text("new")
    assert link.is_symlink()
    assert target.read_text() == "new"


# ----------------------------------------------------------------------------- 7. a full disk
def test_full_disk_is_one_line_and_the_campaign_unchanged(sim, campaign, monkeypatch):
    import h5py

    before = sha(campaign)
    real = h5py.File

    def full(path, mode="r", *args, **kwargs):
        if mode == "w":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, mode, *args, **kwargs)

    monkeypatch.setattr(h5py, "File", full)
    result = ingest(sim, campaign, "r2")
    assert result.exit_code == 1
    assert result.output.strip() == f"Error: No space left on device; {campaign} unchanged"
    assert sha(campaign) == before
    assert not list(campaign.parent.glob(".c.h5.*.tmp"))


def test_full_disk_at_the_fsync_of_a_part_is_one_line_and_the_campaign_unchanged(sim, campaign, monkeypatch):
    """The fsync of a staged part file runs on a worker thread: its ENOSPC still ends the write cleanly."""
    from metro.metrology import _store

    before = sha(campaign)
    real = _store.fsync_path

    def full(path, directory=False):
        if not directory and str(path).endswith(".tmp"):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, directory)

    monkeypatch.setattr(_store, "fsync_path", full)
    result = ingest(sim, campaign, "r2", "--pose", "--robot", sim["robot"])
    assert result.exit_code == 1
    assert result.output.strip() == f"Error: No space left on device; {campaign} unchanged"
    assert sha(campaign) == before
    assert not [p for p in campaign.parent.rglob("*") if p.name.endswith(".tmp")]


def test_full_disk_while_writing_an_export(campaign, tmp_path, monkeypatch):
    out = tmp_path / "poses.csv"

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    import pandas as pd

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)
    result = invoke("export", campaign, "--run", "r1", "--what", "targets", "-o", out)
    assert result.output.strip() == f"Error: No space left on device; {out} unchanged"
    assert not out.exists()
    assert not list(tmp_path.glob(".poses.csv.*"))


# ----------------------------------------------------------------------------- leftovers
def test_stale_temporaries_of_dead_processes_are_cleaned_live_ones_kept(campaign):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    dead_pid = int(dead.stdout)
    stale = campaign.with_name(f".c.h5.{dead_pid}.0a1b2c3d.tmp")
    stale.write_bytes(b"left by a killed writer")
    live = campaign.with_name(f".c.h5.{os.getppid()}.0a1b2c3d.tmp")  # our parent runs
    live.write_bytes(b"a writer still at work")
    foreign = campaign.with_name(".c.h5.notours.tmp")
    foreign.write_bytes(b"someone else's")
    other = campaign.with_name(f".c.h5.bak.{dead_pid}.0a1b2c3d.tmp")  # another output's temporary
    other.write_bytes(b"of c.h5.bak")
    metrology.Campaign(campaign).update_metadata({"operator": "me"})
    assert not stale.exists()
    assert live.exists()
    assert foreign.exists()
    assert other.exists()


def test_sigkilled_writer_leaves_a_temporary_that_the_next_write_removes(sim, campaign):
    code = ("import sys, time\nfrom metro import core\n"
            "with core.atomic_path(sys.argv[1]) as tmp:\n"
            "    tmp.write_bytes(b'half')\n"
            "    print(tmp, flush=True)\n"
            "    time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(campaign)], env=env(), stdout=subprocess.PIPE,
                            text=True)
    tmp = Path(proc.stdout.readline().strip())
    assert tmp.exists()
    proc.kill()
    proc.wait(10)
    assert tmp.exists()  # SIGKILL: nothing could clean up
    assert ingest(sim, campaign, "r2").exit_code == 0
    assert not tmp.exists()
    assert metrology.Campaign(campaign).run_names() == ["r1", "r2"]


# ----------------------------------------------------------------------------- what a technician sees
def test_pose_on_a_posed_run_needs_replace(campaign):
    assert invoke("pose", campaign, "--run", "r1").exit_code == 0
    before = sha(campaign)
    result = invoke("pose", campaign, "--run", "r1")
    assert result.exit_code == 1
    assert result.output.strip() == (f"Error: {campaign}: run 'r1' already has poses (use --replace to "
                                     f"derive them again)")
    assert sha(campaign) == before
    assert invoke("pose", campaign, "--run", "r1", "--replace").exit_code == 0


def test_pose_with_no_valid_frame_exits_non_zero(sim, tmp_path):
    table = metrology.read_targets(sim["points"])
    arrays = table.as_arrays()
    visible = np.ones(arrays.xyz_mm.shape[:2], dtype=bool)
    ids = list(table.target_ids)
    visible[1:, [ids.index("P3"), ids.index("P4")]] = False  # 2 platform targets in every frame
    visible[0, [ids.index("P1"), ids.index("P2")]] = False
    thin = metrology.TargetTable.from_arrays(arrays.frame, arrays.time_s, ids, arrays.xyz_mm, visible=visible)
    path = metrology.write_points_csv(thin, tmp_path / "thin.csv")
    campaign = tmp_path / "c.h5"
    assert invoke("ingest", path, "-o", campaign, "--run", "r", "--layout", sim["layout"]).exit_code == 0
    result = invoke("pose", campaign, "--run", "r")
    assert result.exit_code == 1
    assert result.output.strip().splitlines()[-1] == (
        f"Error: {campaign}: run 'r': none of the {len(arrays.frame)} frames gave a valid pose (stored, "
        f"every frame flagged): check the target ids and the layout")


# ----------------------------------------------------------------------------- bad input, one line
def _one_line_error(result, expected: str) -> None:
    assert result.exit_code == 1, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert expected in lines[0], lines[0]
    assert "internal error" not in lines[0]


def test_a_fifo_is_refused_not_read_forever(sim, tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    result = invoke("ingest", fifo, "-o", tmp_path / "c.h5", "--run", "r")
    _one_line_error(result, f"{fifo}: not a regular file (a FIFO, device or socket)")


@pytest.mark.parametrize(("make", "expected"), [
    (lambda text: text.encode("utf-16"), "UTF-16 text: save the export as UTF-8"),
    (lambda text: __import__("gzip").compress(text.encode()), "gzip-compressed: decompress it first"),
])
def test_wrapped_text_exports_are_named(sim, tmp_path, make, expected):
    path = tmp_path / "export.csv"
    path.write_bytes(make(sim["points"].read_text(encoding="utf-8")))
    _one_line_error(invoke("ingest", path, "-o", tmp_path / "c.h5", "--run", "r"), f"{path}: {expected}")


def test_frame_numbers_beyond_64_bits(sim, tmp_path):
    lines = sim["points"].read_text(encoding="utf-8").splitlines()
    first_row = next(i for i, line in enumerate(lines) if line[:1].isdigit())
    lines[first_row + 1] = "18446744073709551616" + lines[first_row + 1][lines[first_row + 1].index(
        next(c for c in lines[first_row + 1] if not c.isdigit())):]
    path = tmp_path / "huge.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    _one_line_error(invoke("ingest", path, "-o", tmp_path / "c.h5", "--run", "r"),
                    "a number is too large for its column")


def test_pose_dataset_of_the_wrong_shape(campaign):
    import h5py

    assert invoke("pose", campaign, "--run", "r1").exit_code == 0
    with h5py.File(campaign, "a") as handle:
        group = handle["runs/r1/poses"]
        unit = group["pose"].attrs["unit"]
        n = group["pose"].shape[0]
        del group["pose"]
        group.create_dataset("pose", data=np.zeros((n, 5))).attrs["unit"] = unit
    _one_line_error(invoke("export", campaign, "--run", "r1", "--what", "poses", "-o",
                           campaign.with_name("p.csv")), "run 'r1': poses: malformed")


def test_model_with_wrong_shaped_coefficients(sim, campaign, tmp_path):
    import torch

    assert invoke("pose", campaign, "--run", "r1").exit_code == 0
    model = tmp_path / "m.pt"
    assert invoke("train", campaign, "--runs", "r1", "--model", "linear", "-o", model).exit_code == 0
    checkpoint = torch.load(model, weights_only=True)
    checkpoint["base"]["coef"] = checkpoint["base"]["coef"][:2]
    torch.save(checkpoint, model)
    _one_line_error(invoke("predict", model, "--trajectory", sim["commands"], "-o", tmp_path / "p.csv"),
                    "field base.coef has shape (2, 6), expected")


def test_deeply_nested_manifest(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 50000 + "]" * 50000 + "\n", encoding="utf-8")
    _one_line_error(invoke("campaign", "validate", path), "nested too deeply")


def test_a_simulate_folder_says_which_file_to_pick(sim, tmp_path):
    folder = tmp_path / "sim"
    folder.mkdir()
    for name in ("simulation.json", "targets_points.csv", "commands.csv", "layout.toml"):
        (folder / name).write_text("x", encoding="utf-8")
    _one_line_error(invoke("ingest", folder, "-o", tmp_path / "c.h5", "--run", "r"),
                    f"{folder}: a `metro simulate` output folder, not one export: ingest one of its target "
                    f"exports (targets_points.csv), e.g. {folder / 'targets_points.csv'}")


def test_calibrate_that_did_not_converge_says_so_and_exits_non_zero(calibration_campaign, sample_robot_path,  # noqa: F811
                                                                     tmp_path, monkeypatch):
    import functools

    monkeypatch.setattr(kinematics, "CalibrationConfig",
                        functools.partial(kinematics.CalibrationConfig, max_iterations=1))
    out = tmp_path / "calibrated.toml"
    args = ["calibrate", calibration_campaign, "--runs", "cal1,cal2", "--robot", sample_robot_path, "-o", out]
    before = sha(calibration_campaign)
    result = invoke(*args)
    assert result.exit_code == 1
    assert result.output.strip().splitlines()[-1] == (
        "Error: calibration did NOT converge (evaluation limit reached after 2 evaluations); nothing "
        "written (--allow-unconverged keeps the result)")
    assert not out.exists()
    assert sha(calibration_campaign) == before
    kept = invoke(*args, "--allow-unconverged")
    assert kept.exit_code == 0
    assert kept.output.strip().splitlines()[-1].startswith("warning: calibration did NOT converge")
    assert out.exists()


def test_info_is_readable_text_with_frames_rate_and_duration(campaign):
    assert invoke("pose", campaign, "--run", "r1").exit_code == 0
    result = invoke("info", campaign)
    assert result.exit_code == 0
    lines = result.output.splitlines()
    assert "    200 frames, 100 Hz, duration 1.990 s" in lines
    assuming = next(line for line in lines if line.startswith("  uncertainty_assumption: "))
    assert "{" not in assuming
    assert "constant_mm 0.005" in assuming


def test_evaluate_columns_line_up_and_compensate_labels_its_residuals(sim, campaign, tmp_path):
    long_name = "a_run_with_a_rather_long_name"
    assert ingest(sim, campaign, long_name).exit_code == 0
    for run in ("r1", long_name):
        assert invoke("pose", campaign, "--run", run).exit_code == 0
    model = tmp_path / "m.pt"
    assert invoke("train", campaign, "--runs", "r1", "--model", "linear", "-o", model).exit_code == 0
    result = invoke("evaluate", model, campaign, "--runs", long_name, "--no-store")
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("run "))
    table = [lines[start], *lines[start + 2:start + 6]]
    assert len({len(line) for line in table}) == 1, table  # every row as wide as the header
    ends = [m.end() for m in re.finditer(r"\S+", lines[start])]
    for row in table[1:]:
        assert [m.end() for m in re.finditer(r"\S+", row)][-6:] == ends[-6:], row
    out = tmp_path / "compensated.csv"
    result = invoke("compensate", model, "--trajectory", sim["commands"], "--method", "dual-loop", "-o", out)
    assert result.exit_code == 0, result.output
    residual = next(line for line in result.output.splitlines() if line.startswith("max residual"))
    assert residual.startswith("max residual predicted error per DOF: x_mm ")
    assert ", gamma_deg " in residual


@pytest.mark.parametrize("unit", ["um", "µm"])
def test_units_accepts_what_the_help_prints(sim, tmp_path, unit):
    table = metrology.read_targets(sim["points"])
    arrays = table.as_arrays()
    in_um = metrology.TargetTable.from_arrays(arrays.frame, arrays.time_s, list(table.target_ids),
                                              arrays.xyz_mm * 1000.0)
    path = tmp_path / "um.csv"
    in_um.data[["frame", "time_s", "target_id", "x_mm", "y_mm", "z_mm"]].to_csv(
        path, index=False, header=["Frame", "Time", "Id", "X", "Y", "Z"])
    campaign = tmp_path / "c.h5"
    result = invoke("ingest", path, "-o", campaign, "--run", "r", "--units", unit)
    assert result.exit_code == 0, result.output
    stored = metrology.Campaign(campaign).read_run("r").targets.as_arrays()
    np.testing.assert_allclose(stored.xyz_mm, arrays.xyz_mm, rtol=1e-12, atol=1e-9)
