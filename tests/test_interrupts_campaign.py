"""Ctrl-C to a real ``metro campaign run``, sent to its whole process group as a terminal does,
at several points (ingest and pose, the campaign write, train, report; one worker and a pool
of two): exit 130, exactly one line saying what was kept, no traceback from any process, the
campaign intact, and a rerun resumes to the uninterrupted result (issue #13, docs/reliability.md).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_campaign_runner import _outputs, _same_model, make_campaign

from metro import metrology
from metro.batch import campaign_differences, run_campaign

REPO = Path(__file__).resolve().parent.parent
METRO = [sys.executable, "-c", "import sys; sys.argv[0] = 'metro'; from metro.cli.main import main; main()"]
RUNS = ("sine_10", "circle_10", "sine_20")
LINE = re.compile(r"interrupted during (?P<step>[a-z ]+); (?:stored in (?P<out>\S+): (?P<kept>.+)|no step "
                  r"or run was stored yet in (?P<empty>\S+)); rerun `metro campaign run` to resume")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A mini campaign with a GRU model (a train step of seconds) and a report, run once uninterrupted."""
    folder = tmp_path_factory.mktemp("campaign")
    manifest = make_campaign(folder / "c", report=True)
    gru = 'kind = "gru"\noptions = { epochs = 300, window = 8 }'
    text = manifest.read_text(encoding="utf-8")
    manifest.write_text(text.replace('kind = "linear"', gru), encoding="utf-8")
    clean = folder / "clean"
    assert run_campaign(manifest, clean).ok
    return manifest, clean


@pytest.fixture(scope="module")
def linear_reference(tmp_path_factory):
    """The same mini campaign with its linear model (a Ctrl-C while the pool starts needs no long train)."""
    folder = tmp_path_factory.mktemp("campaign_linear")
    manifest = make_campaign(folder / "c", report=True)
    clean = folder / "clean"
    assert run_campaign(manifest, clean).ok
    return manifest, clean


def _records(out: Path) -> dict:
    try:
        return json.loads((out / "state.json").read_text(encoding="utf-8"))["records"]
    except (FileNotFoundError, ValueError, KeyError):
        return {}


def _temporaries(out: Path) -> list[Path]:
    return [p for p in out.rglob(".*.tmp")] if out.exists() else []


#: when to press Ctrl-C: a condition on the output folder, then a delay drawn between two bounds (s)
POINTS = {
    # the campaign file exists, no run is stored: the pool starts (seconds), the first runs are read
    # (the three runs take a fraction of a second in one process)
    "ingest": (lambda out, r: "metadata" in r and not any(k.startswith("ingest/") for k in r), 0.0, 0.6),
    "ingest-1": (lambda out, r: "metadata" in r and not any(k.startswith("ingest/") for k in r), 0.0, 0.1),
    # the measured runs are being written into the campaign (its temporary exists)
    "store": (lambda out, r: "metadata" in r and any(out.glob(".campaign.h5.*.tmp")), 0.0, 0.0),
    # every run is posed, the model is not trained yet (a pool of two first lets its workers go: a
    # Ctrl-C then is still "during ingest and pose", said so; the GRU trains for seconds)
    "train": (lambda out, r: all(f"pose/{n}" in r for n in RUNS) and "train" not in r, 0.0, 1.0),
    "train-2": (lambda out, r: all(f"pose/{n}" in r for n in RUNS) and "train" not in r, 1.0, 2.0),
    # everything up to compensation is stored, the report is not
    "report": (lambda out, r: any(k.startswith("compensate/") for k in r) and "report" not in r, 0.0, 2.0),
}
#: the step the line must name for each point ("store" happens at the end of ingest and pose)
NAMED = {"ingest": "ingest and pose", "store": "ingest and pose", "train": "train", "report": "report"}


def _interrupt(manifest: Path, out: Path, jobs: int, point: str, rng: np.random.Generator):
    """Start ``metro campaign run``; at ``point``, SIGINT to its process group; return (rc, stderr)."""
    proc = subprocess.Popen([*METRO, "campaign", "run", str(manifest), "--out", str(out), "--jobs",
                             str(jobs), "--no-progress"], cwd=out.parent, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"})
    reached, low, high = POINTS.get(f"{point}-{jobs}", POINTS[point])
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline and not reached(out, _records(out)):
        time.sleep(0.002)
    time.sleep(float(rng.uniform(low, high)))
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    return proc.returncode, err


def _check_interrupted(rc: int, err: str, out: Path, point: str) -> str:
    """Exit 130, one line naming the step and what was kept, no traceback, the campaign intact."""
    assert rc == 130, err
    assert "Traceback" not in err, err
    assert "Error" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    match = LINE.fullmatch(lines[0])
    assert match, lines[0]
    assert match["step"] == NAMED[point], lines[0]
    kept = match["kept"] or ""
    if point == "train":
        assert kept == "ingest and pose (3 runs)"
    if point == "report":
        assert kept == "ingest and pose (3 runs), train, evaluate (1 run), compensate (1 command)"
    stored = re.search(r"ingest and pose of (\d+) of 3 runs", kept)
    campaign = out / "campaign.h5"
    if campaign.exists():  # never half-written: it opens, and holds at least the runs said stored
        names = metrology.Campaign(campaign).run_names()
        assert len(names) >= (int(stored[1]) if stored else 0)
    assert not _temporaries(out), "a temporary file was left behind"
    return lines[0]


def _resume_gives_the_uninterrupted_result(manifest: Path, clean: Path, out: Path, jobs: int) -> None:
    done = subprocess.run([*METRO, "campaign", "run", str(manifest), "--out", str(out), "--jobs", str(jobs),
                           "--no-progress"], cwd=out.parent, capture_output=True, text=True, check=False,
                          env={**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr
    assert not _temporaries(out)
    assert campaign_differences(clean / "campaign.h5", out / "campaign.h5") == []
    assert _outputs(out) == _outputs(clean)
    _same_model(clean / "model.pt", out / "model.pt")
    assert sorted(p.name for p in (out / "reports").iterdir()) == sorted(p.name for p in
                                                                         (clean / "reports").iterdir())


def _trials(reference, tmp_path: Path, point: str, jobs: int, trials: int, seed: int) -> None:
    manifest, clean = reference
    rng = np.random.default_rng(seed)
    for trial in range(trials):
        out = tmp_path / f"out{trial}"
        rc, err = _interrupt(manifest, out, jobs, point, rng)
        _check_interrupted(rc, err, out, point)
        _resume_gives_the_uninterrupted_result(manifest, clean, out, jobs)


def test_ctrl_c_while_the_pool_starts_is_one_line_and_resumes(linear_reference, tmp_path):
    # The pool of two starts its fork server and workers just then: no worker's traceback.
    _trials(linear_reference, tmp_path, "ingest", jobs=2, trials=2, seed=1)


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
@pytest.mark.parametrize("point", ["ingest", "store", "train", "report"])
def test_ctrl_c_matrix_of_campaign_run(reference, tmp_path, point, jobs):
    _trials(reference, tmp_path, point, jobs=jobs, trials=3, seed=10 * jobs + len(point))
