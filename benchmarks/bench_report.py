"""Report time for the 18-run demo campaign (goal: 10 s for HTML + PDF on 2 cores).

The campaign is the one ``metro demo`` makes (18 runs, the recommended model's
predictions, compensated runs measured again, a kinematic calibration, a
specification and certificate metadata); give one with ``--campaign PATH`` (and
its model with ``--model PATH``, as ``metro demo`` reports it), else
it is made first (about 2 min, not part of the measurement).  ``--quick`` uses a
4-run campaign made the way a lab makes one: ``metro simulate`` → ``metro
ingest`` → ``metro pose`` for sines and circles, a linear error model trained on
two runs and evaluated on the rest.  Measured in the same run:

- baseline: reading the campaign into the report inputs (``inputs_from_campaign``);
- building the report model, HTML only, PDF only;
- both formats, each figure built once (drawn on its PDF page and cut from it as
  the HTML's SVG): the whole ``metro report`` job after the read, with every page
  drawn in this process, and with the later PDF pages drawn in a second process
  (``metro report`` takes the second process only when a CPU is idle).  The CPU
  seconds of each process are printed: the larger one is the wall time on two
  idle CPUs.

CPU seconds are printed beside wall seconds: on a shared machine the wall time
depends on what else runs.
"""

from __future__ import annotations

import os
import re
import resource
import tempfile
import time
from pathlib import Path

from click.testing import CliRunner

REPO = Path(__file__).resolve().parent.parent
GOAL_S = 10.0


def _invoke(args: list[str]) -> str:
    from metro.cli.main import metro

    result = CliRunner().invoke(metro, args, catch_exceptions=False)
    if result.exit_code != 0:
        raise RuntimeError(f"metro {args[0]} failed: {result.output}")
    return result.output


