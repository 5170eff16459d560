"""The cost of durable outputs: ``fsync`` of the temporary before the rename and of the folder after.

Measured in one run, alternating, best of ``--rounds``: the same work with the real
``os.fsync`` and with ``os.fsync`` made a no-op (the baseline: what metro did before the
writes were durable). Three workloads:

- ``metro ingest`` of the demo sample (``sample_data/exports/targets_points.csv``, with its
  layout and commands) into a new campaign: ``workflows.ingest_run``;
- the campaign runner's step records: ``state.json`` rewritten once per record, 60
  records (the demo campaign writes about that many);
- 40 small report-sized files (20 kB each) written one by one through ``core.atomic_path``.

The numbers depend on the disk (a laptop SSD, a network share, a VM's virtual disk):
report them with the machine. ``python benchmarks/bench_fsync.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data" / "exports"


def _ingest(folder: Path) -> None:
    from metro import workflows

    workflows.ingest_run(folder / "c.h5", [SAMPLE / "targets_points.csv"], "sample",
                         files=workflows.RunFiles(commands=SAMPLE / "commands.csv",
                                                  layout=SAMPLE / "layout.toml"))


def _records(folder: Path) -> None:
    from metro.batch import StepState

    state = StepState(folder)
    for k in range(60):
        state.record("pose", f"run_{k:02d}", f"{k:064x}", summary={"frames": 400, "flagged": 0})


def _small_files(folder: Path) -> None:
    from metro.core import atomic_path

    payload = b"x" * 20_000
    for k in range(40):
        with atomic_path(folder / f"figure_{k:02d}.svg") as tmp:
            tmp.write_bytes(payload)


def _timed(work: Callable[[Path], None], durable: bool) -> float:
    real = os.fsync
    folder = Path(tempfile.mkdtemp(prefix="bench_fsync_", dir=REPO / "benchmarks" / "out"))
    if not durable:
        os.fsync = lambda _fd: None  # the baseline: rename without flushing
    try:
        start = time.perf_counter()
        work(folder)
        return time.perf_counter() - start
    finally:
        os.fsync = real
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    (REPO / "benchmarks" / "out").mkdir(exist_ok=True)  # on the disk the outputs go to, not a tmpfs
    _ingest(Path(tempfile.mkdtemp()))  # warm the imports and caches once, untimed
    print(f"{'workload':<34} {'no fsync s':>11} {'fsync s':>9} {'ratio':>6} {'added ms':>9}")
    for name, work in (("ingest of the demo sample", _ingest), ("60 step records (state.json)", _records),
                       ("40 small files of 20 kB", _small_files)):
        plain, durable = [], []
        for _ in range(args.rounds):
            plain.append(_timed(work, durable=False))
            durable.append(_timed(work, durable=True))
        base, cost = min(plain), min(durable)
        print(f"{name:<34} {base:>11.4f} {cost:>9.4f} {cost / base:>6.2f} {(cost - base) * 1e3:>9.1f}")


if __name__ == "__main__":
    main()
