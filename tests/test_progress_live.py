"""Progress arrives while the work happens, also when stderr is a pipe (issue #20 point 3).

Each command runs as a fresh process with stderr a pipe (no terminal) and PYTHONUNBUFFERED
unset; its stderr is read line by line as it comes, noting whether the process was still
running. Progress lines come every ``_progress.EVERY_S`` seconds (set to 0.2 s here by the
driver, so the runs stay short).
"""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

import metro
from metro.cli import _progress

REPO = Path(__file__).resolve().parent.parent
#: the folder holding the metro package this process imports (the checkout, or its src/)
METRO_PATH = str(Path(metro.__file__).resolve().parents[1])
_DRIVER = ("import sys; from metro.cli import _progress; _progress.EVERY_S = 0.2; "
           "sys.argv = ['metro', *sys.argv[1:]]; from metro.cli.main import main; main()")


def _live(cwd: Path, *args: str) -> tuple[list[tuple[str, bool]], str]:
    """Run metro; return its stderr lines, each with whether the process still ran, and stdout."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    env.update(PYTHONPATH=METRO_PATH, MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-c", _DRIVER, *args], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    lines = []
    for line in proc.stderr:
        lines.append((line.rstrip("\n"), proc.poll() is None))
    out = proc.stdout.read()
    assert proc.wait(300) == 0, "\n".join(text for text, _ in lines) + out
    return lines, out


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("live")
    for amplitude in (10, 30):
        sim = folder / f"sim{amplitude}"
        _live(folder, "simulate", "--amplitude-mm", str(amplitude), "--cycles", "2", "--samples-per-cycle",
              "60", "--formats", "points", "--seed", str(amplitude), "-o", str(sim))
        _live(folder, "ingest", str(sim / "targets_points.csv"), "-o", str(folder / "c.h5"), "--run",
              f"s{amplitude}", "--commands", str(sim / "commands.csv"), "--layout", str(sim / "layout.toml"),
              "--pose")
    return folder / "c.h5"


def test_train_prints_epochs_losses_and_eta_while_it_trains(campaign, tmp_path):
    lines, out = _live(tmp_path, "train", str(campaign), "--runs", "s10,s30", "--model", "gru", "--epochs",
                       "40", "-o", str(tmp_path / "m.pt"))
    epochs = [(text, alive) for text, alive in lines if text.startswith("train gru: ")]
    running = [text for text, alive in epochs if alive and text.endswith(", running")]
    assert running, lines  # lines came before the process ended, not all at its end
    line = next(text for text in running if "ETA" in text)
    assert re.fullmatch(r"train gru: \d+/40 epoch\(s\), \d+ s, ETA \d+( min \d\d)? s, train loss [\d.e-]+, "
                        r"validation loss [\d.e-]+, running", line), line
    assert re.fullmatch(r"train gru: 40/40 epoch\(s\), .*, done", epochs[-1][0])
    assert "wrote" in out


def test_the_residual_network_decision_is_printed_before_the_epochs_it_saves(campaign, tmp_path):
    lines, out = _live(tmp_path, "train", str(campaign), "--runs", "s10,s30", "--epochs", "40",
                       "-o", str(tmp_path / "m.pt"))
    texts = [text for text, _ in lines]
    plan = next(i for i, t in enumerate(texts)
                if t.startswith("train: residual network: kept only if it lowers"))
    assert "checked at epoch 8 of 40" in texts[plan]
    first_epoch = next(i for i, t in enumerate(texts) if re.match(r"train recommended: [1-9]", t))
    assert plan < first_epoch  # the rule is said before any epoch is spent
    decision = next(i for i, t in enumerate(texts)
                    if re.match(r"train: residual network (kept|dropped)( at epoch \d+ of 40)?: ", t))
    assert lines[decision][1]  # printed while the process still ran
    if "dropped at" in texts[decision]:  # dropped at the check: the other epochs are not run
        assert "dropped at epoch 8 of 40: validation MAE with it position " in texts[decision]
        assert "8 of 40 epochs in" in out
    # the summary gives position in mm and orientation in deg, never one number over both
    maes = [line for line in out.splitlines() if line.startswith("  validation MAE (")]
    assert maes
    assert all(re.search(r"position [\d.]+ mm, orientation [\d.]+ deg", line) for line in maes)


def test_simulate_beats_while_it_writes(tmp_path):
    lines, _ = _live(tmp_path, "simulate", "--cycles", "2", "--samples-per-cycle", "500", "--formats", "all",
                     "-o", str(tmp_path / "sim"))
    running = [text for text, alive in lines if alive and text.startswith("simulate: ")]
    assert running, lines
    assert all(re.fullmatch(r"simulate: \d/2 stage\(s\), \d+ s(, ETA \d+ s)?, (simulating 1000 samples|"
                            r"writing the commands, truth and \d+ export format\(s\)), (running|done)", t)
               for t, _ in lines if t.startswith("simulate: ")), lines


def test_a_bar_beats_while_one_long_step_runs(monkeypatch):
    monkeypatch.setattr(_progress, "EVERY_S", 0.05)
    stream = io.StringIO()
    with _progress.Bar("report", 2, "step", stream=stream) as bar:
        time.sleep(0.4)  # one step, no update: the old bar printed nothing here
        beats = stream.getvalue().splitlines()
        bar.update(2)
    assert len(beats) >= 3
    assert all(line == "report: 0/2 step(s), 0 s, running" for line in beats)
    assert stream.getvalue().splitlines()[-1] == "report: 2/2 step(s), 0 s, done"
