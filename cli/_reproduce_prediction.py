"""``metro reproduce prediction``: the paper's Table 3 experiment beside ours."""

from __future__ import annotations

import click

from ._device import checked_device, device_option
from ._progress import Bar


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro reproduce prediction --out out/reproduce\n"
                      "  metro reproduce prediction --scenario geometric --trajectory sine --epochs 50\n"
                      "  metro reproduce prediction --jobs 2\n"
                      "  metro reproduce prediction --executor dask --scheduler tcp://head:8786")
@click.option("--scenario", type=click.Choice(["geometric", "dynamic", "both"]), default="both",
              show_default=True,
              help="geometric: Table 1 errors + ±0.04 mm (the paper); dynamic: plus leg gain "
                   "error, servo lag and backlash.")
@click.option("--trajectory", "trajectories", type=click.Choice(["sine", "circle", "both"]),
              default="both", show_default=True, help="Sine in x and/or circle in xy.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Also write prediction.md and prediction.json into this directory.")
@click.option("--epochs", type=int, default=500, show_default=True, help="Network epochs (paper: 500).")
@click.option("--cycles", type=int, default=10, show_default=True, help="Cycles per run (paper: 10).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of noise and networks.")
@click.option("--jobs", "-j", type=int, default=None,
              help="Trainings run at once, one process and one CPU core each  [default: number of cores]")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="Where the trainings run: local processes, or a Dask cluster.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Dask scheduler address (tcp://host:8786), with --executor dask; start the workers "
                   "with --nthreads 1 (one training per process).")
@device_option
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Progress on stderr: a bar on a terminal, else a line every few seconds.")
def prediction(scenario: str, trajectories: str, out_dir: str | None, epochs: int, cycles: int, seed: int,
               jobs: int | None, executor: str, scheduler: str | None, device: str, progress: bool) -> None:
    """Simulate the paper's runs, train every model, print Table 3 beside ours.

    Trains on the 10/30/50 mm runs and tests on 20/40/60 mm (0.1 Hz, 4 Hz, 10
    cycles), per trajectory type: zero, offset, linear regression, the paper's
    CNN-GRU and GRU, and the recommended model. Scores against the noisy measured
    error and the noise-free truth. The trainings are independent: they run side by
    side, one per core (same results as one after the other).
    """
    from metro import batch, studies

    scenarios = ("geometric", "dynamic") if scenario == "both" else (scenario,)
    chosen = ("sine", "circle") if trajectories == "both" else (trajectories,)
    device = checked_device(device)
    pool = batch.make_executor(executor, jobs=jobs, scheduler=scheduler)
    # one line every few seconds in a log (the bar's own beat), also while the first (longest)
    # trainings run; the note says where they run
    with Bar("reproduce", len(scenarios) * len(chosen) * len(studies.MODEL_VARIANTS), "model",
             enabled=progress) as bar:
        bar.set(0, note=f"training ({pool.description})")
        result = studies.reproduce_prediction(scenarios=scenarios, trajectories=chosen, epochs=epochs,
                                              cycles=cycles, seed=seed, progress=bar.set, executor=pool,
                                              device=device)
    click.echo(result.markdown())
    if out_dir:
        for path in studies.write_reproduction(result, out_dir):
            click.echo(f"wrote {path}")
