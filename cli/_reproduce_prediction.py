"""``metro reproduce prediction``: the paper's Table 3 experiment beside ours."""

from __future__ import annotations

import click


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro reproduce prediction --out out/reproduce\n"
                      "  metro reproduce prediction --scenario geometric --trajectory sine --epochs 50")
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
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Progress on stderr: a bar on a terminal, else a line every few seconds.")
def prediction(scenario: str, trajectories: str, out_dir: str | None, epochs: int, cycles: int, seed: int,
               progress: bool) -> None:
    """Simulate the paper's runs, train every model, print Table 3 beside ours.

    Trains on the 10/30/50 mm runs and tests on 20/40/60 mm (0.1 Hz, 4 Hz, 10
    cycles), per trajectory type: zero, offset, linear regression, the paper's
    CNN-GRU and GRU, and the recommended model. Scores against the noisy measured
    error and the noise-free truth. Takes a few minutes on 2 CPU cores.
    """
    from metro import studies

    from ._progress import Bar

    scenarios = ("geometric", "dynamic") if scenario == "both" else (scenario,)
    chosen = ("sine", "circle") if trajectories == "both" else (trajectories,)
    with Bar("reproduce", len(scenarios) * len(chosen) * len(studies.MODEL_VARIANTS), "model",
             enabled=progress) as bar:
        result = studies.reproduce_prediction(scenarios=scenarios, trajectories=chosen, epochs=epochs,
                                              cycles=cycles, seed=seed, progress=bar.set)
    click.echo(result.markdown())
    if out_dir:
        for path in studies.write_reproduction(result, out_dir):
            click.echo(f"wrote {path}")
