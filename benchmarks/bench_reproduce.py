"""``metro reproduce prediction``: its trainings one after the other against side by side, one core each.

The study trains 32 models (2 scenarios x 2 trajectories x 8 variants; 12 of them
networks) on independent tasks.  Measured here on a reduced protocol (every scenario,
trajectory and model, but ``E`` epochs instead of the paper's 500; the networks' cost
per epoch is constant):

- serial, in this process, with each task's CPU time (``time.process_time``);
- parallel, ``batch.LocalExecutor(jobs = cores)``: worker processes of one thread each,
  the same rows (checked).

Goal (issue #25): the full protocol <= 8 min on 2 cores, or, where the trainings' CPU
time makes that impossible, the total CPU time / cores + <= 10 %.  Without ``--quick``
the full protocol is then run as the technician types it, ``metro reproduce prediction``
(500 epochs, a fresh process and its worker processes): its wall time and the CPU time
of all its processes (``getrusage`` of the children) are both measured, so the goal's
two figures come from the same run; ``--quick`` only extrapolates them from the reduced
run (the network tasks' CPU time x 500 / E, the other tasks' as measured).
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))   # benchmarks are loaded as files
from _goals import goal  # noqa: E402


class _TimedInProcess:
    """Runs the tasks in this process, one after the other, recording each task's CPU time."""

    def __init__(self) -> None:
        self.cpu_s: list[float] = []

    def map_unordered(self, fn, tasks):
        for index, task in enumerate(tasks):
            start = time.process_time()
            result = fn(task)
            self.cpu_s.append(time.process_time() - start)
            yield index, result


def _makespan(cpu_s: list[float], workers: int) -> float:
    """Finish time of tasks handed in order to the first free of ``workers`` (greedy list scheduling)."""
    free = [0.0] * workers
    for seconds in cpu_s:
        free[free.index(min(free))] += seconds
    return max(free)


