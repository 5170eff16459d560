"""Long runs simulate in linear time (issue #20 point 7): a file written into a staging folder
lists no folder and flushes nothing of its own, so N per-epoch files cost N renames.

The speed itself is a benchmark (benchmarks/bench_simulate.py, two durations); here the
structure that makes it linear is checked, and that the output is unchanged."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from metro import core, metrology
from metro.core import _atomic


def _table(frames: int) -> metrology.TargetTable:
    rng = np.random.default_rng(3)
    xyz = rng.normal(0.0, 100.0, (frames, 3, 3))
    return metrology.TargetTable.from_arrays(np.arange(frames), np.arange(frames) * 0.01, ["P1", "P2", "P3"],
                                             xyz, sigma_mm=np.full((frames, 3, 3), 0.005))


def _expected(table: metrology.TargetTable, frame: int) -> str:
    """An independent writing of one epoch file (the layout docs/formats.md gives)."""
    rows = table.data[table.data["frame"] == frame]
    lines = ["# metro points-per-epoch export", f"# Epoch: {frame}", f"# Time [s]: {frame * 0.01:.10f}",
             "# Units: mm", "Name X Y Z SX SY SZ"]
    for row in rows.itertuples():
        values = (row.x_mm, row.y_mm, row.z_mm, row.sigma_x_mm, row.sigma_y_mm, row.sigma_z_mm)
        lines.append(" ".join([row.target_id, *(f"{v:.10f}" for v in values)]))
    return "\n".join(lines) + "\n"


def test_per_epoch_files_in_a_staging_folder_list_no_folder_and_flush_once(tmp_path, monkeypatch):
    listings: list[str] = []
    fsyncs: list[int] = []
    remove, fsync = _atomic.remove_stale_temporaries, os.fsync
    monkeypatch.setattr(_atomic, "remove_stale_temporaries",
                        lambda path, **kw: listings.append(str(path)) or remove(path, **kw))
    monkeypatch.setattr(os, "fsync", lambda fd: fsyncs.append(fd) or fsync(fd))
    table = _table(300)
    with core.atomic_directory(tmp_path / "run") as staging:
        written = metrology.write_points_per_epoch(table, staging / "targets_epochs")
    assert len(written) == 300
    assert listings == [str(tmp_path / "run")]  # the destination's clean-up, once; none per file
    # flushes: the folders after the renames (and each file only where there is no syncfs)
    assert len(fsyncs) == (3 if _atomic._SYNCFS is not None else 303)
    files = sorted((tmp_path / "run" / "targets_epochs").iterdir())
    assert [f.name for f in files[:2]] == ["epoch_000000.txt", "epoch_000001.txt"]
    for frame in (0, 17, 299):
        assert (files[frame]).read_text(encoding="utf-8") == _expected(table, frame)
    assert core.committed_outputs()[-1] == core.output_path(tmp_path / "run")
    inside = str(tmp_path / "run" / "targets_epochs")
    assert not any(str(p).startswith(inside) for p in core.committed_outputs())  # staged files: not outputs


def test_outside_a_staging_folder_each_file_still_cleans_its_stale_temporaries(tmp_path):
    dead = 2 ** 22 + 12345  # above the default pid_max: no such process
    stale = tmp_path / f".epoch_000000.txt.{dead}.0a1b2c3d.tmp"
    stale.write_text("left by a killed writer", encoding="utf-8")
    metrology.write_points_per_epoch(_table(2), tmp_path)
    assert not stale.exists()
    assert Path(tmp_path / "epoch_000001.txt").is_file()
