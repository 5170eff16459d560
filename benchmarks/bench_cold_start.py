"""Start-up of commands that need no model: ``metro info`` and ``metro --help`` as fresh processes.

Baseline in the same run: a bare ``python -c "import numpy, h5py"`` (what reading a
campaign cannot do without). Each command is run as the console script runs it
(``metro.cli.main:main``), alternating with the baseline, best of ``--rounds``, with
byte-compiled modules (PYTHONDONTWRITEBYTECODE is removed for the runs, as an installed
metro has its ``.pyc`` files; one warm-up run writes them). The campaign is a small one:
the sample C3D export (40 frames) ingested with its commands and layout.

Goals (issue #20): ``metro info`` <= 0.6 s and <= 2.5x the baseline; ``metro --help``
<= 0.3 s. ``python benchmarks/bench_cold_start.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import metro

REPO = Path(__file__).resolve().parent.parent
#: the folder holding the metro package this process imports (the checkout, or its src/)
METRO_PATH = str(Path(metro.__file__).resolve().parents[1])
EXPORTS = REPO / "sample_data" / "exports"
ENTRY = "import sys; from metro.cli.main import main; sys.exit(main())"


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPATH=METRO_PATH, MPLBACKEND="Agg")
    return env


def _wall(argv: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run(argv, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def _metro(*args: str) -> list[str]:
    return [sys.executable, "-c", ENTRY, *args]


def main(quick: bool = False, rounds: int | None = None) -> None:
    rounds = rounds or (3 if quick else 9)
    env = _env()
    with tempfile.TemporaryDirectory(prefix="bench_cold_") as folder:
        campaign = Path(folder) / "small.h5"
        subprocess.run(_metro("ingest", str(EXPORTS / "targets.c3d"), "-o", str(campaign), "--run", "r1",
                              "--commands", str(EXPORTS / "commands.csv"), "--layout",
                              str(EXPORTS / "layout.toml"), "--pose"),
                       check=True, env=env, capture_output=True)
        jobs = {"bare import numpy, h5py": [sys.executable, "-c", "import numpy, h5py"],
                "metro info (small campaign)": _metro("info", str(campaign)),
                "metro --help": _metro("--help")}
        for argv in jobs.values():  # warm-up: byte-compile, fill the page cache
            _wall(argv, env)
        best = {name: float("inf") for name in jobs}
        for _ in range(rounds):
            for name, argv in jobs.items():
                best[name] = min(best[name], _wall(argv, env))
    base = best["bare import numpy, h5py"]
    goals = {"metro info (small campaign)": (0.6, 2.5), "metro --help": (0.3, None)}
    print(f"best of {rounds} fresh processes each, alternating:")
    for name, wall in best.items():
        line = f"  {name:<30} {wall:6.3f} s  ({wall / base:4.2f}x the bare import)"
        if name in goals:
            limit_s, ratio = goals[name]
            met = wall <= limit_s and (ratio is None or wall / base <= ratio)
            target = f"<= {limit_s} s" + (f" and <= {ratio}x" if ratio else "")
            line += f"  goal {target}: {'met' if met else 'MISSED'}"
        print(line)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=None)
    parser.add_argument("--quick", action="store_true")
    arguments = parser.parse_args()
    main(quick=arguments.quick, rounds=arguments.rounds)
