"""The campaign runner end to end on a small synthetic campaign.

The mini campaign is made here with numpy (no simulator): a base ring of 4 targets and
a platform ring of 4 targets seen by a tilted camera, the platform following a sine in x
(or a circle in xy) with a known linear pose error, written as long point-list CSVs.
Acceptance: kill-and-resume gives the same outputs as a clean run, a corrupt file fails
alone, the Dask executor gives the same campaign as the local pool.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from metro import batch
from metro.batch import (
    BatchError,
    LocalExecutor,
    Manifest,
    campaign_differences,
    campaign_digest,
    format_summary,
    run_campaign,
)
from metro.metrology import Campaign

REPO = Path(__file__).resolve().parent.parent
BASE_IDS = ("B1", "B2", "B3", "B4")
PLATFORM_IDS = ("P1", "P2", "P3", "P4")

def _ring(radius_mm: float) -> np.ndarray:
    angles = np.deg2rad([0.0, 90.0, 180.0, 270.0])  # counter-clockwise seen from +z
    return np.column_stack([radius_mm * np.cos(angles), radius_mm * np.sin(angles), np.zeros(4)])


def _rotation_z_x(gamma_deg: float, alpha_deg: float) -> np.ndarray:
    g, a = np.deg2rad(gamma_deg), np.deg2rad(alpha_deg)
    rz = np.array([[np.cos(g), -np.sin(g), 0], [np.sin(g), np.cos(g), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    return rz @ rx


def make_run(folder: Path, name: str, kind: str, amplitude_mm: float, seed: int,
             frames: int = 60, rate_hz: float = 4.0) -> tuple[Path, Path]:
    """Write ``<name>.csv`` (targets, camera frame) and ``<name>.commands.csv``."""
    rng = np.random.default_rng(seed)
    time_s = np.arange(frames) / rate_hz
    phase = 2 * np.pi * 0.1 * time_s
    commanded = np.zeros((frames, 6))
    commanded[:, 2] = 600.0
    if kind == "sine":
        commanded[:, 0] = amplitude_mm * np.sin(phase)
    else:
        commanded[:, 0] = amplitude_mm * np.cos(phase)
        commanded[:, 1] = amplitude_mm * np.sin(phase)
    # A known, smooth pose error: offset plus a term linear in the motion.
    actual = commanded.copy()
    actual[:, 0] += 0.05 + 0.004 * commanded[:, 0]
    actual[:, 1] += -0.03 + 0.002 * commanded[:, 0]
    actual[:, 2] += 0.02 + 0.003 * commanded[:, 1]
    platform_in_base = _ring(200.0)[None, :, :] + actual[:, None, :3]    # -> (F, 4, 3), no rotation
    base_in_base = np.broadcast_to(_ring(450.0), (frames, 4, 3))
    base2cam_rotation = _rotation_z_x(20.0, 15.0)
    base2cam_translation = np.array([120.0, -80.0, 2500.0])
    points = np.concatenate([base_in_base, platform_in_base], axis=1) @ base2cam_rotation.T
    points = points + base2cam_translation + rng.normal(0.0, 0.002, size=points.shape)
    ids = np.array(BASE_IDS + PLATFORM_IDS)
    table = pd.DataFrame({
        "frame": np.repeat(np.arange(frames), 8),
        "time_s": np.repeat(time_s, 8),
        "target_id": np.tile(ids, frames),
        "x_mm": points[:, :, 0].reshape(-1),
        "y_mm": points[:, :, 1].reshape(-1),
        "z_mm": points[:, :, 2].reshape(-1),
    })
    targets = folder / f"{name}.csv"
    table.to_csv(targets, index=False, float_format="%.6f")
    commands = folder / f"{name}.commands.csv"
    pd.DataFrame(np.column_stack([time_s, commanded]),
                 columns=["time_s", "x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg"]
                 ).to_csv(commands, index=False, float_format="%.9g")
    return targets, commands


RUNS = (("sine_10", "sine", 10.0, "train"), ("circle_10", "circle", 10.0, "train"),
        ("sine_20", "sine", 20.0, '["test", "compensate"]'))


def make_campaign(folder: Path, runs=RUNS, report: bool = False) -> Path:
    """Write a mini campaign (layout, runs, manifest) into ``folder``; return the manifest."""
    folder.mkdir(parents=True, exist_ok=True)
    layout = ["[base]", f"ids = {list(BASE_IDS)}".replace("'", '"'),
              f"positions_mm = {_ring(450.0).tolist()}",
              "[platform]", f"ids = {list(PLATFORM_IDS)}".replace("'", '"'),
              f"positions_mm = {_ring(200.0).tolist()}"]
    (folder / "layout.toml").write_text("\n".join(layout) + "\n", encoding="utf-8")
    blocks = []
    for seed, (name, kind, amplitude, role) in enumerate(runs):
        make_run(folder, name, kind, amplitude, seed)
        role_value = role if role.startswith("[") else f'"{role}"'
        blocks.append(textwrap.dedent(f"""
            [[runs]]
            name = "{name}"
            files = ["{name}.csv"]
            commands = "{name}.commands.csv"
            role = {role_value}
            trajectory = {{ kind = "{kind}", amplitude_mm = {amplitude} }}
            """))
    report_block = '[plan.report]\ntitle = "Mini campaign"\n' if report else ""
    manifest = textwrap.dedent("""
        [campaign]
        name = "mini"
        operator = "pytest"
        lab = "synthetic"

        [layout]
        file = "layout.toml"

        [instrument]
        name = "synthetic camera"

        [plan.pose]
        uncertainty = "linear"

        [plan.model]
        kind = "linear"

        [plan.compensation]
        methods = ["dual-loop"]
        """) + report_block + "".join(blocks)
    path = folder / "campaign.toml"
    path.write_text(manifest, encoding="utf-8")
    return path


def test_mini_campaign_runs_and_resumes(tmp_path):
    manifest = make_campaign(tmp_path / "c")
    out = tmp_path / "out"
    result = run_campaign(manifest, out)
    assert result.ok, format_summary(result)
    rows = {r.run: r for r in result.runs}
    assert rows["sine_10"].frames == 60
    # the synthetic error is about 0.05-0.1 mm; a linear model removes nearly all of it
    assert rows["sine_20"].measured_error_mm > 0.04
    assert rows["sine_20"].predicted_residual_mm < 0.2 * rows["sine_20"].measured_error_mm
    assert rows["sine_10"].predicted_residual_mm is None  # training runs are not scored
    steps = {s.step: s.status for s in result.steps}
    assert steps == {"ingest": "done", "pose": "done", "calibrate": "not in plan", "train": "done",
                     "evaluate": "done", "compensate": "done", "refine": "not in plan",
                     "report": "not in plan"}
    compensated = out / "compensated" / "sine_20.dual-loop.csv"
    assert result.compensated == (compensated,)
    camp = Campaign(out / "campaign.h5")
    assert camp.run_names() == ["circle_10", "sine_10", "sine_20"]
    assert camp.metadata()["operator"] == "pytest"
    assert "linear" in camp.read_run("sine_20").predictions
    digest = campaign_digest(out / "campaign.h5")

    again = run_campaign(manifest, out)
    assert {s.step: s.status for s in again.steps if s.step not in ("report", "calibrate", "refine")} == {
        "ingest": "up to date", "pose": "up to date", "train": "up to date",
        "evaluate": "up to date", "compensate": "up to date"}
    assert [vars(r) for r in again.runs] == [vars(r) for r in result.runs]
    assert campaign_digest(out / "campaign.h5") == digest

    # A recorded output that disappeared is made again, even though its record is current.
    camp.delete(["/runs/sine_20/predictions/linear", "/compensation"])
    repaired = run_campaign(manifest, out)
    assert next(s for s in repaired.steps if s.step == "evaluate").computed == 1
    assert next(s for s in repaired.steps if s.step == "compensate").computed == 1
    assert campaign_digest(out / "campaign.h5") == digest

    # Change one run's file: only that run is redone, then everything downstream.
    make_run(tmp_path / "c", "sine_20", "sine", 20.0, seed=99)
    third = run_campaign(manifest, out)
    ingest = next(s for s in third.steps if s.step == "ingest")
    assert (ingest.computed, ingest.skipped) == (1, 2)
    assert next(s for s in third.steps if s.step == "train").status == "up to date"
    assert next(s for s in third.steps if s.step == "evaluate").status == "done"

    forced = run_campaign(manifest, out, force=True)
    assert next(s for s in forced.steps if s.step == "ingest").computed == 3


def test_corrupt_file_and_missing_targets_fail_alone(tmp_path):
    runs = (*RUNS, ("circle_20", "circle", 20.0, "test"))
    manifest = make_campaign(tmp_path / "c", runs=runs)
    (tmp_path / "c" / "circle_10.csv").write_text("frame,time_s,target_id,x_mm\n0,0.0,B1,abc\n1,\n",
                                                  encoding="utf-8")
    table = pd.read_csv(tmp_path / "c" / "circle_20.csv")
    # every platform target occurs, but only two in any frame: no frame can be posed
    even = table["frame"] % 2 == 0
    hidden = (even & table["target_id"].isin(["P3", "P4"])) | (~even & table["target_id"].isin(["P1", "P2"]))
    table[~hidden].to_csv(tmp_path / "c" / "circle_20.csv", index=False)
    out = tmp_path / "out"
    result = run_campaign(manifest, out, executor=LocalExecutor(jobs=2))
    assert not result.ok
    rows = {r.run: r for r in result.runs}
    assert rows["circle_10"].status == "failed"
    assert rows["circle_10"].reason.startswith("ingest: ")
    assert "circle_10.csv" in rows["circle_10"].reason
    assert rows["circle_20"].status == "failed"
    assert rows["circle_20"].reason.startswith("pose: no frame of 60 has a usable pose")
    assert "fewer than 3 platform targets" in rows["circle_20"].reason
    assert rows["sine_10"].status == "ok"
    assert rows["sine_20"].status == "ok"
    assert rows["sine_20"].predicted_residual_mm is not None  # trained on the remaining training run
    assert "FAILED" in format_summary(result)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] is False
    assert Campaign(out / "campaign.h5").run_names() == ["sine_10", "sine_20"]

    from click.testing import CliRunner

    from metro.cli.main import metro

    cli = CliRunner().invoke(metro, ["campaign", "run", str(manifest), "--out", str(out), "--jobs", "1",
                                     "--no-progress"])
    assert cli.exit_code == 1
    assert "Traceback" not in cli.output
    assert "circle_10" in cli.output
    assert "2 of 4 run(s) FAILED" in cli.output


def _cli_run(manifest: Path, out: Path, jobs: int = 1) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "metro.cli.main", "campaign", "run", str(manifest),
                             "--out", str(out), "--jobs", str(jobs), "--no-progress"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


def _records(out: Path) -> int:
    try:
        return len(json.loads((out / "state.json").read_text())["records"])
    except (FileNotFoundError, ValueError, KeyError):
        return 0


def _kill_during_work(manifest: Path, out: Path, rng: np.random.Generator, jobs: int = 1) -> bool:
    """Start a run, kill it at a random point after it recorded one more step; True if killed."""
    before = _records(out)
    proc = _cli_run(manifest, out, jobs)
    deadline = time.monotonic() + 120
    while proc.poll() is None and _records(out) <= before and time.monotonic() < deadline:
        time.sleep(0.005)
    time.sleep(float(rng.uniform(0.0, 0.3)))  # somewhere inside the next step(s)
    killed = proc.poll() is None
    if killed:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    return killed


def _outputs(out: Path) -> dict[str, str]:
    files = {"campaign.h5": campaign_digest(out / "campaign.h5")}
    for path in sorted((out / "compensated").glob("*.csv")):
        files[path.name] = path.read_text(encoding="utf-8")
    summary = json.loads((out / "summary.json").read_text())
    files["runs"] = json.dumps(summary["runs"], sort_keys=True)
    return files


def _same_model(a: Path, b: Path) -> None:
    from metro import models

    time_s = np.arange(50) / 4.0
    commanded = np.zeros((50, 6))
    commanded[:, 2] = 600.0
    commanded[:, 0] = 15.0 * np.sin(2 * np.pi * 0.1 * time_s)
    np.testing.assert_array_equal(models.load_predictor(a).predict(time_s, commanded),
                                  models.load_predictor(b).predict(time_s, commanded))


def _kill_and_resume(tmp_path: Path, kills: int, seed: int, jobs: int = 1) -> None:
    manifest = make_campaign(tmp_path / "c")
    clean = tmp_path / "clean"
    assert run_campaign(manifest, clean).ok
    reference = _outputs(clean)
    resumed = tmp_path / "resumed"
    rng = np.random.default_rng(seed)
    done = 0
    for _ in range(kills):
        done += _kill_during_work(manifest, resumed, rng, jobs)
    assert done >= 1, "the run finished before it could be killed"
    proc = _cli_run(manifest, resumed, jobs)
    assert proc.wait(timeout=300) == 0, proc.stderr.read().decode()
    assert not list(resumed.glob(".*.tmp")), "a temporary file was left behind"
    assert campaign_differences(clean / "campaign.h5", resumed / "campaign.h5") == []
    assert _outputs(resumed) == reference
    _same_model(clean / "model.pt", resumed / "model.pt")


def test_kill_and_resume_gives_identical_outputs(tmp_path):
    _kill_and_resume(tmp_path, kills=1, seed=7)


@pytest.mark.slow
def test_kill_and_resume_many_times(tmp_path):
    # Killed again and again, each time a little further on, with a pool of 2 workers.
    _kill_and_resume(tmp_path, kills=8, seed=11, jobs=2)


def test_dask_executor_gives_the_same_campaign(tmp_path):
    distributed = pytest.importorskip("distributed")
    manifest = make_campaign(tmp_path / "c")
    local = run_campaign(manifest, tmp_path / "local", executor=LocalExecutor(jobs=1))
    assert local.ok
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        executor = batch.DaskExecutor(scheduler=cluster.scheduler_address)
        remote = run_campaign(manifest, tmp_path / "dask", executor=executor)
        from click.testing import CliRunner

        from metro.cli.main import metro

        cli = CliRunner().invoke(metro, ["campaign", "run", str(manifest), "--out", str(tmp_path / "cli"),
                                         "--executor", "dask", "--scheduler", cluster.scheduler_address,
                                         "--no-progress"])
        assert cli.exit_code == 0, cli.output
        assert "on dask cluster at" in cli.output
    assert remote.ok, format_summary(remote)
    assert "dask cluster" in next(s for s in remote.steps if s.step == "ingest").detail
    assert campaign_differences(tmp_path / "local" / "campaign.h5",
                                tmp_path / "dask" / "campaign.h5") == []
    assert campaign_differences(tmp_path / "local" / "campaign.h5",
                                tmp_path / "cli" / "campaign.h5") == []


def test_dask_executor_unreachable_scheduler_is_one_line(tmp_path):
    pytest.importorskip("distributed")
    executor = batch.DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)
    with pytest.raises(BatchError, match="cannot connect to the Dask scheduler"):
        list(executor.map_unordered(len, ["ab"]))


def test_output_folder_is_locked(tmp_path):
    import fcntl

    manifest = Manifest.from_toml(make_campaign(tmp_path / "c"))
    out = tmp_path / "out"
    out.mkdir()
    with (out / ".lock").open("w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        with pytest.raises(BatchError, match="another `metro campaign run` is writing"):
            run_campaign(manifest, out)


def test_outputs_of_an_earlier_plan_are_pruned(tmp_path):
    """A plan that drops a method or changes the model kind leaves no stale results behind."""
    from metro import metrology

    manifest = make_campaign(tmp_path / "c")
    text = manifest.read_text(encoding="utf-8")
    manifest.write_text(text.replace('methods = ["dual-loop"]', 'methods = ["dual-loop", "iterative"]'),
                        encoding="utf-8")
    out = tmp_path / "out"
    first = run_campaign(manifest, out)
    assert first.ok, format_summary(first)
    assert "prune" not in {s.step for s in first.steps}
    stale_csv = out / "compensated" / "sine_20.iterative.csv"
    assert stale_csv.exists()
    camp = metrology.Campaign(out / "campaign.h5")
    assert "linear" in camp.read_run("sine_20").predictions
    camp.write_predictions("sine_20", "by-hand", np.zeros((60, 6)))  # not the runner's: must survive

    manifest.write_text(text.replace('kind = "linear"', 'kind = "offset"'), encoding="utf-8")
    second = run_campaign(manifest, out)
    assert second.ok, format_summary(second)
    prune = next(s for s in second.steps if s.step == "prune")
    assert "compensation/sine_20/iterative" in prune.detail
    assert "runs/sine_20/predictions/linear" in prune.detail
    assert not stale_csv.exists()
    assert (out / "compensated" / "sine_20.dual-loop.csv").exists()
    assert sorted(camp.read_run("sine_20").predictions) == ["by-hand", "offset"]
    compensation = camp.read_group("/compensation").datasets
    assert any(k.startswith("sine_20/dual-loop/") for k in compensation)
    assert not any(k.startswith("sine_20/iterative/") for k in compensation)
    assert "prune" in format_summary(second)

    third = run_campaign(manifest, out)
    assert "prune" not in {s.step for s in third.steps}
    assert {s.step: s.status for s in third.steps if s.step in ("evaluate", "compensate")} == {
        "evaluate": "up to date", "compensate": "up to date"}
