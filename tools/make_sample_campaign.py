"""Regenerate sample_data/campaign: a small simulated campaign in real export formats.

The paper's simulation protocol (Zhou et al. 2025, section 3): the sample robot with the
Table 1 geometric errors plus the bounded random error (uniform +-0.04 mm), measured by
a simulated photogrammetry camera (5 um + 10 um/m); sine in x and circle in xy with
amplitudes/radii 10-60 mm at 0.1 Hz, sampled at 40x the fundamental (4 Hz) for 10
cycles.  Train on 10/30/50 mm, test (and compensate) 20/40/60 mm.  The export format
changes from run to run (point-list CSV with ',' or ';' and decimal comma, Qualisys TSV,
Vicon CSV, C3D) and one run has occluded targets.  Seeded: rerunning gives the same
files.

Usage: .venv/bin/python tools/make_sample_campaign.py [--out sample_data/campaign]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data"
ROBOT = SAMPLE / "robots" / "lab_hexapod.toml"
ERRORS = SAMPLE / "errors" / "paper_table1.toml"
LAYOUT = SAMPLE / "layouts" / "default.toml"
SEED = 20251214

AMPLITUDES_MM = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
TRAIN_MM = (10.0, 30.0, 50.0)
# (kind, amplitude) -> export format; every format appears for train and test runs.
FORMATS = {
    ("sine", 10.0): "points", ("sine", 20.0): "qualisys-tsv", ("sine", 30.0): "c3d",
    ("sine", 40.0): "vicon-csv", ("sine", 50.0): "points;", ("sine", 60.0): "points",
    ("circle", 10.0): "qualisys-tsv", ("circle", 20.0): "points;", ("circle", 30.0): "vicon-csv",
    ("circle", 40.0): "c3d", ("circle", 50.0): "points", ("circle", 60.0): "qualisys-tsv",
}
# The run with occluded targets: P3 hidden for 40 frames (pose from 3 platform targets, no
# residual check), and P1, which defines the platform x axis, for 6 frames (no pose).
OCCLUDED_RUN = ("circle", 40.0)


def _occlusions() -> dict[str, np.ndarray]:
    return {"P3": np.arange(120, 160), "P1": np.arange(250, 256)}


def _write_targets(result, run_dir: Path, fmt: str) -> tuple[str, str]:
    """Write the run's target export with the metrology writers; return (file name, reader)."""
    import metrology

    table = metrology.table_from_simulation(result)
    ids = list(result.target_ids)
    # 5 decimals = 0.01 um: far below the 5-30 um measurement noise, and small files.
    if fmt == "points":
        path = metrology.write_points_csv(table, run_dir / "targets_points.csv", delimiter=",",
                                          digits=5)
    elif fmt == "points;":
        path = metrology.write_points_csv(table, run_dir / "targets_points.txt", delimiter=";",
                                          decimal=",", digits=5, header_style="vendor")
        fmt = "points"
    elif fmt == "qualisys-tsv":
        path = metrology.write_qualisys_tsv(table, run_dir / "targets_qualisys.tsv", ids=ids,
                                            digits=5)
    elif fmt == "vicon-csv":
        path = metrology.write_vicon_csv(table, run_dir / "targets_vicon.csv", ids=ids, digits=5)
    else:
        path = metrology.write_c3d(table, run_dir / "targets.c3d", ids=ids)
    return Path(path).name, fmt


def _toml(value) -> str:
    if isinstance(value, str):
        return '"' + value + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    return repr(value)


