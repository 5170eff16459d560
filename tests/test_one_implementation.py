"""Issue #12: one implementation per job - no compiled twin is loaded, no engine switch is offered."""

from __future__ import annotations

import dataclasses
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

from metro import metrology, workflows

REPO = Path(__file__).resolve().parent.parent


def test_importing_metro_loads_no_numba():
    script = ("import sys, metro.metrology, metro.workflows, metro.batch, metro.cli.main; "
              "print('numba' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO,
                            timeout=120, check=True)
    assert result.stdout.strip() == "False"


@pytest.mark.parametrize("function", [metrology.read_targets, metrology.read_points, metrology.derive_poses,
                                      metrology.assign_target_ids, workflows.ingest_run, workflows.pose_run,
                                      workflows.read_measurement])
def test_no_engine_keyword(function):
    assert "engine" not in inspect.signature(function).parameters
    assert "engine" not in {f.name for f in dataclasses.fields(metrology.PoseOptions)}
