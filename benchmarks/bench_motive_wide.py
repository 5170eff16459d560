"""Ingest of a Motive CSV take with and without 3,000 unlabelled markers: time and peak memory.

A long Motive take gives every short-lived unlabelled marker its own three columns, so
a take of 1 rigid body (4 markers) and 16 labelled markers grows from 69 to 9,069
columns, nearly all of them empty cells. The reader selects the columns of the
labelled markers before parsing (the unlabelled ones are never converted or stored),
so the wide take should ingest in about the time of the narrow one (issue #26: <= 2x)
and in memory that follows the columns kept.

Both takes hold the same frames and the same labelled markers (the same values); each
ingest (``metrology.read_targets`` and ``read_instrument_poses`` of the rigid body) runs
in a fresh process, which reports its wall time (as ``metro ingest`` pays it: the first
read also loads the modules it uses), the time of the same two reads again in that
process (the parse alone), and the growth of its peak resident memory over the imports.
``--quick``: 3,000 frames (else 10,000).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

N_LABELLED, N_UNLABELLED, LIFETIME = 16, 3000, 120


def _write_take(path: Path, n_frames: int, unlabelled: int, seed: int = 26) -> None:
    """Write a Motive 1.21 CSV take: 1 rigid body (4 markers), 16 labelled and `unlabelled` more markers."""
    rng = np.random.default_rng(seed)
    time_s = np.arange(n_frames) / 120.0
    names, types, cats, axes = ["", ""], ["", ""], ["", ""], ["Frame", "Time (Seconds)"]
    types += ["Rigid Body"] * 8
    names += ["Platform"] * 8
    cats += ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]
    axes += ["X", "Y", "Z", "W", "X", "Y", "Z", ""]
    labelled = [f"Platform_{k + 1}" for k in range(4)] + [f"Marker{k + 1}" for k in range(N_LABELLED)]
    for k, name in enumerate(labelled):
        types += ["Rigid Body Marker" if k < 4 else "Marker"] * 3
        names += [name] * 3
        cats += ["Position"] * 3
        axes += ["X", "Y", "Z"]
    for k in range(unlabelled):
        types += ["Marker"] * 3
        names += [f"Unlabeled:{1000 + k}"] * 3
        cats += ["Position"] * 3
        axes += ["X", "Y", "Z"]
    settings = ["Format Version", "1.21", "Take Name", "bench", "Capture Frame Rate", "120.000000",
                "Export Frame Rate", "120.000000", "Total Frames in Take", str(n_frames),
                "Total Exported Frames", str(n_frames), "Rotation Type", "Quaternion", "Length Units",
                "Meters", "Coordinate Space", "Global"]
    quat = np.column_stack([np.zeros((n_frames, 3)), np.ones(n_frames)])
    body = np.column_stack([quat, 0.1 * np.sin(time_s)[:, None] + [0.0, 1.0, 0.5], np.full(n_frames, 0.0002)])
    markers = rng.normal(size=(n_frames, 3 * len(labelled))) * 0.3  # -> (F, 60) m
    lead = np.column_stack([time_s, body, markers])
    start = rng.integers(0, n_frames, size=unlabelled)  # each unlabelled marker lives LIFETIME frames
    with open(path, "w", encoding="utf-8", newline="\n") as handle:
        handle.write(",".join(settings) + "\n\n")
        for row in (types, names, ["", ""] + ["ID"] * (len(axes) - 2), cats, axes):
            handle.write(",".join(row) + "\n")
        for f in range(n_frames):
            cells = [str(f)] + [f"{v:.6f}" for v in lead[f]]
            line = ",".join(cells)
            if unlabelled:
                alive = np.flatnonzero((start <= f) & (f < start + LIFETIME))
                pieces, last = [], 0
                for m in alive:
                    pieces.append("," * (3 * (m - last)))
                    pieces.append(",{:.6f},{:.6f},{:.6f}".format(*(0.001 * (m % 977) + 0.01 * f / n_frames,
                                                                   0.5, 0.25)))
                    last = m + 1
                pieces.append("," * (3 * (unlabelled - last)))
                line += "".join(pieces)
            handle.write(line + "\n")


_CHILD = r"""
import json, resource, sys, time
from metro import metrology
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
table = metrology.read_targets(sys.argv[1])
bodies = metrology.read_instrument_poses(sys.argv[1])
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
metrology.read_targets(sys.argv[1])
metrology.read_instrument_poses(sys.argv[1])
again = time.perf_counter() - start
print(json.dumps({"s": seconds, "again_s": again, "mib": (peak - before) / 1024, "rows": len(table),
                  "targets": len(table.target_ids), "bodies": len(bodies)}))
"""


def _ingest(path: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(quick: bool = False) -> None:
    n_frames = 3_000 if quick else 10_000
    with tempfile.TemporaryDirectory() as folder:
        narrow, wide = Path(folder) / "narrow.csv", Path(folder) / "wide.csv"
        _write_take(narrow, n_frames, 0)
        _write_take(wide, n_frames, N_UNLABELLED)
        sizes = {p: p.stat().st_size / 2**20 for p in (narrow, wide)}
        runs = {p: [_ingest(p) for _ in range(3)] for p in (narrow, wide)}
    best = {p: min(r["s"] for r in results) for p, results in runs.items()}
    parse = {p: min(r["again_s"] for r in results) for p, results in runs.items()}
    memory = {p: min(r["mib"] for r in results) for p, results in runs.items()}
    first = runs[wide][0]
    assert first["targets"] == runs[narrow][0]["targets"] == 4 + N_LABELLED, first
    print(f"{n_frames} frames at 120 Hz; 1 rigid body, {4 + N_LABELLED} labelled markers (best of 3, each "
          "in a fresh process)")
    for label, path in (("without unlabelled markers", narrow), (f"with {N_UNLABELLED} unlabelled", wide)):
        print(f"  {label:28s}: {sizes[path]:7.1f} MiB file, ingest {best[path]:6.2f} s (parse again "
              f"{parse[path]:5.2f} s), peak memory +{memory[path]:6.1f} MiB over the imports")
    print(f"  ratio wide / narrow: ingest {best[wide] / best[narrow]:.2f}x (goal <= 2x), parse again "
          f"{parse[wide] / parse[narrow]:.2f}x, peak memory {memory[wide] / max(memory[narrow], 1e-9):.2f}x; "
          f"file size {sizes[wide] / sizes[narrow]:.0f}x")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
