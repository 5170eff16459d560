"""benchmarks/run.py writes the goals it measured into the README's marked block, and nothing else."""

from __future__ import annotations

import importlib.util
import json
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


def _run(tmp_path, monkeypatch, name: str, *goals_args) -> Path:
    goals = _module("_goals")
    results = tmp_path / f"{name}.jsonl"
    results.write_text("", encoding="utf-8")
    monkeypatch.setenv(goals.RESULTS_ENV, str(results))
    for arguments in goals_args:
        goals.goal(*arguments)
    return results


def test_a_run_rewrites_its_rows_and_keeps_the_others(tmp_path, monkeypatch, capsys):
    run = _module("run")
    readme, store = tmp_path / "README.md", tmp_path / "goals.json"
    readme.write_text(f"# title\n\nbefore\n{run.BEGIN}\nold table\n{run.END}\nafter\n", encoding="utf-8")
    first = _run(tmp_path, monkeypatch, "first",
                 ("a.speed", "job A", "1.00 s", "bare 0.50 s (×2.00)", "≤ 2×", True),
                 ("b.rate", "job B | piped", "10 windows/s", "module 20 windows/s", "≥ 0.9×", False,
                  "too slow"))
    printed = capsys.readouterr().out
    assert "GOAL b.rate: 10 windows/s | baseline module 20 windows/s | goal ≥ 0.9×: MISSED" in printed
    run.write_goals(first, ["a", "b"], tmp_path, readme, store)
    second = _run(tmp_path, monkeypatch, "second",
                  ("a.speed", "job A", "0.90 s", "bare 0.50 s (×1.80)", "≤ 2×", True))
    run.write_goals(second, ["a"], tmp_path, readme, store)
    text = readme.read_text(encoding="utf-8")
    before, block = text.split(run.BEGIN)
    block, after = block.split(run.END)
    assert before == "# title\n\nbefore\n"
    assert after == "\nafter\n"
    assert "old table" not in block
    rows = [line for line in block.splitlines() if line.startswith("| job")]
    assert len(rows) == 2                                   # b kept from the first run, a from the second
    assert rows[0].startswith("| job A (")
    assert "| 0.90 s |" in rows[0]
    assert "| met |" in rows[0]
    assert "1.00 s" not in block
    assert rows[1].startswith("| job B \\| piped (")
    assert "**missed**: too slow |" in rows[1]
    kept = json.loads(store.read_text(encoding="utf-8"))
    assert kept["a.speed"]["run"] == "python benchmarks/run.py a"
    assert kept["b.rate"]["run"] == "python benchmarks/run.py a b"
    assert "python benchmarks/run.py a" in (tmp_path / "goals.md").read_text(encoding="utf-8")


def test_a_readme_without_the_markers_is_left_as_it_is(tmp_path, monkeypatch):
    run = _module("run")
    results = _run(tmp_path, monkeypatch, "only", ("a.speed", "job A", "1.00 s", "bare 0.50 s", "≤ 2×", None))
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n", encoding="utf-8")
    run.write_goals(results, [], tmp_path, readme, tmp_path / "goals.json")
    assert readme.read_text(encoding="utf-8") == "# no markers\n"
    assert not (tmp_path / "goals.json").exists()
    assert "| — |" in (tmp_path / "goals.md").read_text(encoding="utf-8")
