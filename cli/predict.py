"""``metro predict``: predicted pose error along a commanded trajectory CSV."""

from __future__ import annotations

import click

from ._progress import Activity


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro predict model.pt --trajectory planned.csv -o predicted_error.csv")
@click.argument("model", type=click.Path(exists=True, dir_okay=False))
@click.option("--trajectory", required=True, type=click.Path(exists=True, dir_okay=False),
              help="Commanded trajectory CSV (time_s,x_mm,...,gamma_deg).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="CSV of the predicted error (same columns: time_s, then error per DOF).")
def predict(model: str, trajectory: str, output: str) -> None:
    """Predict the pose error (measured − commanded) of MODEL along a commanded trajectory."""
    from metro import workflows

    with Activity("predict", "loading the model and predicting"):
        path = workflows.predict_trajectory_csv(model, trajectory, output)
    click.echo(f"wrote {path}")
