"""Regenerate sample_data/campaign: a small simulated campaign in real export formats.

The paper's simulation protocol (Zhou et al. 2025, section 3): the sample robot with the
Table 1 geometric errors plus the bounded random error (uniform +-0.04 mm), measured by
a simulated photogrammetry camera (5 um + 10 um/m); sine in x and circle in xy with
amplitudes/radii 10-60 mm at 0.1 Hz, sampled at 40x the fundamental (4 Hz) for 10
cycles.  Train on 10/30/50 mm, test (and compensate) 20/40/60 mm.  The export format
changes from run to run (point-list CSV with ',' or ';' and decimal comma, Qualisys TSV,
Vicon CSV, C3D) and one run has occluded targets.  Seeded: rerunning gives the same
files.  A refinement loop (``metro refine``) on circle_xy_40: the run itself is iteration
0, and circle_xy_40_ilc1 and _ilc2 executed the commands the campaign runner refines from
the iteration before (three measured iterations; the runner computes the fourth command).

Usage: .venv/bin/python tools/make_sample_campaign.py [--out sample_data/campaign] [--refinement-only]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from metro import batch, kinematics, metrology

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
# Test runs whose dual-loop command (from the campaign's own model) is executed and measured
# again: the measured before/after of the paper's Tables 4 and 6.
COMPENSATED = tuple((kind, a) for kind in ("sine", "circle") for a in (20.0, 40.0, 60.0))
# The refinement loop: desired = the circle_xy_40 run's commands; measured iterations 0..2.
REFINED = ("circle", 40.0)
REFINED_ITERATIONS = 2  # iterations measured after the uncompensated run (iteration 0)


def _occlusions() -> dict[str, np.ndarray]:
    return {"P3": np.arange(120, 160), "P1": np.arange(250, 256)}


def _write_targets(result, run_dir: Path, fmt: str) -> tuple[str, str]:
    """Write the run's target export with the metrology writers; return (file name, reader)."""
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


def _simulate_to(run_dir: Path, trajectory, fmt: str, seed: int, setup: dict, info: dict,
                 occlusions=None) -> str:
    """Simulate a commanded trajectory, write its export and ground truth; return the file name."""
    result = kinematics.simulate(setup["robot"], trajectory, errors=setup["errors"],
                                 effects=setup["effects"], layout=setup["layout"], seed=seed,
                                 occlusions=occlusions, trajectory_info=info)
    truth = kinematics.write_ground_truth(result, run_dir)
    Path(truth["layout"]).unlink()  # the campaign's layout is sample_data/layouts/default.toml
    file_name, reader = _write_targets(result, run_dir, fmt)
    return file_name, reader


def _measured_runs(out: Path, setup: dict) -> list[str]:
    """Stage 1: the 12 measured runs; return their manifest blocks."""
    robot = setup["robot"]
    blocks = []
    seeds = np.random.SeedSequence(SEED).generate_state(len(FORMATS) + len(COMPENSATED))
    for index, ((kind, amplitude), fmt) in enumerate(FORMATS.items()):
        name = _run_name(kind, amplitude)
        if kind == "sine":
            trajectory = kinematics.sine_trajectory("x", amplitude, frequency_hz=0.1, cycles=10,
                                                    samples_per_cycle=40, center=robot)
            info = {"kind": "sine", "axis": "x", "amplitude_mm": amplitude, "frequency_hz": 0.1}
        else:
            trajectory = kinematics.circle_trajectory("xy", amplitude, frequency_hz=0.1, cycles=10,
                                                      samples_per_cycle=40, center=robot)
            info = {"kind": "circle", "plane": "xy", "radius_mm": amplitude, "frequency_hz": 0.1}
        occlusions = _occlusions() if (kind, amplitude) == OCCLUDED_RUN else None
        file_name, reader = _simulate_to(out / "runs" / name, trajectory, fmt, int(seeds[index]),
                                         setup, info, occlusions)
        role = "train" if amplitude in TRAIN_MM else ["test", "compensate"]
        lines = ["[[runs]]", f'name = "{name}"', f'files = ["runs/{name}/{file_name}"]',
                 f'format = "{reader}"']
        lines += [f'commands = "runs/{name}/commands.csv"', f'truth = "runs/{name}/truth.csv"',
                  f"role = {_toml(role)}", f"trajectory = {_toml(info)}"]
        if occlusions:
            lines.insert(1, "# occluded targets: P3 in frames 120-159, P1 in frames 250-255")
        blocks.append("\n".join(lines))
    return blocks