def main(quick: bool = False) -> None:
    from metro.batch import LocalExecutor, default_jobs
    from metro.models import ModelConfig
    from metro.studies import MODEL_VARIANTS, reproduce_prediction

    epochs = 10 if quick else 50
    cores = default_jobs()
    print(f"reduced protocol: 2 scenarios x 2 trajectories x {len(MODEL_VARIANTS)} models, {epochs} epochs "
          f"(paper 500), 10 cycles; {cores} cores, load average {os.getloadavg()[0]:.1f}")
    timed = _TimedInProcess()
    start = time.perf_counter()
    serial = reproduce_prediction(epochs=epochs, executor=timed)
    serial_s = time.perf_counter() - start
    start = time.perf_counter()
    parallel = reproduce_prediction(epochs=epochs, executor=LocalExecutor(jobs=cores))
    parallel_s = time.perf_counter() - start

    def rows(result):
        return [{k: v for k, v in row.__dict__.items() if k != "train_s"} for row in result.rows]

    same = rows(serial) == rows(parallel)
    # the tasks ran networks first (the study's order): the first 12 of 32 are the networks
    network = [ModelConfig.for_kind(kind).has_network for kind, _ in MODEL_VARIANTS.values()]
    networks = sum(network) * 4
    net_cpu, other_cpu = sum(timed.cpu_s[:networks]), sum(timed.cpu_s[networks:])
    total_cpu = net_cpu + other_cpu
    print(f"  serial, in process:      {serial_s:7.1f} s wall, {total_cpu:7.1f} s CPU "
          f"({networks} network trainings {net_cpu:.1f} s, {len(timed.cpu_s) - networks} others "
          f"{other_cpu:.1f} s)")
    # against the serial wall time / cores: what the parallel run adds (worker start, imbalance),
    # with the machine's share of CPU the same in both runs (a shared machine stretches both)
    overhead = parallel_s / (serial_s / cores)
    print(f"  parallel, {cores} processes:   {parallel_s:7.1f} s wall   x{serial_s / parallel_s:.2f} faster; "
          f"serial wall / cores = {serial_s / cores:.1f} s, overhead {100 * (overhead - 1):+.0f} %; "
          f"rows identical to the serial run: {same}  (load average {os.getloadavg()[0]:.1f})")
    if serial_s > 1.5 * total_cpu:
        print(f"  note: the serial run had {100 * total_cpu / serial_s:.0f} % of a core (a shared machine): "
              "its wall times are the machine's, not metro's")
    # on idle cores the parallel wall time is the schedule's: the tasks, in the study's order and
    # with their measured CPU, handed to the first free worker (what LocalExecutor does)
    span = _makespan(timed.cpu_s, cores)
    print(f"  the tasks' measured CPU, scheduled as the executor hands them out over {cores} workers: "
          f"{span:.1f} s = CPU / cores x{span / (total_cpu / cores):.3f} (the imbalance of the last tasks)")
    full_cpu = net_cpu * 500 / epochs + other_cpu
    full_span = _makespan([c * (500 / epochs if i < networks else 1.0) for i, c in enumerate(timed.cpu_s)],
                          cores)
    print(f"  the same at 500 epochs: {full_span / 60:.2f} min = CPU / cores "
          f"x{full_span / (full_cpu / cores):.3f}, + the workers' start (an interpreter and torch "
          f"each, ~2 s CPU) on idle cores")
    full_wall = full_cpu / cores * overhead
    print(f"  extrapolated to 500 epochs (network CPU x {500 / epochs:g}): {full_cpu / 60:.1f} min CPU, "
          f"/ {cores} cores = {full_cpu / cores / 60:.1f} min on idle cores; with this run's overhead "
          f"{full_wall / 60:.1f} min; goal <= 8 min: {'met' if full_wall <= 480 else 'MISSED'}, "
          f"or CPU / cores + <= 10 %: "
          f"{'met' if full_wall <= 1.1 * full_cpu / cores else 'MISSED'} (extrapolated, not measured)")
    if quick:
        return
    wall, cpu = _full_protocol()
    print(f"  the full protocol as typed, `metro reproduce prediction` (500 epochs, {cores} workers): "
          f"{wall / 60:.2f} min wall, {cpu / 60:.2f} min CPU in all its processes; CPU / cores "
          f"{cpu / cores / 60:.2f} min, wall = x{wall / (cpu / cores):.3f} that  (load average "
          f"{os.getloadavg()[0]:.1f})")
    goal("reproduce.prediction",
         f"`metro reproduce prediction`, the paper's protocol (2 scenarios × 2 trajectories × "
         f"{len(MODEL_VARIANTS)} models, 500 epochs, 10 cycles) as typed, on {cores} worker processes "
         "(`bench_reproduce`: wall, and CPU of every process of the command)",
         f"**{wall / 60:.2f} min** wall = CPU / cores ×{wall / (cpu / cores):.3f}",
         f"the same command's CPU in all its processes {cpu / 60:.2f} min, / {cores} cores = "
         f"{cpu / cores / 60:.2f} min; the reduced run (E = {epochs}) one after the other: rows identical "
         f"to the parallel run: {same}",
         "≤ 8 min, or CPU / cores + ≤ 10 %",
         (wall <= 480 or wall <= 1.1 * cpu / cores) and same,
         "" if same else "the parallel rows differ from the serial ones")


def _full_protocol(*options: str) -> tuple[float, float]:
    """Wall and CPU seconds (the command's process and every process under it) of the study as typed.

    The workers are children of the forkserver, not of the command, so ``getrusage`` of the
    children misses them: every process of the tree is sampled (psutil) every 0.2 s and the
    last CPU time seen of each is summed (each worker lives until the pool closes; at most
    the last 0.2 s of each goes uncounted).
    """
    import psutil

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    seen: dict[int, float] = {}
    with tempfile.TemporaryDirectory() as folder:
        command = subprocess.Popen([sys.executable, "-c", "from metro.cli.main import main; main()",
                                    "reproduce", "prediction", "--no-progress", "--out", folder, *options],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        root = psutil.Process(command.pid)
        while command.poll() is None:
            try:
                tree = [root, *root.children(recursive=True)]
            except psutil.NoSuchProcess:
                break
            for process in tree:
                try:
                    times = process.cpu_times()
                except psutil.Error:
                    continue
                seen[process.pid] = times.user + times.system
            time.sleep(0.2)
        _, error = command.communicate()
        if command.returncode:
            raise RuntimeError(f"metro reproduce prediction failed: {error.decode()[-500:]}")
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)   # the command's own process, complete
    own = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    seen[command.pid] = max(seen.get(command.pid, 0.0), own)
    return wall, sum(seen.values())

if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
