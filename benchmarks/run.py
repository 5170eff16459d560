"""Run every benchmark (benchmarks/bench_*.py) and print its results.

Each module defines ``main(quick: bool = False) -> None`` that measures its subject
and a baseline in the same run and prints the ratio.  ``make bench`` runs them all;
``python benchmarks/run.py NAME ...`` runs the named ones (``fk``, ``ingest``, ...).

Every goal a benchmark measures is also collected (``benchmarks/_goals.py``) into
``out/bench/results.jsonl``; at the end the run's goals table is written to
``out/bench/goals.md`` and, with ``--readme``, merged into ``benchmarks/goals.json`` (the
last run of each goal) and written from there into README.md between the markers
``<!-- bench-goals:begin -->`` and ``<!-- bench-goals:end -->`` (the rest of the README
is left as it is): a run of some benchmarks rewrites their rows and keeps the others'.
``--against=PATH`` is read by the benchmarks that time a previous release's tree beside
this one.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = ROOT / "out" / "bench"
BEGIN, END = "<!-- bench-goals:begin -->", "<!-- bench-goals:end -->"

sys.path.insert(0, str(HERE))
import _goals  # noqa: E402  (benchmarks are loaded as files, next to this one)


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _commit() -> str:
    try:
        done = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                              capture_output=True, text=True, check=True)
        return done.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "not a git checkout"


def write_goals(results: Path, argv: list[str], out: Path, readme: Path | None, store: Path,
                tree: str | None = None) -> None:
    """Write the run's goals table to ``out``/goals.md; with ``readme``, merge into ``store`` and the README.

    ``store`` (benchmarks/goals.json) keeps, per goal, the record of the last run that
    measured it; the README's block is the table of all of them, each row naming its run
    (time, tree, load), so a run of some benchmarks updates their rows and keeps the others'.
    """
    records = [json.loads(line) for line in results.read_text(encoding="utf-8").splitlines() if line]
    if not records:
        print("no goal was measured in this run: goals table not written")
        return
    command = " ".join(["python benchmarks/run.py", *argv])
    tree = tree or _commit()
    machine = _goals.machine()
    for record in records:
        record.update(run=command, tree=tree, machine=machine)
    header = (f"Goals of one run: `{command}`, {records[0]['time']} to {records[-1]['time']}, tree "
              f"`{tree}`, {machine}, no GPU used. Each figure's baseline was measured in "
              f"the same run; the load average is given per row (the machine may be shared).\n\n")
    _replace(out / "goals.md", header + _goals.table(records))
    print(f"\ngoals table: {out / 'goals.md'} ({len({r['key'] for r in records})} goals)")
    if readme is None:
        return
    current = readme.read_text(encoding="utf-8")
    if current.count(BEGIN) != 1 or current.count(END) != 1:
        print(f"{readme}: expected one {BEGIN} ... {END} block; not changed")
        return
    kept = json.loads(store.read_text(encoding="utf-8")) if store.exists() else {}
    for record in records:
        kept[record["key"]] = record
    _replace(store, json.dumps(kept, indent=1, ensure_ascii=False) + "\n")
    text = (f"Written by `python benchmarks/run.py --readme` from `benchmarks/{store.name}` (the last run of "
            "each goal). "
            "Each row names the run that measured it; its baseline was measured in that same run.\n\n"
            + _goals.table(list(kept.values()), with_run=True))
    before, rest = current.split(BEGIN)
    _, after = rest.split(END)
    _replace(readme, f"{before}{BEGIN}\n{text}{END}{after}")
    print(f"{readme}: the rows of {len(records)} goal record(s) of this run written")


def _replace(path: Path, text: str) -> None:
    from metro.core import atomic_path  # the project's atomic write (temporary, fsync, rename)

    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def main(argv: list[str]) -> int:
    quick = "--quick" in argv
    readme = "--readme" in argv
    names = [a for a in argv if not a.startswith("-")]
    paths = sorted(HERE.glob("bench_*.py"))
    if names:
        paths = [p for p in paths if p.stem.removeprefix("bench_") in names]
    tree = _commit()  # the tree measured (a commit during the run does not change it)
    OUT.mkdir(parents=True, exist_ok=True)
    results = OUT / "results.jsonl"
    results.write_text("", encoding="utf-8")
    os.environ[_goals.RESULTS_ENV] = str(results)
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
    to_readme = readme and not failures and not quick
    write_goals(results, [a for a in argv if a != "--readme"], OUT, ROOT / "README.md" if to_readme else None,
                HERE / "goals.json", tree)
    if readme and (failures or quick):
        why = "a benchmark failed" if failures else "--quick figures are not the goals'"
        print(f"README.md not changed: {why}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
