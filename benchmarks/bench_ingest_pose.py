"""Ingest + pose of a 1-hour 100 Hz campaign (360,000 frames x 8 targets, points CSV).

Measured in one run: a bare ``pandas.read_csv`` of the same file (the baseline) and
metro's whole path: ``workflows.ingest_run`` (sniff, parse, validate, store targets in
the campaign HDF5) followed by ``workflows.pose_run`` (read the targets back, circle
fits, frames, platform2base, first-order 6x6 covariance and U, flags, store the
poses), with each HDF5 policy (``compression=``: gzip, none, auto; h5py's own
filters).  Wall and CPU time (a pass without tracemalloc) and peak traced memory (a
second pass with tracemalloc), each beside the baseline's, with ratios.  Goal: ingest
+ pose within 2x the bare parse, peak memory within 3x the table's in-memory size.

The pose maths is the vectorised NumPy path (the one implementation). The technician's
view is timed too: ``metro ingest`` + ``metro pose`` and ``metro ingest --pose`` as fresh
processes (interpreter and imports included, byte-compiled modules as an installed copy has
them) against a fresh process running the bare parse, on this file and on a typical 5-minute
run (30,000 frames).
``--quick`` uses 36,000 frames (6 minutes).

Issue #25's goals: ``derive_poses`` of 1 h at 100 Hz <= 1.5 s (the previous release: 4.65 s,
docs/performance.md) and a fresh ``metro ingest --pose`` <= 2x a fresh bare ``read_csv``.
With ``--against=PATH`` (a checkout of the previous release, e.g. ``git worktree add --detach
/tmp/prev ef1b5b3``; pass its ``src`` folder when it has one) ``derive_poses`` of the same file
and the fresh ``metro ingest --pose`` are also timed with that tree's code in fresh processes of
this run, interleaved, and the ratios printed.
"""

from __future__ import annotations

import gc
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))   # benchmarks are loaded as files
from _goals import goal  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
PREVIOUS_RELEASE_DERIVE_1H_S = 4.65  # docs/performance.md: derive_poses, 1 h at 100 Hz, before issue #25
ROBOT = REPO / "sample_data" / "robots" / "lab_hexapod.toml"
LAYOUT = REPO / "sample_data" / "layouts" / "default.toml"



def _run_folder(campaign: Path) -> Path:
    return campaign.with_name(campaign.name + ".d")  # the index's run files (docs/hdf5-layout.md)


def _campaign_bytes(campaign: Path) -> int:
    """The campaign's size on disk: the index and every run file beside it."""
    folder = _run_folder(campaign)
    files = [campaign, *(folder.rglob("*") if folder.is_dir() else ())]
    return sum(f.stat().st_size for f in files if f.is_file())


def _remove_campaign(campaign: Path) -> None:
    campaign.unlink(missing_ok=True)
    shutil.rmtree(_run_folder(campaign), ignore_errors=True)