def make(out: Path) -> Path:
    import kinematics

    robot = kinematics.StewartPlatform.from_toml(ROBOT)
    errors = kinematics.GeometricErrors.from_toml(ERRORS)
    layout = kinematics.TargetLayout.from_toml(LAYOUT)
    effects = kinematics.NonGeometricEffects(random_error_mm=0.04)
    if out.exists():
        shutil.rmtree(out)
    (out / "runs").mkdir(parents=True)
    blocks = []
    seeds = np.random.SeedSequence(SEED).generate_state(len(FORMATS))
    for index, ((kind, amplitude), fmt) in enumerate(FORMATS.items()):
        name = f"{kind}_{'x' if kind == 'sine' else 'xy'}_{int(amplitude)}"
        if kind == "sine":
            trajectory = kinematics.sine_trajectory("x", amplitude, frequency_hz=0.1, cycles=10,
                                                    samples_per_cycle=40, center=robot)
            info = {"kind": "sine", "axis": "x", "amplitude_mm": amplitude, "frequency_hz": 0.1}
        else:
            trajectory = kinematics.circle_trajectory("xy", amplitude, frequency_hz=0.1, cycles=10,
                                                      samples_per_cycle=40, center=robot)
            info = {"kind": "circle", "plane": "xy", "radius_mm": amplitude, "frequency_hz": 0.1}
        occlusions = _occlusions() if (kind, amplitude) == OCCLUDED_RUN else None
        result = kinematics.simulate(robot, trajectory, errors=errors, effects=effects, layout=layout,
                                     seed=int(seeds[index]), occlusions=occlusions,
                                     trajectory_info=info)
        run_dir = out / "runs" / name
        truth = kinematics.write_ground_truth(result, run_dir)
        Path(truth["layout"]).unlink()  # the campaign's layout is sample_data/layouts/default.toml
        file_name, reader = _write_targets(result, run_dir, fmt)
        role = "train" if amplitude in TRAIN_MM else ["test", "compensate"]
        lines = ["[[runs]]", f'name = "{name}"', f'files = ["runs/{name}/{file_name}"]',
                 f'format = "{reader}"']
        lines += [f'commands = "runs/{name}/commands.csv"', f'truth = "runs/{name}/truth.csv"',
                  f"role = {_toml(role)}", f"trajectory = {_toml(info)}"]
        if occlusions:
            lines.insert(1, "# occluded targets: P3 in frames 120-159, P1 in frames 250-255")
        blocks.append("\n".join(lines))
    manifest = out / "campaign.toml"
    header = f'''# The metro demo campaign (generated by tools/make_sample_campaign.py, seed {SEED}).
# Simulated as in the paper's section 3: Table 1 geometric errors + uniform +-0.04 mm random
# error, photogrammetric noise 5 um + 10 um/m; sine in x and circle in xy, 10-60 mm, 0.1 Hz,
# 4 Hz, 10 cycles.  Train on 10/30/50 mm, test and compensate 20/40/60 mm.
# Format: docs/campaigns.md.

[campaign]
name = "metro-demo"
operator = "metro simulator"
lab = "simulated laboratory (sample_data/robots/lab_hexapod.toml)"
description = "Paper protocol (Zhou et al. 2025, section 3), sine-x and circle-xy runs, mixed export formats"

[robot]
file = "../robots/lab_hexapod.toml"

[layout]
file = "../layouts/default.toml"

[instrument]
name = "simulated MoveInspect XR (5 um + 10 um/m)"
[instrument.uncertainty]
constant_mm = 0.005
per_metre_mm = 0.010
interpretation = "standard"

[plan.pose]
uncertainty = "linear"

[plan.model]
# The model metro recommends (regression base + GRU on the residual, models/).  Early
# stopping (best validation epoch kept) keeps `metro demo` within minutes on 2 cores.
kind = "recommended"
seed = 0
options = {{ early_stopping_patience = 40 }}

[plan.compensation]
methods = ["dual-loop", "iterative"]

[plan.report]
title = "metro demo campaign: error report"
formats = ["html", "pdf"]
'''
    manifest.write_text(header + "\n" + "\n\n".join(blocks) + "\n", encoding="utf-8")
    return manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SAMPLE / "campaign")
    args = parser.parse_args()
    manifest = make(args.out)
    total = sum(p.stat().st_size for p in args.out.rglob("*") if p.is_file())
    print(f"wrote {manifest} ({total / 1e6:.2f} MB in {args.out})")


if __name__ == "__main__":
    main()
