"""What one write costs as a campaign grows: annotate, ingest of one more run, pose of one run
on campaigns of 0.05, 0.5 and 5 GB (issue #22: each ratio 5 GB / 0.05 GB <= 1.5, peak extra
disk of each write <= its own output + 1 MB).

The campaigns are generated here through the public API (``metrology.Campaign.create`` with
synthetic runs of 100 MB, or fewer rows for the smaller ones: 8 targets per frame with
coordinates and sigmas, stored without compression so the size on disk is what is asked for).
Then, on each, as the technician types them (a fresh ``metro`` process each, best of 3):

- ``metro annotate CAMPAIGN --operator ... --temperature-c ...`` (metadata only);
- ``metro ingest`` of one more run (the sample campaign's ``circle_xy_10`` Qualisys TSV,
  160 frames, with its commands, layout and robot), under a new name each repetition;
- ``metro pose CAMPAIGN --run`` that new run.

Disk: a thread samples, every 2 ms while the command runs, the space allocated to the
campaign's folder (``st_blocks`` of every file in it, so other processes on the machine do
not count) and the file system's free space (``statvfs``: it also sees blocks held by a file
deleted while still open, but every other writer on the machine moves it too). The peak extra
disk is the highest sample minus the one before the command; the command's own output is the
folder's allocation after minus before; the goal is peak - output <= 1 MB. A write that lasts
less than a sampling interval can hide its peak from the sampler; the copies of today's
single-file store last seconds.

``--quick``: campaigns of 0.01 and 0.1 GB, one repetition. The largest campaign needs about
twice its size free (today's store copies it on every write); a size that does not fit is
skipped with a line saying so.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data"
RUN = SAMPLE / "campaign" / "runs" / "circle_xy_10"
METRO = [sys.executable, "-c", "import sys; sys.argv[0] = 'metro'; from metro.cli.main import main; main()"]
GB = 1e9
MB = 1e6
BULK_RUN_BYTES = 100 * MB
TARGETS = 8


def _allocated(folder: Path) -> int:
    """Bytes allocated to every file under ``folder`` (st_blocks), links not followed."""
    total = 0
    stack = [folder]
    while stack:
        try:
            entries = list(os.scandir(stack.pop()))
        except OSError:
            continue
        for entry in entries:
            try:
                if entry.is_dir(follow_symlinks=False):
                    stack.append(Path(entry.path))
                else:
                    total += entry.stat(follow_symlinks=False).st_blocks * 512
            except OSError:  # a temporary renamed or removed between listing and stat
                continue
    return total


def _used(folder: Path) -> int:
    stats = os.statvfs(folder)
    return (stats.f_blocks - stats.f_bfree) * stats.f_frsize


class DiskSampler:
    """Sample the folder's allocation and the file system's used space from a thread."""

    def __init__(self, folder: Path, interval_s: float = 0.002) -> None:
        self.folder, self.interval_s = folder, interval_s
        self.before = (_allocated(folder), _used(folder))
        self.peak = self.before
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self) -> None:
        while not self._stop.is_set():
            now = (_allocated(self.folder), _used(self.folder))
            self.peak = (max(self.peak[0], now[0]), max(self.peak[1], now[1]))
            self._stop.wait(self.interval_s)

    def __enter__(self) -> DiskSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.after = (_allocated(self.folder), _used(self.folder))
        self.peak = (max(self.peak[0], self.after[0]), max(self.peak[1], self.after[1]))

    @property
    def output(self) -> int:
        """What the command left in the folder (bytes; negative when it shrank)."""
        return self.after[0] - self.before[0]

    @property
    def peak_extra(self) -> int:
        """The folder's highest allocation during the command minus before."""
        return self.peak[0] - self.before[0]

    @property
    def peak_extra_fs(self) -> int:
        """The file system's highest used space during the command minus before (noisy)."""
        return self.peak[1] - self.before[1]


def _bulk_table(rows_per_run: int):
    """One synthetic run's targets: ``rows_per_run`` rows, 8 targets per frame at 100 Hz."""
    from metro.metrology import TargetTable

    frames = max(1, rows_per_run // TARGETS)
    rng = np.random.default_rng(22)
    xyz = rng.normal(0.0, 300.0, size=(frames, TARGETS, 3))
    sigma = rng.uniform(0.004, 0.02, size=(frames, TARGETS, 3))
    ids = [f"B{i}" for i in range(1, 5)] + [f"P{i}" for i in range(1, 5)]
    return TargetTable.from_arrays(np.arange(frames), np.arange(frames) / 100.0, ids, xyz, sigma,
                                   format="synthetic")


def make_campaign(path: Path, size_bytes: float) -> int:
    """Create a campaign of about ``size_bytes`` (synthetic runs of <= 100 MB); return its size."""
    from metro.metrology import Campaign

    per_row = 8 + 8 + 2 + 24 + 24  # frame, time, id, xyz, sigma (uncompressed)
    n_runs = max(1, int(np.ceil(size_bytes / BULK_RUN_BYTES)))
    table = _bulk_table(int(size_bytes / n_runs / per_row))
    layout = (SAMPLE / "layouts" / "default.toml").read_text(encoding="utf-8")
    runs = [{"name": f"bulk_{i:03d}", "targets": table, "attrs": {"trajectory_kind": "synthetic"}}
            for i in range(n_runs)]
    Campaign.create(path, {"campaign": f"scale {size_bytes / GB:g} GB", "operator": "benchmark",
                           "layout_toml": layout}, runs=runs, compression="none")
    return _allocated(path.parent)


def _metro(argv: list[str], folder: Path) -> tuple[float, DiskSampler]:
    env = dict(os.environ, MPLBACKEND="Agg")
    with DiskSampler(folder) as disk:
        start = time.perf_counter()
        done = subprocess.run([*METRO, *argv], capture_output=True, text=True, env=env, check=False)
        wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"metro {argv[0]} failed: {done.stderr.strip()}")
    return wall, disk


