"""A 20-run campaign with ``--jobs 1`` (baseline) vs ``--jobs 2``: wall time and speed-up.

The 20 runs reuse the sample campaign's export files (sample_data/campaign, real export
formats) under 20 run names, so each run is ingested and posed on its own; the
campaign-level steps (train, evaluate, compensate) are the same in both.  The report
step is left out: it does not depend on --jobs.  ``--quick`` uses 6 runs.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import tomllib

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data" / "campaign" / "campaign.toml"


def _toml_value(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return repr(value)


def _manifest(folder: Path, n_runs: int) -> Path:
    doc = tomllib.loads(SAMPLE.read_text(encoding="utf-8"))
    base = SAMPLE.parent
    lines = ["[campaign]", 'name = "bench"', "[layout]",
             f"file = {_toml_value(str(base / doc['layout']['file']))}"]
    if "robot" in doc:
        lines += ["[robot]", f"file = {_toml_value(str(base / doc['robot']['file']))}"]
    plan = doc.get("plan", {})
    lines += ["[plan.pose]"] + [f"{k} = {_toml_value(v)}" for k, v in plan.get("pose", {}).items()]
    lines += ["[plan.model]", 'kind = "linear"', "[plan.compensation]", 'methods = ["dual-loop"]']
    sample_runs = doc["runs"]
    for i in range(n_runs):
        run = sample_runs[i % len(sample_runs)]
        lines += ["[[runs]]", f'name = "run_{i:02d}"',
                  f"files = {_toml_value([str(base / f) for f in run['files']])}"]
        for key in ("format", "format_options", "role"):
            if key in run:
                lines.append(f"{key} = {_toml_value(run[key])}")
        for key in ("commands", "truth"):
            if key in run:
                lines.append(f"{key} = {_toml_value(str(base / run[key]))}")
    path = folder / "bench.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _time(manifest: Path, out: Path, jobs: int) -> tuple[float, dict[str, str]]:
    from campaign import LocalExecutor, run_campaign

    start = time.perf_counter()
    result = run_campaign(manifest, out, executor=LocalExecutor(jobs=jobs))
    wall = time.perf_counter() - start
    if not result.ok:
        failed = "; ".join(f"{r.run}: {r.reason}" for r in result.failed_runs)
        raise RuntimeError(f"benchmark campaign failed ({failed})")
    return wall, {s.step: s.status for s in result.steps}


def main(quick: bool = False) -> None:
    if not SAMPLE.exists():
        raise RuntimeError(f"{SAMPLE} missing: run tools/make_sample_campaign.py")
    n_runs = 6 if quick else 20
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        manifest = _manifest(folder, n_runs)
        one, steps = _time(manifest, folder / "jobs1", jobs=1)
        two, _ = _time(manifest, folder / "jobs2", jobs=2)
    print(f"campaign of {n_runs} runs (ingest+pose per run, linear model, dual-loop):")
    print(f"  steps: {', '.join(f'{k} {v}' for k, v in steps.items())}")
    print(f"  --jobs 1 (baseline): {one:7.2f} s")
    print(f"  --jobs 2           : {two:7.2f} s")
    print(f"  speed-up jobs 2 vs 1: {one / two:.2f}x")


if __name__ == "__main__":
    main()
