"""``metro export``: write a run's poses, targets or errors as CSV (targets also as TSV or C3D)."""

from __future__ import annotations

import click

from ._progress import Activity


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro export lab.h5 --run sine_x_20 --what poses -o sine_x_20_poses.csv\n"
                      "  metro export lab.h5 --run sine_x_20 --what errors -o sine_x_20_errors.csv")
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--run", "run", required=True, help="Run to export.")
@click.option("--what", type=click.Choice(["poses", "targets", "errors"]), required=True,
              help="poses: frame,time_s,x_mm..gamma_deg,U_x_mm..U_gamma_deg (k=2),flags; targets: the "
                   "points CSV; errors: commanded, measured, error per DOF.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="File to write, its format by its name: *.csv; the targets also as a Qualisys TSV "
                   "(*.tsv) or a C3D file (*.c3d).")
def export(campaign: str, run: str, what: str, output: str) -> None:
    """Export one part of RUN from CAMPAIGN as a CSV file (written atomically).

    The targets go to the format the output's name says: the points CSV, a Qualisys TSV or a
    C3D file, each read back by `metro ingest`.
    """
    from metro import workflows

    with Activity("export", f"writing the {what} of run {run}"):
        path = workflows.export_run(campaign, run, what, output)
    click.echo(f"wrote {path}")