def _compensated_runs(out: Path, manifest: Path, setup: dict) -> list[str]:
    """Stage 2: run the stage-1 campaign, execute its dual-loop commands, measure them again."""
    seeds = np.random.SeedSequence(SEED).generate_state(len(FORMATS) + len(COMPENSATED))
    blocks = []
    with tempfile.TemporaryDirectory() as tmp:
        result = batch.run_campaign(manifest, Path(tmp) / "stage1")
        if not result.ok:
            raise SystemExit(f"stage-1 campaign failed:\n{batch.format_summary(result)}")
        for offset, (kind, amplitude) in enumerate(COMPENSATED):
            source = _run_name(kind, amplitude)
            name = f"{source}_dual-loop"
            sent = kinematics.Trajectory.from_csv(Path(tmp) / "stage1" / "compensated"
                                                  / f"{source}.dual-loop.csv")
            info = ({"kind": "sine", "axis": "x", "amplitude_mm": amplitude, "frequency_hz": 0.1}
                    if kind == "sine" else
                    {"kind": "circle", "plane": "xy", "radius_mm": amplitude, "frequency_hz": 0.1})
            run_dir = out / "runs" / name
            file_name, reader = _simulate_to(run_dir, sent, "c3d", int(seeds[len(FORMATS) + offset]),
                                             setup, info)
            # the simulator's commands.csv is the command sent; the run is scored against the
            # desired trajectory (the source run's commands)
            (run_dir / "commands.csv").rename(run_dir / "sent_commands.csv")
            blocks.append("\n".join([
                "[[runs]]", f'name = "{name}"', f'files = ["runs/{name}/{file_name}"]',
                f'format = "{reader}"', f'commands = "runs/{source}/commands.csv"',
                f'truth = "runs/{name}/truth.csv"', f'compensated_from = "{source}"',
                'compensation_method = "dual-loop"', f"trajectory = {_toml(info)}"]))
    return blocks


def _refinement_block(loop: str, iteration: int) -> str:
    return "\n".join(["[runs.refinement]", f'desired = "runs/{loop}/commands.csv"',
                      f"iteration = {iteration}", f'name = "{loop}"'])


def _refinement_runs(out: Path, blocks: list[str], setup: dict) -> list[str]:
    """Stage 3: the refinement loop, each command refined by the campaign runner itself."""
    loop = _run_name(*REFINED)
    info = {"kind": "circle", "plane": "xy", "radius_mm": REFINED[1], "frequency_hz": 0.1}
    seeds = np.random.SeedSequence(SEED + 16).generate_state(REFINED_ITERATIONS)
    blocks = list(blocks)
    index = next(i for i, b in enumerate(blocks) if f'name = "{loop}"' in b)
    blocks[index] = blocks[index] + "\n" + _refinement_block(loop, 0)
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(1, REFINED_ITERATIONS + 1):
            # ingest + pose + refine only: the loop's runs so far, in the demo's setting
            header = _header(out).split("[plan.pose]")[0] + '[plan]\nsteps = ["ingest", "pose", "refine"]\n'
            loop_blocks = [b for b in blocks if f'name = "{loop}' in b]
            manifest = out / "refine-stage.toml"
            manifest.write_text(header + "\n" + "\n\n".join(loop_blocks) + "\n", encoding="utf-8")
            try:
                result = batch.run_campaign(manifest, Path(tmp) / f"stage3-{k}")
            finally:
                manifest.unlink()
            if not result.ok:
                raise SystemExit(f"refinement stage failed:\n{batch.format_summary(result)}")
            command = Path(tmp) / f"stage3-{k}" / "refined" / f"{loop}.it{k}.csv"
            name = f"{loop}_ilc{k}"
            run_dir = out / "runs" / name
            file_name, reader = _simulate_to(run_dir, kinematics.Trajectory.from_csv(command), "c3d",
                                             int(seeds[k - 1]), setup, info)
            shutil.copyfile(command, run_dir / "commands.csv")  # the command executed, with its lineage
            blocks.append("\n".join([
                "[[runs]]", f'name = "{name}"', f'files = ["runs/{name}/{file_name}"]',
                f'format = "{reader}"', f'commands = "runs/{name}/commands.csv"',
                f'truth = "runs/{name}/truth.csv"', f"trajectory = {_toml(info)}",
                _refinement_block(loop, k)]))
    return blocks


def _relative(path: Path, folder: Path) -> str:
    return Path(os.path.relpath(path.resolve(), folder.resolve())).as_posix()


def _run_name(kind: str, amplitude: float) -> str:
    return f"{kind}_{'x' if kind == 'sine' else 'xy'}_{int(amplitude)}"


def make(out: Path) -> Path:
    setup = _setup()
    if out.exists():
        shutil.rmtree(out)
    (out / "runs").mkdir(parents=True)
    blocks = _measured_runs(out, setup)
    manifest = _write_manifest(out, blocks, stage=1)
    blocks += _compensated_runs(out, manifest, setup)
    blocks = _refinement_runs(out, blocks, setup)
    return _write_manifest(out, blocks, stage=2)


def _setup() -> dict:
    return {"robot": kinematics.StewartPlatform.from_toml(ROBOT),
            "errors": kinematics.GeometricErrors.from_toml(ERRORS),
            "layout": kinematics.TargetLayout.from_toml(LAYOUT),
            "effects": kinematics.NonGeometricEffects(random_error_mm=0.04)}


