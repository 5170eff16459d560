"""Progress on stderr: a plain line every few seconds when not on a terminal, for every long command."""

from __future__ import annotations

import io
import re
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from metro.cli import _progress
from metro.cli.main import metro

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def fast_beat(monkeypatch):
    monkeypatch.setattr(_progress, "EVERY_S", 0.02)


def test_bar_writes_plain_lines_off_a_terminal(fast_beat):
    stream = io.StringIO()
    with _progress.Bar("report", 3, "page", stream=stream) as bar:
        for done in range(1, 4):
            time.sleep(0.03)
            bar.set(done)
    lines = stream.getvalue().splitlines()
    assert lines[-1].startswith("report: 3/3 page(s), ")
    assert lines[-1].endswith(", done")
    assert all(re.fullmatch(r"report: \d/3 page\(s\), \d+ s(, ETA \d+ s)?, (running|done)", line)
               for line in lines)


def test_activity_beats_while_a_call_runs_and_says_done(fast_beat):
    stream = io.StringIO()
    with _progress.Activity("ingest", "reading 1 file(s)", stream=stream):
        time.sleep(0.15)
    lines = stream.getvalue().splitlines()
    assert len(lines) >= 3
    assert all(line.startswith("ingest: ") for line in lines)
    assert lines[0].endswith(" s, reading 1 file(s)")
    assert lines[-1].endswith(" s, done")


def test_activity_is_silent_for_a_short_call_and_says_no_done_after_an_error(monkeypatch):
    stream = io.StringIO()
    with _progress.Activity("ingest", stream=stream):
        pass
    assert stream.getvalue() == ""
    monkeypatch.setattr(_progress, "EVERY_S", 0.02)

    def interrupted() -> None:
        with _progress.Activity("ingest", stream=stream):
            time.sleep(0.08)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        interrupted()
    assert stream.getvalue()                                  # it beat while running
    assert "done" not in stream.getvalue()                     # the interrupt line speaks for itself


def test_ingest_shows_progress_when_not_on_a_terminal(fast_beat, tmp_path):
    sim = tmp_path / "sim"
    runner = CliRunner()
    result = runner.invoke(metro, ["simulate", "--trajectory", "sine", "--amplitude-mm", "10", "--cycles",
                                   "1", "--samples-per-cycle", "40", "--formats", "points", "-o", str(sim)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(metro, ["ingest", str(sim / "targets_points.csv"), "-o", str(tmp_path / "c.h5"),
                                   "--run", "r", "--layout", str(sim / "layout.toml"), "--pose"])
    assert result.exit_code == 0, result.output
    assert re.search(r"^ingest: \d+ s, reading 1 file\(s\) and deriving the poses$", result.stderr, re.M)
    assert re.search(r"^ingest: \d+ s, done$", result.stderr, re.M)
    assert "ingest:" not in result.stdout                     # the summary on stdout stays clean
