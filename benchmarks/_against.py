"""Run a snippet with another checkout's metro (``--against=PATH``: the previous release beside this one)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def against_tree() -> str | None:
    """The ``--against=PATH`` argument of this benchmark run, or None."""
    return next((a.split("=", 1)[1] for a in sys.argv if a.startswith("--against=")), None)


def run_in_tree(tree: str, code: str) -> list[str]:
    """Run ``code`` in a fresh interpreter that imports metro from ``tree``; its last output line, split."""
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    # cwd: ``python -c`` puts the working directory before PYTHONPATH on sys.path
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=Path(tree).resolve(),
                          capture_output=True, text=True, check=True)
    return done.stdout.strip().splitlines()[-1].split()
