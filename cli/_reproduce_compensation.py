"""``metro reproduce compensation``: the paper's Tables 4/6 for every compensator."""

from __future__ import annotations

import click

from ._progress import Bar


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro reproduce compensation --quick\n"
                      "  metro reproduce compensation --scenario dynamic --model recommended")
@click.option("--scenario", type=click.Choice(["geometric", "dynamic", "combined", "all"]), default="all",
              show_default=True, help="Table 1 errors + ±0.04 mm; servo lag, backlash, gain error; both.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="out/reproduce-compensation",
              show_default=True, help="Directory for compensation_tables.md and compensation_study.json.")
@click.option("--robot", "robot_path", type=click.Path(exists=True, dir_okay=False),
              help="Nominal robot TOML [sample_data/robots/lab_hexapod.toml].")
@click.option("--errors", "errors_path", type=click.Path(exists=True, dir_okay=False),
              help="Geometric errors TOML [sample_data/errors/paper_table1.toml].")
@click.option("--model", "model_kind", type=click.Choice(["linear", "recommended", "cnn-gru", "gru"]),
              default="linear", show_default=True, help="Learned error model used by the compensators.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every simulated run.")
@click.option("--quick", is_flag=True, help="3 cycles per run instead of the paper's 10.")
@click.option("--format", "export_format", default="c3d", show_default=True,
              type=click.Choice(["c3d", "points", "points-per-epoch", "qualisys-tsv", "vicon-csv"]),
              help="Target export each simulated run is written in and read back from.")
@click.option("--results-md", type=click.Path(exists=True, dir_okay=False),
              help="Also replace the compensation block of this markdown file (docs/results.md).")
def compensation(scenario: str, out_dir: str, robot_path: str | None, errors_path: str | None,
                 model_kind: str, seed: int, quick: bool, export_format: str,
                 results_md: str | None) -> None:
    """Simulate, compensate and re-measure the paper's sine and circle trajectories.

    Trains the error model and calibrates the robot on the 10/30/50 mm runs, then
    compensates the 20/40/60 mm runs (and an unseen figure-eight) with none,
    offset only, dual-loop (paper and phase-aware), iterative, calibrated and
    calibrated+residual; every command is run on the simulated robot and
    re-measured through a target export file (--format) and the pose derivation.
    """
    from metro import studies

    with Bar("compensation", 0, "trajectory") as bar:               # the study sets the total
        _, written = studies.reproduce_compensation(scenario, out_dir, robot_path, errors_path,
                                                    model_kind=model_kind, seed=seed, quick=quick,
                                                    results_md=results_md, export_format=export_format,
                                                    progress=bar.set)
    for path in written:
        click.echo(f"wrote {path}")
