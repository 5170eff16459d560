"""Uncoded-target identification (``metrology.assign_target_ids``) against reading the coded file.

A 100 Hz export of uncoded targets (8 anonymous points per epoch, shuffled and renumbered
every epoch; platform on a sine/cosine with a slow rotation, 10 um camera noise) is
identified against the nominal layout (blocks of epochs tracked in bulk: constant-velocity
priors, every predicted target against the points of its epoch in one distance array per pass,
batched Kabsch, each recomputed only where its inputs changed; the epoch step with ICP only
where the bulk rule cannot settle an epoch). Baselines: reading the same epochs as a coded points CSV
(``metrology.read_targets``: the ingest without any identification), the previous release's
figure from docs/performance.md, and with ``--against=PATH`` (a checkout of the previous
release, e.g. ``git worktree add --detach /tmp/prev ef1b5b3``) the same exports identified by
that tree in a fresh process of this run, interleaved: the goal is >= 10x its epochs/s at
100, 99 and 95 % visibility (CPU time of the identification; wall time on a shared machine
measures the other jobs). ``--quick``: 6,000 epochs.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))   # benchmarks are loaded as files
from _goals import goal  # noqa: E402

# issue #25: "uncoded-target tracking: 634 epochs/s (Python loop)" (the release before this work)
PREVIOUS_RELEASE_EPOCHS_PER_S = 634


def _export(n_epochs: int, visible_fraction: float, seed: int = 2026):
    from scipy.spatial.transform import Rotation

    from metro.kinematics import TargetLayout
    from metro.metrology import TargetTable

    rng = np.random.default_rng(seed)
    layout = TargetLayout.circle()
    base2cam = Rotation.from_euler("xyz", [10, 5, 30], degrees=True).as_matrix()
    time_s = np.arange(n_epochs) * 0.01
    turn = Rotation.from_euler("xyz", np.column_stack([2 * np.sin(time_s), np.ones(n_epochs),
                                                       5 * np.sin(0.6 * time_s)]), degrees=True).as_matrix()
    shift = np.column_stack([60 * np.sin(2 * np.pi * 0.1 * time_s), 20 * np.cos(2 * np.pi * 0.1 * time_s),
                             np.full(n_epochs, 400.0)])
    platform = np.einsum("fij,nj->fni", turn, layout.platform_positions_mm) + shift[:, None]
    base = np.broadcast_to(layout.base_positions_mm, (n_epochs, 4, 3))
    xyz = np.concatenate([base, platform], axis=1) @ base2cam.T + [100.0, 200.0, 2000.0]
    xyz = xyz + rng.normal(size=xyz.shape) * 0.01
    visible = rng.random(xyz.shape[:2]) < visible_fraction
    visible[0] = True
    order = np.argsort(rng.random(xyz.shape[:2]), axis=1)  # every epoch numbered anew
    shuffled = np.take_along_axis(xyz, order[:, :, None], axis=1)
    table = TargetTable.from_arrays(np.arange(n_epochs), time_s, [str(k + 1) for k in range(8)], shuffled,
                                    None, np.take_along_axis(visible, order, axis=1))
    return table, layout


def main(quick: bool = False) -> None:
    import tempfile

    from metro.metrology import assign_target_ids, read_targets, write_points_csv

    n_epochs = 6_000 if quick else 30_000
    against = _against().against_tree()
    print(f"{n_epochs} epochs at 100 Hz, 8 uncoded targets (best of 3; CPU s of this process); load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; previous release (docs/performance.md, issue "
          f"#25): {PREVIOUS_RELEASE_EPOCHS_PER_S} epochs/s")
    rates = []
    for visible_fraction in (1.0, 0.99, 0.95):
        table, layout = _export(n_epochs, visible_fraction)
        with tempfile.TemporaryDirectory() as folder:
            csv = write_points_csv(table, Path(folder) / "coded.csv")
            read_s = min(_seconds(read_targets, csv) for _ in range(3))
        track_s, old_s = np.inf, np.inf
        for _ in range(3):  # interleaved with the previous release's tree when given
            track_s = min(track_s, _seconds(assign_target_ids, table, layout))
            if against:
                old_s = min(old_s, _previous(against, n_epochs, visible_fraction))
        line = (f"targets visible {visible_fraction:4.0%}: identification {n_epochs / track_s:9,.0f} "
                f"epochs/s ({track_s:.2f} s); baseline read_targets of the coded CSV {read_s:.2f} s: "
                f"{track_s / read_s:.1f}x the read")
        if against:
            ratio = old_s / track_s
            line += (f"; previous release (same run) {n_epochs / old_s:,.0f} epochs/s: {ratio:.1f}x "
                     f"(goal >= 10x: {'met' if ratio >= 10 else 'MISSED'})")
        print(line, flush=True)
        rates.append((visible_fraction, n_epochs / track_s, n_epochs / old_s if against else None))
    if against and not quick:
        ratios = [new / old for _, new, old in rates]
        goal("uncoded.tracking",
             f"uncoded-target identification, {n_epochs:,} epochs at 100 / 99 / 95 % visible (`bench_uncoded "
             "--against`, CPU time, best of 3 interleaved with the previous release in fresh processes)",
             " / ".join(f"{new:,.0f}" for _, new, _ in rates) + " epochs/s (**×"
             + " / ×".join(f"{r:.1f}" for r in ratios) + "**)",
             "the previous release's per-epoch loop: " + " / ".join(f"{old:,.0f}" for _, _, old in rates)
             + " epochs/s", "≥ 10× the previous release", min(ratios) >= 10)


def _previous(tree: str, n_epochs: int, visible_fraction: float) -> float:
    """CPU seconds of ``assign_target_ids`` on the same export in a fresh process of ``tree``'s code.

    open3d is imported before the clock starts in both trees (this one imports it only for ICP).
    """
    code = (f"import importlib.util, time\n"
            f"spec = importlib.util.spec_from_file_location('bench', {str(Path(__file__).resolve())!r})\n"
            f"bench = importlib.util.module_from_spec(spec); spec.loader.exec_module(bench)\n"
            f"import open3d  # imported before the clock starts (the old loop imports it in the call)\n"
            f"from metro.metrology import assign_target_ids\n"
            f"table, layout = bench._export({n_epochs}, {visible_fraction})\n"
            f"print(bench._seconds(assign_target_ids, table, layout))\n")
    return float(_against().run_in_tree(tree, code)[-1])


def _seconds(fn, *args) -> float:
    """CPU seconds of one call (the process's own time: robust to other load on a shared machine)."""
    begin = time.process_time()
    fn(*args)
    return time.process_time() - begin


def _against():
    """benchmarks/_against.py (the benchmarks are loaded as files, so their folder is put on the path)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _against

    return _against


if __name__ == "__main__":
    import sys

    main(quick="--quick" in sys.argv)

