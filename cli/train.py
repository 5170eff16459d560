"""``metro train``: fit a trajectory-error predictor on whole runs of a campaign."""

from __future__ import annotations

import click

from ._defaults import LibraryDefault
from ._device import checked_device, device_option
from ._progress import Bar

# Mirrors models.MODEL_KINDS (kept here so `metro train --help` does not import torch).
_KINDS = ("recommended", "cnn-gru", "gru", "linear", "offset", "zero")


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro train lab.h5 --runs sine_x_10,sine_x_30,sine_x_50 -o model.pt\n"
                      "  metro train lab.h5 --runs sine_x_10,sine_x_30 --model cnn-gru --epochs 500 \\\n"
                      "      -o cnn_gru.pt\n"
                      "  metro train lab.h5 --runs sine_x_10,sine_x_30 --device cpu -o model.pt")
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--runs", "runs", required=True, metavar="R1,R2,...",
              help="Training runs (whole runs; test on other runs).")
@click.option("--model", "kind", type=click.Choice(_KINDS), default=None,
              help="Model kind [default: recommended, or the config file's kind].")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Checkpoint file to write (MODEL.pt).")
@click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False),
              help="TOML file with ModelConfig fields (top level or [model]); options below win.")
@click.option("--seed", type=int, cls=LibraryDefault, default_from="metro.models:TrainingOptions.seed",
              help="Seed of weights and batch order.")
@click.option("--epochs", type=int, help="Training epochs [paper: 500].")
@click.option("--batch-size", type=int, help="Batch size [paper: 32].")
@click.option("--learning-rate", type=float, help="Initial Adam learning rate [paper: 0.01].")
@click.option("--lr-decay-epoch", type=int, help="Epoch of the learning-rate decay [paper: 400].")
@click.option("--lr-decay-rate", type=float, help="Learning-rate factor at that epoch [paper: 0.1].")
@click.option("--loss", type=click.Choice(["mae", "mse"]), help="Training loss [paper: mae].")
@click.option("--window", type=int, help="Samples per causal input window [10].")
@click.option("--inputs", type=click.Choice(["pose", "pose+velocity"]),
              help="Network input channels [paper models: pose; recommended: pose+velocity].")
@click.option("--conv-filters", metavar="F1,F2|none",
              help="Conv1d filters per layer [cnn-gru: 6,3; gru and recommended: none].")
@click.option("--kernel-size", type=int, help="Conv1d kernel width [3].")
@click.option("--gru-units", type=int, help="GRU hidden units [6].")
@click.option("--base-features", type=click.Choice(["pose", "pose+velocity", "pose+velocity+quadratic"]),
              help="Regression features [linear: pose+velocity; recommended base: pose+velocity+quadratic].")
@click.option("--validation-fraction", type=float,
              help="Chronological tail of each training run used for validation [0.4 = 3:2].")
@click.option("--early-stopping", "early_stopping_patience", type=int,
              help="Stop after N epochs without a better validation loss [0 = off].")
@device_option
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Show progress on stderr: epoch k/N, losses, elapsed, ETA (a line every few "
                   "seconds when not on a terminal).")
def train(campaign: str, runs: str, kind: str | None, output: str, config_path: str | None, seed: int,
          device: str, progress: bool, **options: object) -> None:
    """Train an error predictor (measured − commanded pose) on runs of CAMPAIGN.

    The runs must have been ingested with --commands and posed. Inside each run the
    chronological first 60 % trains and the last 40 % validates; evaluate on other
    runs with `metro evaluate`.
    """
    from metro import models, workflows

    overrides = {k: v for k, v in options.items() if v is not None}
    overrides["device"] = checked_device(device)
    if "conv_filters" in overrides:
        overrides["conv_filters"] = models.parse_int_list(str(overrides["conv_filters"]), "--conv-filters")
    if kind is not None:
        overrides["kind"] = kind
    config = models.config_from_sources(config_path, overrides)
    series = workflows.read_runs(campaign, workflows.parse_run_list(runs, "--runs"))
    with Bar(f"train {config.kind}", config.epochs if config.has_network else 0, "epoch",
             enabled=progress) as bar:
        predictor = models.train(series, config, seed=seed, progress=_Progress(bar))
    path = models.save_predictor(predictor, output)
    click.echo(models.training_summary(predictor))
    click.echo(f"wrote {path}")


class _Progress:
    """models.TrainingProgress on a progress bar: epochs with their losses; decisions as lines."""

    def __init__(self, bar: Bar) -> None:
        self.bar = bar

    def epoch(self, done: int, total: int, train_loss: float, validation_loss: float | None) -> None:
        val = "" if validation_loss is None else f", validation loss {validation_loss:.4g}"
        self.bar.set(done, total, note=f"train loss {train_loss:.4g}{val}")

    def note(self, text: str) -> None:
        self.bar.echo(f"train: {text}")