def _commands(campaign: Path, i: int) -> dict[str, list[str]]:
    run = f"extra_{i}"
    return {
        "annotate": ["annotate", str(campaign), "--operator", f"Tester {i}",
                     "--temperature-c", f"{20 + i / 10:g}"],
        "ingest": ["ingest", str(RUN / "targets_qualisys.tsv"), "-o", str(campaign), "--run", run,
                   "--commands", str(RUN / "commands.csv"),
                   "--layout", str(SAMPLE / "layouts" / "default.toml"),
                   "--robot", str(SAMPLE / "robots" / "lab_hexapod.toml")],
        "pose": ["pose", str(campaign), "--run", run],
    }


def measure(campaign: Path, repeats: int) -> dict[str, dict[str, float]]:
    """Best wall time (s) of each command and its worst disk figures (bytes) over ``repeats``."""
    out: dict[str, dict[str, float]] = {}
    for i in range(repeats):
        for name, argv in _commands(campaign, i).items():
            wall, disk = _metro(argv, campaign.parent)
            row = out.setdefault(name, {"wall_s": np.inf, "output": 0, "peak_extra": 0, "peak_extra_fs": 0,
                                        "over": -np.inf})
            row["wall_s"] = min(row["wall_s"], wall)
            row["output"] = max(row["output"], disk.output)
            row["peak_extra"] = max(row["peak_extra"], disk.peak_extra)
            row["peak_extra_fs"] = max(row["peak_extra_fs"], disk.peak_extra_fs)
            row["over"] = max(row["over"], disk.peak_extra - max(disk.output, 0))
    return out


def _mb(value: float) -> str:
    return f"{value / MB:,.1f}"


def main(quick: bool = False) -> None:
    from metro.metrology import Campaign

    sizes = (0.01 * GB, 0.1 * GB) if quick else (0.05 * GB, 0.5 * GB, 5 * GB)
    repeats = 1 if quick else 3
    results: dict[float, tuple[int, dict[str, dict[str, float]]]] = {}
    with tempfile.TemporaryDirectory(prefix="metro-bench-scale-") as tmp:
        for size in sizes:
            folder = Path(tmp) / f"c{size / GB:g}"
            folder.mkdir()
            free = shutil.disk_usage(tmp).free
            if free < 2.2 * size + 1 * GB:
                print(f"{size / GB:g} GB: skipped, {free / GB:.1f} GB free in {tmp} "
                      f"(needs {2.2 * size / GB:.1f} GB)")
                continue
            start = time.perf_counter()
            actual = make_campaign(folder / "campaign.h5", size)
            made = time.perf_counter() - start
            layout = Campaign(folder / "campaign.h5").root_attrs().get("schema_version")
            print(f"{size / GB:g} GB campaign: {actual / GB:.3f} GB on disk, generated in {made:.1f} s "
                  f"(schema_version {layout})", flush=True)
            results[size] = (actual, measure(folder / "campaign.h5", repeats))
            shutil.rmtree(folder)
    if not results:
        return
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"\nbest of {repeats}, a fresh `metro` process per command ({os.cpu_count()} cores, load {load}); "
          "disk in MB: output = the folder's growth, peak = its highest allocation during the command "
          "minus before, fs = the same from statvfs (other writers on the machine count too)")
    print(f"  {'command':<9}{'campaign GB':>12}{'wall s':>9}{'output':>9}{'peak':>10}{'peak-output':>12}"
          f"{'fs peak':>10}")
    for name in ("annotate", "ingest", "pose"):
        for actual, rows in results.values():
            row = rows[name]
            print(f"  {name:<9}{actual / GB:>12.3f}{row['wall_s']:>9.2f}{_mb(row['output']):>9}"
                  f"{_mb(row['peak_extra']):>10}{_mb(row['over']):>12}{_mb(row['peak_extra_fs']):>10}")
    small, large = min(results), max(results)
    print(f"  ratio {results[large][0] / GB:.2f} GB / {results[small][0] / GB:.2f} GB (goal <= 1.5; "
          "peak-output goal <= 1 MB):")
    for name in ("annotate", "ingest", "pose"):
        ratio = results[large][1][name]["wall_s"] / results[small][1][name]["wall_s"]
        over = max(rows[name]["over"] for _, rows in results.values())
        print(f"    {name:<9}{ratio:>6.2f}x  {'meets' if ratio <= 1.5 else 'misses'} the time goal; "
              f"worst peak - output {_mb(over)} MB: {'meets' if over <= 1 * MB else 'misses'} the disk goal")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