def _write_campaign_file(path: Path, n_frames: int, rate_hz: float = 100.0) -> int:
    """Points CSV of a smooth synthetic motion seen by a camera; returns the row count."""
    import pandas as pd

    from metro.core import matrices_from_poses
    from metro.kinematics import StewartPlatform, TargetLayout

    robot = StewartPlatform.from_toml(ROBOT)
    layout = TargetLayout.from_toml(LAYOUT)
    rng = np.random.default_rng(2026)
    time_s = np.arange(n_frames) / rate_hz
    truth = np.tile(robot.home_pose, (n_frames, 1))
    truth[:, 0] += 20.0 * np.sin(2 * np.pi * 0.1 * time_s)
    truth[:, 1] += 20.0 * np.cos(2 * np.pi * 0.1 * time_s)
    truth[:, 5] += 2.0 * np.sin(2 * np.pi * 0.05 * time_s)
    base_k, platform_k = robot.target_frames()
    base2cam = matrices_from_poses([150.0, -2400.0, 900.0, -70.0, 5.0, 10.0])[0]
    platform2cam = base2cam @ np.linalg.inv(base_k) @ matrices_from_poses(truth) @ platform_k
    base = layout.base_positions_mm @ base2cam[:3, :3].T + base2cam[:3, 3]
    platform = (np.einsum("fij,nj->fni", platform2cam[:, :3, :3], layout.platform_positions_mm)
                + platform2cam[:, None, :3, 3])
    xyz = np.concatenate([np.broadcast_to(base, (n_frames, *base.shape)), platform], axis=1)
    xyz = xyz + rng.normal(size=xyz.shape) * 0.02
    ids = list(layout.target_ids)
    n_ids = len(ids)
    table = pd.DataFrame({
        "Frame": np.repeat(np.arange(n_frames), n_ids),
        "Time [s]": np.repeat(time_s, n_ids),
        "Point ID": np.tile(np.asarray(ids, dtype=object), n_frames),
        "X [mm]": xyz[..., 0].ravel(), "Y [mm]": xyz[..., 1].ravel(), "Z [mm]": xyz[..., 2].ravel(),
        "SX [mm]": 0.02, "SY [mm]": 0.02, "SZ [mm]": 0.02,
    })
    table.to_csv(path, index=False, float_format="%.4f")
    return len(table)


def _bare_parse(path: Path):
    import pandas as pd

    return pd.read_csv(path)


def _metro(path: Path, campaign: Path, compression: str = "auto"):
    """ingest_run + pose_run into a new campaign (the caller removes an old one, untimed)."""
    from metro import workflows

    workflows.ingest_run(campaign, [path], "bench", files=workflows.RunFiles(layout=LAYOUT, robot=ROBOT),
                         compression=compression)
    return workflows.pose_run(campaign, "bench", uncertainty="linear", compression=compression)


def _metro_one_step(path: Path, campaign: Path, compression: str = "auto"):
    """ingest_run with the poses derived in the same write (``metro ingest --pose``)."""
    from metro import metrology, workflows

    files = workflows.RunFiles(layout=LAYOUT, robot=ROBOT)
    return workflows.ingest_run(campaign, [path], "bench", files=files, compression=compression,
                                pose=metrology.PoseOptions(uncertainty="linear"))


def _derive(table):
    from metro import metrology
    from metro.kinematics import StewartPlatform, TargetLayout

    layout = TargetLayout.from_toml(LAYOUT)
    return metrology.derive_poses(table, layout.base_ids, layout.platform_ids,
                                  robot=StewartPlatform.from_toml(ROBOT), uncertainty="linear")


#: the console script's entry, run with this interpreter (and the metro this process imports)
_ENTRY = "import sys; sys.argv[0] = 'metro'; from metro.cli.main import main; sys.exit(main())"


def _fresh_env() -> dict[str, str]:
    """Environment of the fresh processes: byte-compiled modules, as an installed metro has them.

    PYTHONDONTWRITEBYTECODE (set on the development machine) would make every fresh
    ``metro`` compile its ~200 modules from source, a cost no installed copy pays and
    the bare ``pandas`` baseline (installed, compiled) does not pay either; the first
    (warm-up) run writes the ``.pyc`` files, as benchmarks/bench_cold_start.py does.
    """
    import metro

    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPATH=str(Path(metro.__file__).resolve().parents[1]), MPLBACKEND="Agg")
    return env


