"""Run every benchmark (benchmarks/bench_*.py) and print its results.

Each module defines ``main(quick: bool = False) -> None`` that measures its subject
and a baseline in the same run and prints the ratio.  ``make bench`` runs them all;
``python benchmarks/run.py NAME ...`` runs the named ones (``fk``, ``ingest``, ...).
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str]) -> int:
    quick = "--quick" in argv
    names = [a for a in argv if not a.startswith("-")]
    paths = sorted(HERE.glob("bench_*.py"))
    if names:
        paths = [p for p in paths if p.stem.removeprefix("bench_") in names]
    failures = 0
    for path in paths:
        print(f"\n=== {path.stem} ===", flush=True)
        start = time.perf_counter()
        try:
            _load(path).main(quick=quick)
        except Exception as exc:  # noqa: BLE001 - report and continue with the others
            failures += 1
            print(f"FAILED: {type(exc).__name__}: {exc}")
        print(f"({time.perf_counter() - start:.1f} s)", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
