"""``metro simulate`` of long runs at 100 Hz: linear in the duration, all formats against points only.

Fresh ``metro simulate`` processes (a 0.1 Hz sine on x, 1000 samples per cycle = 100 Hz),
at two durations D and 4 D, each with ``--formats points`` (the baseline: the simulation
and one export) and ``--formats all`` (every export format, including one file per epoch),
in the same run. Goals (issue #20): 4x the duration costs <= ~4.5x the time; all formats
cost about the points run plus writing the other files (before: a 10-min run with all
formats did not finish in 15 min, ~20 s with points: the per-epoch writer listed the
output folder for every file). ``python benchmarks/bench_simulate.py [--quick] [--minutes M]``
(D = 1 min, 0.5 min with --quick).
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
ENTRY = "import sys; from metro.cli.main import main; sys.exit(main())"


def _simulate(minutes: float, formats: str, out: Path) -> float:
    env = {**os.environ, "PYTHONPATH": METRO_PATH, "MPLBACKEND": "Agg"}
    argv = [sys.executable, "-c", ENTRY, "simulate", "--frequency-hz", "0.1", "--cycles", f"{minutes * 6:g}",
            "--samples-per-cycle", "1000", "--formats", formats, "-o", str(out)]
    start = time.perf_counter()
    subprocess.run(argv, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(quick: bool = False, minutes: float | None = None) -> None:
    minutes = minutes or (0.5 if quick else 1.0)
    times: dict[tuple[float, str], float] = {}
    with tempfile.TemporaryDirectory(prefix="bench_simulate_") as folder:
        for duration in (minutes, 4 * minutes):
            for formats in ("points", "all"):
                out = Path(folder) / f"{duration}_{formats}"
                times[duration, formats] = _simulate(duration, formats, out)
    print("metro simulate at 100 Hz, fresh processes (wall s):")
    for duration in (minutes, 4 * minutes):
        points, every = times[duration, "points"], times[duration, "all"]
        print(f"  {duration:5.2f} min ({int(duration * 6000)} samples): points {points:6.1f} s, all formats "
              f"{every:6.1f} s ({every / points:4.1f}x points, +{every - points:.1f} s for the other files)")
    ratio = times[4 * minutes, "all"] / times[minutes, "all"]
    print(f"  4x the duration, all formats: {ratio:.2f}x the time (goal <= ~4.5x: "
          f"{'met' if ratio <= 4.5 else 'MISSED'}); points only: "
          f"{times[4 * minutes, 'points'] / times[minutes, 'points']:.2f}x")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--minutes", type=float, default=None)
    arguments = parser.parse_args()
    main(quick=arguments.quick, minutes=arguments.minutes)
