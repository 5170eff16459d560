"""Pose derivation alone: ``derive_poses`` of 1 h at 100 Hz (360,000 frames x 8 targets).

The file is ``bench_ingest_pose``'s synthetic points CSV (a smooth motion seen by a camera,
20 um noise, exported sigmas). Measured in one process, rounds interleaved, best of 3:
the bare ``pandas.read_csv`` of that file (the baseline), ``read_targets`` (sniff, parse,
validate) and ``derive_poses`` of the table in memory (circle fits, frames, platform2base,
first-order 6x6 covariance and U, gate, flags). Wall and CPU time of this process (CPU is
what a shared machine leaves comparable). Goal (issue #25): ``derive_poses`` <= 1.5 s.

With ``--against=PATH`` (a checkout of the previous release, e.g. ``git worktree add
--detach /tmp/prev ef1b5b3``) ``derive_poses`` of the same file also runs with that tree's
code in fresh processes of this run, interleaved with this tree's rounds, and the ratio is
printed. ``--quick``: 36,000 frames (6 minutes).
"""

from __future__ import annotations

import gc
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

GOAL_1H_S = 1.5
HERE = Path(__file__).resolve().parent


def _ingest_bench():
    """bench_ingest_pose, for its synthetic file and its ``derive_poses`` call (one definition)."""
    spec = importlib.util.spec_from_file_location("bench_ingest_pose", HERE / "bench_ingest_pose.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _timed(fn, *args) -> tuple[float, float]:
    """Wall and CPU (process) seconds of one call."""
    gc.collect()
    start, cpu_start = time.perf_counter(), time.process_time()
    fn(*args)
    return time.perf_counter() - start, time.process_time() - cpu_start


def main(quick: bool = False) -> None:
    import pandas as pd

    from metro import metrology

    bench = _ingest_bench()
    n_frames = 36_000 if quick else 360_000
    against = bench._against().against_tree()
    with tempfile.TemporaryDirectory() as folder:
        csv = Path(folder) / "targets_points.csv"
        bench._write_campaign_file(csv, n_frames)
        print(f"{n_frames} frames x 8 targets, points CSV {csv.stat().st_size / 1e6:.0f} MB; load average "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
        table = metrology.read_targets(csv)
        cases = {"bare": (pd.read_csv, csv), "read": (metrology.read_targets, csv),
                 "derive": (bench._derive, table)}
        best: dict[str, tuple[float, float]] = {}
        for _ in range(3):  # interleaved rounds (shared machine), best wall and best CPU of each
            for name, (fn, *args) in cases.items():
                wall, cpu = _timed(fn, *args)
                old = best.get(name, (float("inf"), float("inf")))
                best[name] = (min(old[0], wall), min(old[1], cpu))
            if against:
                wall, cpu = bench._previous_derive(against, csv)
                old = best.get("previous", (float("inf"), float("inf")))
                best["previous"] = (min(old[0], wall), min(old[1], cpu))
        print(f"best of 3 interleaved rounds; load average now {os.getloadavg()[0]:.1f}")
        bare = best["bare"]
        for name, label in (("bare", "bare pandas.read_csv (baseline)"), ("read", "read_targets"),
                            ("derive", "derive_poses (first-order U)"),
                            ("previous", "derive_poses, previous release (same run)")):
            if name in best:
                wall, cpu = best[name]
                print(f"{label:<44}wall {wall:7.2f} s ({wall / bare[0]:5.2f}x bare)  cpu {cpu:7.2f} s "
                      f"({cpu / bare[1]:5.2f}x bare)")
        derive = best["derive"]
        if against:
            old = best["previous"]
            print(f"{'  previous / this':<44}wall {old[0] / derive[0]:6.2f}x             cpu "
                  f"{old[1] / derive[1]:6.2f}x")
        if not quick:
            print(f"goal: derive_poses 1 h <= {GOAL_1H_S} s: wall {derive[0]:.2f} s "
                  f"({'met' if derive[0] <= GOAL_1H_S else 'MISSED'}), cpu {derive[1]:.2f} s "
                  f"({'met' if derive[1] <= GOAL_1H_S else 'MISSED'})")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
