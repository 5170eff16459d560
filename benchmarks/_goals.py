"""The goal lines of the benchmarks: printed, and collected into the run's results file.

A benchmark calls :func:`goal` once per goal it measures, with the figure, the baseline
measured in the same run and the verdict.  ``benchmarks/run.py`` points
``METRO_BENCH_RESULTS`` at a JSON-lines file for the run and, at the end, writes the
goals table (``out/bench/goals.md``) from it and, with ``--readme``, keeps each goal's
record in ``benchmarks/goals.json`` and writes README.md's goals table (between the
markers ``<!-- bench-goals:begin -->`` and ``<!-- bench-goals:end -->``) from there, each
row naming its run.  So the README's figures are copied by the tool, not by hand.
"""

from __future__ import annotations

import json
import os
import platform
import time

RESULTS_ENV = "METRO_BENCH_RESULTS"


def machine() -> str:
    """The machine in words: CPU model, cores, and the load average now."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        model = names[0] if names else model
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def goal(key: str, what: str, measured: str, baseline: str, target: str, met: bool | None,
         reason: str = "") -> None:
    """Print one goal line and append it to the run's results file (when the runner set one).

    Parameters
    ----------
    key : str
        Stable identifier (``"models.training"``): the table keeps the order of the run.
    what : str
        The job and how it was measured.
    measured : str
        This tree's figure, with units.
    baseline : str
        The baseline measured in the same run, with units and the ratio.
    target : str
        The goal as the issue states it.
    met : bool or None
        None: no verdict (a figure without a goal).
    reason : str
        Why a goal is missed (printed and tabled with the verdict).
    """
    verdict = "—" if met is None else ("met" if met else f"**missed**{': ' + reason if reason else ''}")
    load = os.getloadavg()[0]
    print(f"  GOAL {key}: {measured} | baseline {baseline} | goal {target}: "
          f"{'no verdict' if met is None else ('met' if met else 'MISSED')} (load {load:.1f})", flush=True)
    path = os.environ.get(RESULTS_ENV)
    if not path:
        return
    record = {"key": key, "what": what, "measured": measured, "baseline": baseline, "goal": target,
              "verdict": verdict, "load": round(load, 1),
              "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(record) + "\n")


def table(records: list[dict], with_run: bool = False) -> str:
    """The Markdown goals table of ``records`` (the last record of each key, in the order of the keys).

    ``with_run``: each row names its run (time, tree) beside its load.
    """
    latest: dict[str, dict] = {}
    for record in records:
        latest.pop(record["key"], None)
        latest[record["key"]] = record
    lines = ["| what | measured | baseline in the same run | goal | verdict |",
             "| --- | --- | --- | --- | --- |"]
    for record in latest.values():
        run = f"{record['time']}, tree `{record['tree']}`, " if with_run else ""
        cells = [f"{record['what']} ({run}load {record['load']:.1f})", record["measured"], record["baseline"],
                 record["goal"], record["verdict"]]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines) + "\n"
