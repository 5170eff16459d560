"""``metro evaluate``: score a trained model on test runs and store its predictions."""

from __future__ import annotations

import click

from ._device import checked_device, device_option
from ._progress import Activity


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro evaluate model.pt lab.h5 --runs sine_x_20,sine_x_40\n"
                      "  metro evaluate model.pt lab.h5 --runs sine_x_20 --json metrics.json --no-store\n"
                      "  metro evaluate model.pt lab.h5 --runs sine_x_20,sine_x_40 --device cpu")
@click.argument("model", type=click.Path(exists=True, dir_okay=False))
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--runs", "runs", required=True, metavar="R4,R5,...", help="Test runs (not used in training).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the metrics as JSON: {\"runs\": {run: {rmse, mae, max_ae, ...}}}.")
@click.option("--name", "model_name", help="Group name under /runs/<run>/predictions/ [the model kind].")
@click.option("--no-store", is_flag=True, help="Do not store the predictions in the campaign.")
@device_option
def evaluate(model: str, campaign: str, runs: str, json_path: str | None, model_name: str | None,
             no_store: bool, device: str) -> None:
    """Score MODEL on runs of CAMPAIGN: RMSE, MAE and max AE per run and DOF.

    Scores are against the measured error and, for simulated runs, against the
    noise-free truth. Predictions are stored in the campaign unless --no-store.
    """
    from metro import core, models, workflows

    predictor = models.load_predictor(model, device=checked_device(device))
    for difference in predictor.config_differences:
        click.echo(f"note: config differs from the {predictor.kind} defaults: {difference}")
    series = workflows.read_runs(campaign, workflows.parse_run_list(runs, "--runs"))
    with Activity("evaluate", f"predicting {len(series)} run(s)"):
        result = models.evaluate(predictor, series)
    click.echo(result.table())
    if not no_store:
        name = model_name or predictor.kind
        workflows.store_predictions(campaign, series, result.predictions, name,
                                 attrs={"model_sha256": core.file_sha256(model),
                                        "model_kind": predictor.kind})
        click.echo(f"stored predictions as /runs/<run>/predictions/{name}")
    if json_path:
        models.write_metrics_json(result, json_path)
        click.echo(f"wrote {json_path}")