def make_campaign(folder: Path, n_runs: int, cycles: int, samples_per_cycle: int) -> tuple[Path, list[str]]:
    campaign = folder / "campaign.h5"
    errors = REPO / "sample_data" / "errors" / "paper_table1.toml"
    robot = REPO / "sample_data" / "robots" / "lab_hexapod.toml"
    names = []
    for i in range(n_runs):
        amplitude = 10 * (1 + (i // 2) % 6)
        if i % 2 == 0:
            name = f"sine_{amplitude}_{i}"
            trajectory = ["--trajectory", "sine", "--amplitude-mm", str(amplitude)]
        else:
            name = f"circle_{amplitude}_{i}"
            trajectory = ["--trajectory", "circle", "--radius-mm", str(amplitude)]
        out = folder / name
        _invoke(["simulate", "--errors", str(errors), *trajectory, "--frequency-hz", "0.1",
                 "--cycles", str(cycles), "--samples-per-cycle", str(samples_per_cycle), "--effects",
                 "typical", "--seed", str(i), "--formats", "points", "-o", str(out)])
        _invoke(["ingest", str(out / "targets_points.csv"), "-o", str(campaign), "--run", name,
                 "--commands", str(out / "commands.csv"), "--truth", str(out / "truth.csv"),
                 "--layout", str(out / "layout.toml"), "--robot", str(robot)])
        _invoke(["pose", str(campaign), "--run", name])
        names.append(name)
    model = folder / "linear.pt"
    _invoke(["train", str(campaign), "--runs", ",".join(names[:2]), "--model", "linear", "-o", str(model)])
    _invoke(["evaluate", str(model), str(campaign), "--runs", ",".join(names[2:])])
    return campaign, names


def _timed(func):
    wall, cpu = time.perf_counter(), time.process_time()
    value = func()
    return value, time.perf_counter() - wall, time.process_time() - cpu


def main(quick: bool = False, campaign_path: str | None = None, model_path: str | None = None) -> None:
    from metro import reports
    from metro.reports._build import build_report_from_inputs

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        start = time.perf_counter()
        model = None
        if campaign_path is not None:
            campaign = Path(campaign_path)
            model = model_path
        elif quick:
            campaign, _ = make_campaign(folder, 4, 3, 40)
        else:
            from metro import batch

            demo = batch.run_demo(folder / "demo").campaign
            campaign, model = demo.campaign_path, demo.campaign_path.parent / "model.pt"
        # the report `metro demo` writes: with the model's training curves and predictions
        model = str(model) if model is not None and Path(model).exists() else None
        n_runs = len(reports.inputs_from_campaign(campaign).runs)
        with_model = " and its model" if model else ""
        print(f"campaign: {n_runs} runs{with_model}, made in {time.perf_counter() - start:.1f} s "
              "(not part of the measurement)")
        inputs, read_s, read_cpu = _timed(lambda: reports.inputs_from_campaign(campaign, model=model))
        report, build_s, build_cpu = _timed(lambda: build_report_from_inputs(inputs))
        _, html_s, html_cpu = _timed(lambda: reports.write_html(report, folder / "html_only.html"))
        _, pdf_s, pdf_cpu = _timed(lambda: reports.render_pdf(report, folder / "pdf_only.pdf",
                                                              parallel=False))
        _, both_s, both_cpu = _timed(lambda: reports.write_report(report, folder / "both", parallel=False))

        def full(parallel: bool) -> list[Path]:
            built = reports.build_report(campaign, model=model)
            out = folder / ("report2" if parallel else "report")
            return reports.write_report(built, out, parallel=parallel)

        written, total_s, total_cpu = _timed(lambda: full(False))
        children_before = resource.getrusage(resource.RUSAGE_CHILDREN)
        _, two_s, two_cpu = _timed(lambda: full(True))
        children_after = resource.getrusage(resource.RUSAGE_CHILDREN)
        child_cpu = ((children_after.ru_utime + children_after.ru_stime)
                     - (children_before.ru_utime + children_before.ru_stime))
        pages = len(re.findall(rb"/Type\s*/Page\b(?!s)", (folder / "report.pdf").read_bytes()))
        print(f"report: {len(report.figures)} figures, {len(report.tables)} tables, {pages} PDF pages, "
              f"HTML {written[0].stat().st_size / 1e6:.1f} MB, PDF {written[1].stat().st_size / 1e6:.1f} MB")
        print(f"baseline  read the campaign (inputs)          {read_s:6.2f} s wall {read_cpu:6.2f} s cpu")
        print(f"          build the report model              {build_s:6.2f} s wall {build_cpu:6.2f} s cpu")
        print(f"          HTML only                           {html_s:6.2f} s wall {html_cpu:6.2f} s cpu")
        print(f"          PDF only                            {pdf_s:6.2f} s wall {pdf_cpu:6.2f} s cpu")
        print(f"          HTML + PDF, figures built once      {both_s:6.2f} s wall {both_cpu:6.2f} s cpu "
              f"(HTML only + PDF only: {html_s + pdf_s:.2f} s)")
        larger = max(two_cpu, child_cpu)
        print(f"measured  read + build + HTML + PDF, one process   {total_s:6.2f} s wall "
              f"{total_cpu:6.2f} s cpu")
        print(f"measured  the same, later pages in a 2nd process {two_s:6.2f} s wall (cpu: this process "
              f"{two_cpu:.2f} s, second {child_cpu:.2f} s; on two idle CPUs about {larger:.1f} s)")
        from metro.reports._pdf import _two_processes

        print(f"metro report would now render {'in two processes' if _two_processes() else 'in one'} "
              f"(a second process only when a CPU is idle)")
        print(f"load average (1 min) at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs "
              f"(wall times stretch when other work shares the CPUs)")
        print(f"ratio: report / read = {total_s / read_s:.1f}x; one process / two processes (CPU of the "
              f"larger) = {total_cpu / larger:.2f}x")
        # on idle CPUs a process's wall time is its CPU time, which does not stretch under load
        idle_s = min(total_cpu, larger)
        verdict = "met" if idle_s < GOAL_S else "MISSED"
        print(f"goal: {n_runs}-run campaign report under {GOAL_S:.0f} s on 2 CPUs: {verdict} ({idle_s:.1f} s "
              f"on idle CPUs, from the CPU times; wall at this load: one process {total_s:.1f} s, "
              f"two {two_s:.1f} s)")

if __name__ == "__main__":
    import sys

    given = sys.argv[sys.argv.index("--campaign") + 1] if "--campaign" in sys.argv else None
    given_model = sys.argv[sys.argv.index("--model") + 1] if "--model" in sys.argv else None
    main(quick="--quick" in sys.argv, campaign_path=given, model_path=given_model)
