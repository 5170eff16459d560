"""Commands that load or train no model never import torch (issue #20 point 4).

Each command runs as a technician runs it, in a fresh process through the console entry
point (``metro.cli.main:main``); at exit the process writes which heavy libraries it
imported. torch is loaded only by ``models/__init__.py`` on first use of a model name
(train, load_predictor ...). The start-up time itself is a benchmark
(benchmarks/bench_cold_start.py: ``metro info`` and ``metro --help`` against a bare
``import numpy, h5py`` in the same run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import metro

REPO = Path(__file__).resolve().parent.parent
#: the folder holding the metro package this process imports (the checkout, or its src/)
METRO_PATH = str(Path(metro.__file__).resolve().parents[1])
SAMPLE = REPO / "sample_data"
EXPORTS = SAMPLE / "exports"
HEAVY = ("torch", "matplotlib", "open3d", "pandas", "scipy")

# the console script, with a note at exit of the heavy top-level modules it imported
_DRIVER = """
import atexit, json, sys
note, heavy = sys.argv[1], set(json.loads(sys.argv[2]))
def _note():
    with open(note, "w") as handle:
        json.dump(sorted({m.split(".")[0] for m in sys.modules} & heavy), handle)
atexit.register(_note)
sys.argv = ["metro", *sys.argv[3:]]
from metro.cli.main import main
main()
"""


def _run(tmp_path: Path, *args: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    note = tmp_path / "modules.json"
    env = {**os.environ, "PYTHONPATH": METRO_PATH, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", _DRIVER, str(note), json.dumps(HEAVY), *args],
                          capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc, json.loads(note.read_text())


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("cold")
    path = folder / "c.h5"
    _run(folder, "ingest", str(EXPORTS / "targets.c3d"), "-o", str(path), "--run", "r1",
         "--commands", str(EXPORTS / "commands.csv"), "--layout", str(EXPORTS / "layout.toml"), "--pose")
    return path  # posed: the export case needs no earlier case on the same worker


def test_help_imports_no_numerical_library(tmp_path):
    proc, heavy = _run(tmp_path, "--help")
    assert "info" in proc.stdout
    assert heavy == []


def test_info_imports_no_torch_pandas_scipy_or_matplotlib(tmp_path, campaign):
    # what info needs is numpy, h5py and click: each of these would cost it 0.1-3 s of start-up
    proc, heavy = _run(tmp_path, "info", str(campaign))
    assert "r1: targets" in proc.stdout
    assert heavy == [], heavy


@pytest.mark.parametrize("args", [
    ("ingest", str(EXPORTS / "targets.c3d"), "-o", "{c}", "--run", "r2", "--commands",
     str(EXPORTS / "commands.csv"), "--layout", str(EXPORTS / "layout.toml"), "--pose"),
    ("pose", "{c}", "--run", "r1", "--replace"),
    ("export", "{c}", "--run", "r1", "--what", "poses", "-o", "{d}/poses.csv"),
    ("annotate", "{c}", "--operator", "A. Tester"),
    ("report", "{c}", "--runs", "r1", "--format", "html", "-o", "{d}/report"),
], ids=lambda args: args[0])
def test_commands_without_a_model_never_import_torch(tmp_path, campaign, args):
    args = [a.format(c=campaign, d=tmp_path) for a in args]
    _, heavy = _run(tmp_path, *args)
    assert "torch" not in heavy, f"metro {args[0]} imported torch"


def test_training_imports_torch_where_it_is_needed(tmp_path):
    # the check above can fail: a command that does load a model shows torch in the note
    proc, heavy = _run(tmp_path, "train", "--help")
    assert "torch" not in heavy  # its help does not
    from metro import models

    assert "SequenceNet" in dir(models)
    assert "train" in models.__all__
    code = "import sys; from metro import models; models.train; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": METRO_PATH})
    assert out.stdout.strip() == "True"


def test_the_lazily_loaded_names_are_the_packages_public_names():
    from metro import metrology, models
    from metro.metrology import _io

    assert set(metrology._IO_NAMES) == set(_io.__all__)  # a new reader is listed there too
    assert set(metrology._IO_NAMES) <= set(metrology.__all__)
    assert set(metrology._IO_NAMES) <= set(dir(metrology))
    for name in models._NEEDS_TORCH:
        assert name in models.__all__
        assert getattr(models, name) is not None
    assert metrology.read_targets is _io.read_targets
    with pytest.raises(AttributeError, match="no attribute 'read_nothing'"):
        metrology.read_nothing  # noqa: B018 - the look-up is the test
