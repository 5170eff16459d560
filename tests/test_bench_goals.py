"""benchmarks/run.py writes one run's goals into the README's marked block, and nothing else."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _module(name: str):
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{name}_under_test", BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(BENCHMARKS))


def test_goals_of_a_run_replace_the_readme_block_only(tmp_path, monkeypatch, capsys):
    goals, run = _module("_goals"), _module("run")
    results = tmp_path / "results.jsonl"
    results.write_text("", encoding="utf-8")
    monkeypatch.setenv(goals.RESULTS_ENV, str(results))
    goals.goal("a.speed", "job A", "1.00 s", "bare 0.50 s (×2.00)", "≤ 2×", True)
    goals.goal("b.rate", "job B | piped", "10 windows/s", "module 20 windows/s", "≥ 0.9×", False, "too slow")
    goals.goal("a.speed", "job A", "0.90 s", "bare 0.50 s (×1.80)", "≤ 2×", True)     # rerun: the last counts
    printed = capsys.readouterr().out
    assert "GOAL b.rate: 10 windows/s | baseline module 20 windows/s | goal ≥ 0.9×: MISSED" in printed
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n\nbefore\n{run.BEGIN}\nold table\n{run.END}\nafter\n", encoding="utf-8")
    run.write_goals(results, ["models", "pose"], tmp_path, readme)
    text = readme.read_text(encoding="utf-8")
    before, block = text.split(run.BEGIN)
    block, after = block.split(run.END)
    assert before == "# title\n\nbefore\n"
    assert after == "\nafter\n"
    assert "python benchmarks/run.py models pose" in block
    assert "old table" not in block
    rows = [line for line in block.splitlines() if line.startswith("| job")]
    assert len(rows) == 2
    assert rows[0].startswith("| job B \\| piped (load ")
    assert "**missed**: too slow |" in rows[0]
    assert "| 0.90 s |" in rows[1]
    assert "| met |" in rows[1]
    assert "1.00 s" not in block
    assert (tmp_path / "goals.md").read_text(encoding="utf-8") in text


def test_a_readme_without_the_markers_is_left_as_it_is(tmp_path, monkeypatch):
    goals, run = _module("_goals"), _module("run")
    results = tmp_path / "results.jsonl"
    results.write_text("", encoding="utf-8")
    monkeypatch.setenv(goals.RESULTS_ENV, str(results))
    goals.goal("a.speed", "job A", "1.00 s", "bare 0.50 s", "≤ 2×", None)
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n", encoding="utf-8")
    run.write_goals(results, [], tmp_path, readme)
    assert readme.read_text(encoding="utf-8") == "# no markers\n"
    assert "| — |" in (tmp_path / "goals.md").read_text(encoding="utf-8")