def remake_refinement(out: Path) -> Path:
    """Regenerate only stage 3 (the refinement loop) of an existing sample campaign."""
    text = (out / "campaign.toml").read_text(encoding="utf-8")
    blocks = ["[[runs]]" + b.rstrip("\n") for b in text.split("\n[[runs]]")[1:]]
    loop = _run_name(*REFINED)
    blocks = [b.split("\n[runs.refinement]")[0] for b in blocks if f'name = "{loop}_ilc' not in b]
    for old in (out / "runs").glob(f"{loop}_ilc*"):
        shutil.rmtree(old)
    return _write_manifest(out, _refinement_runs(out, blocks, _setup()), stage=2)


def _write_manifest(out: Path, blocks: list[str], stage: int) -> Path:
    manifest = out / "campaign.toml"
    header = _header(out)
    if stage == 1:
        # stage 1 only trains, evaluates and compensates (no report needed to make stage 2)
        header = header[:header.index("[plan.report]")]
    manifest.write_text(header + "\n" + "\n\n".join(blocks) + "\n", encoding="utf-8")
    return manifest


def _header(out: Path) -> str:
    return f'''# The metro demo campaign (generated by tools/make_sample_campaign.py, seed {SEED}).
# Simulated as in the paper's section 3: Table 1 geometric errors + uniform +-0.04 mm random
# error, photogrammetric noise 5 um + 10 um/m; sine in x and circle in xy, 10-60 mm, 0.1 Hz,
# 4 Hz, 10 cycles.  Train on 10/30/50 mm, test and compensate 20/40/60 mm.  The runs
# *_dual-loop executed the dual-loop command this campaign computes for the 20/40/60 mm runs
# (the simulated robot run again with it, then measured): the measured "after" of the
# paper's Tables 4 and 6.  circle_xy_40, circle_xy_40_ilc1 and _ilc2 are three measured
# iterations of a refinement loop (metro refine): each _ilc run executed the command the
# campaign refines from the iteration before; `metro campaign run` computes the next one.
# Format: docs/campaigns.md.

[campaign]
name = "metro-demo"
operator = "metro simulator"
lab = "simulated laboratory"
description = "Paper protocol (Zhou et al. 2025, section 3), sine-x and circle-xy runs, mixed export formats"

[robot]
file = "{_relative(ROBOT, out)}"

[layout]
file = "{_relative(LAYOUT, out)}"

[instrument]
name = "simulated MoveInspect XR (5 um + 10 um/m)"
[instrument.uncertainty]
constant_mm = 0.005
per_metre_mm = 0.010
interpretation = "standard"

[certificate]
# What the report's certificate prints (the fields of `metro annotate`); a simulated
# campaign, so the instrument is named as simulated and the serials say so.  No reviewer:
# nobody reviewed it, so every page of its report says DRAFT.  Fields not given here
# (payload, velocity, warm-up) print as "not stated".
certificate_number = "METRO-DEMO-0001"
robot_serial = "simulated"
controller = "simulated position loop (typical non-geometric effects)"
instrument_serial = "simulated"
instrument_accuracy = "5 um + 10 um/m (the simulated measurement noise, standard uncertainty)"
instrument_certificate = "none (simulated instrument)"
cycles = 10
temperature_c = 20.0
pressure_hpa = 1013.0
humidity_pct = 45.0
# What the Digital Calibration Certificate (reports/campaign.dcc.xml) needs besides: the dates the
# simulated exports were made (tools/make_sample_campaign.py; the _ilc runs two days later), and a
# simulated laboratory that is nowhere: ZZ is the ISO 3166-1 user-assigned code for an unknown country.
measurement_date = "2026-12-14"
measurement_end_date = "2026-12-16"
measured_at = "laboratory"
lab_address = "none (simulated laboratory)"
lab_country = "ZZ"
customer = "none (demonstration campaign)"
customer_address = "none (demonstration campaign)"
robot_manufacturer = "none (simulated hexapod)"

[specification]
# Acceptance limits for the demo hexapod, ISO 9283 path characteristics (mm); the
# uncompensated robot misses AT_p, the compensated commands meet it.
AT_p_mm = 0.25
RT_p_mm = 0.5
decision_rule = "guarded"

[plan.pose]
uncertainty = "linear"

[plan.model]
# The model metro recommends (regression base + GRU on the residual, models/).  Early
# stopping (best validation epoch kept) keeps `metro demo` within minutes on 2 cores.
kind = "recommended"
seed = 0
options = {{ early_stopping_patience = 40 }}

[plan.calibration]
# 42-parameter kinematic calibration from the train runs, validated on the test runs
# (the classical model-based answer, beside the learned model)

[plan.compensation]
methods = ["dual-loop", "iterative", "calibrated"]

[plan.refinement]
# iterative learning (metro refine) for the runs with [runs.refinement]
gain = 1.0

[plan.report]
title = "metro demo campaign: test report"
formats = ["html", "pdf"]
'''


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SAMPLE / "campaign")
    parser.add_argument("--refinement-only", action="store_true",
                        help="regenerate only the refinement loop runs of an existing campaign")
    args = parser.parse_args()
    manifest = remake_refinement(args.out) if args.refinement_only else make(args.out)
    total = sum(p.stat().st_size for p in args.out.rglob("*") if p.is_file())
    print(f"wrote {manifest} ({total / 1e6:.2f} MB in {args.out})")


if __name__ == "__main__":
    main()