def _fresh_processes(csv: Path, campaign: Path, against: str | None = None) -> tuple[float, ...]:
    """Wall seconds of ``metro ingest`` + ``metro pose`` as new processes, of one
    ``metro ingest --pose``, and of a new process doing only the bare parse (interpreter
    and pandas import included in all); with ``against``, then that tree's ``metro ingest --pose``."""
    env = _fresh_env()
    metro = [sys.executable, "-c", _ENTRY]
    ingest = [*metro, "ingest", str(csv), "-o", str(campaign), "--run", "bench", "--layout", str(LAYOUT),
              "--robot", str(ROBOT)]
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", f"import pandas; pandas.read_csv({str(csv)!r})"], check=True,
                   env=env)
    bare = time.perf_counter() - start
    _remove_campaign(campaign)
    start = time.perf_counter()
    subprocess.run(ingest, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    subprocess.run([*metro, "pose", str(campaign), "--run", "bench", "--uncertainty", "linear"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    two = time.perf_counter() - start
    _remove_campaign(campaign)
    start = time.perf_counter()
    subprocess.run([*ingest, "--pose", "--uncertainty", "linear"], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env=env)
    one = time.perf_counter() - start
    if against is None:
        return two, one, bare
    _remove_campaign(campaign)
    start = time.perf_counter()
    subprocess.run([*ingest, "--pose", "--uncertainty", "linear"], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env={**env, "PYTHONPATH": _metro_folder(against)})
    return two, one, bare, time.perf_counter() - start


def _metro_folder(tree: str) -> str:
    """The folder to put on PYTHONPATH for ``tree``'s metro (its ``src`` when it has one)."""
    return str(Path(tree) / "src") if (Path(tree) / "src" / "metro").is_dir() else tree


def _print_fresh(csv: Path, campaign: Path, label: str, key: str | None = None) -> None:
    """Fresh-process wall times (best of 3, after a warm-up) beside a fresh process running the bare parse.

    With ``--against=PATH``, that tree's ``metro ingest --pose`` runs in the same rounds, interleaved.
    ``key``: record the ``metro ingest --pose`` goal under that name (:func:`_goals.goal`).
    """
    against = _against().against_tree()
    _fresh_processes(csv, campaign, against)  # warm-up: writes the .pyc files, the page cache holds the file
    fresh = [_fresh_processes(csv, campaign, against) for _ in range(3)]
    best = [min(f[k] for f in fresh) for k in range(len(fresh[0]))]
    metro_s, one_s, bare_fresh_s = best[:3]
    print(f"{label}: fresh processes, interpreter and imports included (best of 3); load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'  python -c pandas.read_csv (baseline)':<44}wall {bare_fresh_s:7.2f} ( 1.00x)")
    print(f"{'  metro ingest + metro pose':<44}wall {metro_s:7.2f} ({metro_s / bare_fresh_s:5.2f}x)")
    print(f"{'  metro ingest --pose':<44}wall {one_s:7.2f} ({one_s / bare_fresh_s:5.2f}x; goal <= 2x: "
          f"{'met' if one_s <= 2 * bare_fresh_s else 'MISSED'})")
    beside = ""
    if against is not None:
        other = best[3]
        print(f"{'  metro ingest --pose, --against tree':<44}wall {other:7.2f} ({other / bare_fresh_s:5.2f}x;"
              f" this tree / that one {one_s / other:.2f})")
        beside = f"; the `--against` tree in the same rounds {other:.2f} s (×{other / bare_fresh_s:.2f})"
    if key is not None:
        met = one_s <= 2 * bare_fresh_s
        what = (f"fresh `metro ingest --pose`, {label} (`bench_ingest_pose`, fresh processes, interpreter "
                "and imports included, best of 3)")
        bare = (f"fresh `python -c \"import pandas; pandas.read_csv(path)\"` of the same file: "
                f"{bare_fresh_s:.2f} s")
        reason = ("the critical path is the imports, the parse, `derive_poses` on one thread and the poses' "
                  "write (docs/performance.md, \"Ingest + pose\")")
        measured = f"{one_s:.2f} s = **×{one_s / bare_fresh_s:.2f}**{beside}"
        goal(key, what, measured, bare, "≤ 2× the bare parse", met, "" if met else reason)


def _previous_derive(tree: str, csv: Path) -> tuple[float, float]:
    """Best wall and CPU seconds of 3 ``derive_poses`` of ``csv`` with ``tree``'s code (a fresh process)."""
    code = (f"import importlib.util, time\n"
            f"spec = importlib.util.spec_from_file_location('bench', {str(Path(__file__).resolve())!r})\n"
            f"bench = importlib.util.module_from_spec(spec); spec.loader.exec_module(bench)\n"
            f"from metro import metrology\n"
            f"table = metrology.read_targets({str(csv)!r})\n"
            f"best = [min(v) for v in zip(*(bench._timed(bench._derive, table)[0] for _ in range(3)))]\n"
            f"print(*best)\n")
    wall, cpu = (float(v) for v in _against().run_in_tree(tree, code)[-2:])
    return wall, cpu


def _in_memory(path: Path):
    from metro import metrology

    return _derive(metrology.read_targets(path))


def _timed(fn, *args):
    """Wall and CPU (process) seconds of one call, and its value."""
    gc.collect()
    start, cpu_start = time.perf_counter(), time.process_time()
    value = fn(*args)
    return (time.perf_counter() - start, time.process_time() - cpu_start), value


def _peak(fn, *args) -> int:
    gc.collect()
    tracemalloc.start()
    try:
        fn(*args)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def main(quick: bool = False) -> None:
    from metro import metrology

    n_frames = 36_000 if quick else 360_000
    with tempfile.TemporaryDirectory() as folder:
        csv = Path(folder) / "targets_points.csv"
        campaign = Path(folder) / "campaign.h5"
        rows = _write_campaign_file(csv, n_frames)
        print(f"{n_frames} frames x 8 targets = {rows} rows, points CSV {csv.stat().st_size / 1e6:.0f} MB; "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")

        table = metrology.read_targets(csv)
        table_bytes = int(table.data.memory_usage(deep=True).sum())
        series = _derive(table)
        print(f"poses: {int(series.valid.sum())} of {len(series)} valid, median U (k=2) "
              f"x {np.nanmedian(series.expanded_uncertainty[:, 0]) * 1000:.1f} um, "
              f"gamma {np.nanmedian(series.expanded_uncertainty[:, 5]):.2e} deg")
        del series
        compressions = ("gzip", "none", "auto")
        cases = {"bare": (_bare_parse, csv), "read": (metrology.read_targets, csv),
                 "derive": (_derive, table),
                 "memory": (_in_memory, csv)}
        cases.update({name: (_metro, csv, campaign, name) for name in compressions})
        one_step = {f"one step {name}": (_metro_one_step, csv, campaign, name) for name in ("auto", "none")}
        cases.update(one_step)
        writes = (*compressions, *one_step)
        best: dict[str, tuple[float, float]] = {}
        size_mb = {}
        rounds = 3  # the machine is shared and first-touch memory erratic: the best of three
        for _ in range(rounds):  # interleaved rounds, best wall and best CPU of each (shared machine)
            for name, (fn, *args) in cases.items():
                if name in writes:
                    _remove_campaign(campaign)  # the previous round's: freeing 200-340 MB is not ingest work
                seconds, value = _timed(fn, *args)
                del value
                old = best.get(name, (np.inf, np.inf))
                best[name] = (min(old[0], seconds[0]), min(old[1], seconds[1]))
                if name in writes:
                    size_mb[name] = _campaign_bytes(campaign) / 1e6
        del table, cases
        bare_s, read_s, derive_s, memory_s = best["bare"], best["read"], best["derive"], best["memory"]
        results = {name: best[name] for name in compressions}
        print(f"best of {rounds} interleaved rounds; load average now {os.getloadavg()[0]:.1f}")
        print("wall time (s) and CPU time of this process (s; robust to other load on a shared machine)")

        def line(label: str, seconds: tuple[float, float], goal: bool = False) -> None:
            wall, cpu = seconds
            verdict = (f"; goal <= 2x: wall {'met' if wall <= 2 * bare_s[0] else 'MISSED'}, "
                       f"cpu {'met' if cpu <= 2 * bare_s[1] else 'MISSED'}") if goal else ""
            print(f"{label:<44}wall {wall:7.2f} ({wall / bare_s[0]:5.2f}x)  cpu {cpu:7.2f} "
                  f"({cpu / bare_s[1]:5.2f}x bare{verdict})")

        line("bare pandas.read_csv (baseline)", bare_s)
        line("read_targets (sniff, parse, validate)", read_s)
        line("derive_poses (first-order U)", derive_s)
        line("read_targets + derive_poses (in memory)", memory_s, goal=True)
        against = _against().against_tree()
        if against:
            old = [_previous_derive(against, csv) for _ in range(2)]
            old_s = (min(o[0] for o in old), min(o[1] for o in old))
            line("derive_poses, previous release (same run)", old_s)
            print(f"{'  previous / this':<44}wall {old_s[0] / derive_s[0]:6.2f}x        cpu "
                  f"{old_s[1] / derive_s[1]:6.2f}x")
        if not quick:
            print(f"{'  goal: derive_poses 1 h <= 1.5 s':<44}wall {derive_s[0]:.2f} s, "
                  f"cpu {derive_s[1]:.2f} s: {'met' if derive_s[0] <= 1.5 else 'MISSED'} (wall; previous "
                  f"release {PREVIOUS_RELEASE_DERIVE_1H_S} s, docs/performance.md)")
            tree = f"; the `--against` tree in this run {old_s[0]:.2f} s" if against else ""
            goal("pose.derive_1h", "`derive_poses`, 1 h at 100 Hz (360,000 frames × 8 targets), first-order "
                 "U (`bench_ingest_pose`, in process, best of 3 interleaved rounds)",
                 f"**{derive_s[0]:.2f} s** wall, {derive_s[1]:.2f} s CPU{tree}",
                 f"bare `pandas.read_csv` of the points CSV: {bare_s[0]:.2f} s wall, {bare_s[1]:.2f} s CPU "
                 f"(previous release, an earlier run: {PREVIOUS_RELEASE_DERIVE_1H_S} s)", "≤ 1.5 s",
                 derive_s[0] <= 1.5)
        for name, seconds in results.items():
            line(f"ingest_run + pose_run, HDF5 {name}", seconds, goal=True)
        for name in one_step:
            line(f"ingest_run(pose=...), {name.removeprefix('one step ')} (one write)", best[name], goal=True)
        for name, seconds in results.items():
            line(f"  HDF5 {name}: total - (read + derive)",
                 (seconds[0] - memory_s[0], seconds[1] - memory_s[1]))
        print("campaign file: " + ", ".join(f"{name} {mb:.1f} MB" for name, mb in size_mb.items()))
        _print_fresh(csv, campaign, f"{n_frames} frames", key=None if quick else "ingest.fresh_pose_1h")
        if not quick:  # the typical run: 5 minutes at 100 Hz
            short = Path(folder) / "five_minutes.csv"
            _write_campaign_file(short, 30_000)
            _print_fresh(short, campaign, "30000 frames (5 min)", key="ingest.fresh_pose_5min")
            short.unlink()

        bare_peak = _peak(_bare_parse, csv)
        campaign.unlink()
        metro_peak = _peak(_metro, csv, campaign, "auto")
        campaign.unlink()
        one_peak = _peak(_metro_one_step, csv, campaign, "auto")
        print(f"{'table in memory':<44}{table_bytes / 1e6:8.1f} MB")
        print(f"{'peak traced, bare read_csv':<44}{bare_peak / 1e6:8.1f} MB  "
              f"({bare_peak / table_bytes:.2f}x table)")
        print(f"{'peak traced, ingest_run + pose_run (auto)':<44}{metro_peak / 1e6:8.1f} MB  "
              f"({metro_peak / table_bytes:.2f}x table; goal <= 3x: "
              f"{'met' if metro_peak <= 3 * table_bytes else 'MISSED'})")
        print(f"{'peak traced, ingest_run(pose=...) (auto)':<44}{one_peak / 1e6:8.1f} MB  "
              f"({one_peak / table_bytes:.2f}x table; goal <= 3x: "
              f"{'met' if one_peak <= 3 * table_bytes else 'MISSED'})")


def _against():
    """benchmarks/_against.py (the benchmarks are loaded as files, so their folder is put on the path)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _against

    return _against


if __name__ == "__main__":
    import sys

    main(quick="--quick" in sys.argv)

