"""``metro compensate``: a new commanded trajectory that cancels the predicted error."""

from __future__ import annotations

from pathlib import Path

import click

from ._device import checked_device, device_option
from ._progress import Activity

# Mirrors models.COMPENSATION_METHODS (kept here so `metro compensate --help` stays light).
_METHODS = ("dual-loop", "iterative", "calibrated", "calibrated+residual")


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro compensate model.pt --trajectory desired.csv --method iterative \\\n"
                      "      -o command.csv\n"
                      "  metro compensate model.pt --trajectory desired.csv --method dual-loop \\\n"
                      "      --frequency-hz 0.1 -o command.csv\n"
                      "  metro compensate calibrated.toml --robot robot.toml --trajectory desired.csv \\\n"
                      "      --method calibrated -o command.csv")
@click.argument("model_or_robot", type=click.Path(exists=True, dir_okay=False))
@click.option("--trajectory", "trajectory", required=True, type=click.Path(exists=True, dir_okay=False),
              help="Desired trajectory CSV (time_s,x_mm,...,gamma_deg).")
@click.option("--method", type=click.Choice(_METHODS), required=True,
              help="dual-loop: the paper's sinusoid fit; iterative: q + e(q) = desired for any "
                   "shape; calibrated: calibrated robot in IK; calibrated+residual: both.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Commanded trajectory CSV to write (COMMANDED.csv).")
@click.option("--robot", "robot_path", type=click.Path(exists=True, dir_okay=False),
              help="Nominal robot TOML: stroke checks and l1_mm..l6_mm columns (required by the "
                   "calibrated methods).")
@click.option("--frequency-hz", type=float, help="Dual-loop fundamental [estimated from the trajectory].")
@click.option("--form", "dual_loop_form", type=click.Choice(["phase-aware", "amplitude-offset"]),
              default="phase-aware", show_default=True,
              help="Dual-loop fit: a·sin + b·cos + c, or the paper's in-phase amplitude + offset.")
@click.option("--residual-model", type=click.Path(exists=True, dir_okay=False),
              help="Predictor of what remains after calibration (calibrated+residual).")
@click.option("--max-iterations", type=int, default=30, show_default=True,
              help="Model evaluations of the iterative methods.")
@click.option("--tolerance", type=float, default=1e-5, show_default=True,
              help="Converged when max |q + e(q) - desired| is below this (mm, deg).")
@click.option("--json", "summary_path", type=click.Path(dir_okay=False),
              help="Also write a JSON summary (iterations, residual, fit).")
@device_option
def compensate(model_or_robot: str, trajectory: str, method: str, output: str, robot_path: str | None,
               frequency_hz: float | None, dual_loop_form: str, residual_model: str | None,
               max_iterations: int, tolerance: float, summary_path: str | None, device: str) -> None:
    """Compensate the DESIRED trajectory with MODEL_OR_ROBOT and write the command.

    MODEL_OR_ROBOT is a model checkpoint (.pt) for dual-loop and iterative, or a
    calibrated robot TOML (from `metro calibrate`) for calibrated,
    calibrated+residual and model-based iterative. Commands outside the stroke are
    refused; nothing is written on error.
    """
    from metro import models, workflows

    # the library names no options; say which one is missing or misplaced
    if Path(model_or_robot).suffix.lower() == ".toml" and robot_path is None:
        raise click.ClickException(f"{model_or_robot}: a calibrated robot needs the nominal robot (--robot)")
    if residual_model is not None and method != "calibrated+residual":
        raise click.ClickException("--residual-model is only used by --method calibrated+residual")
    config = models.CompensationConfig(frequency_hz=frequency_hz, dual_loop_form=dual_loop_form,
                                       max_iterations=max_iterations, tolerance=tolerance)
    device = checked_device(device)
    with Activity("compensate", f"{method} compensation"):
        result = workflows.compensate_files(model_or_robot, trajectory, method, output, robot_path=robot_path,
                                            residual_model=residual_model, config=config,
                                            summary_path=summary_path, device=device)
    from metro.core import POSE_COLUMNS

    worst = ", ".join(f"{name} {v:.2g}" for name, v in zip(POSE_COLUMNS, result.max_residual, strict=True))
    click.echo(f"{method} ({result.model_kind}): {len(result.time_s)} poses, {result.iterations} model "
               f"evaluations, {'converged' if result.converged else 'NOT converged'}: {result.reason}")
    if result.fit is not None:
        click.echo(f"fundamental {result.fit.frequency_hz:.6g} Hz, fit form {result.fit.form}")
    click.echo(f"max residual predicted error per DOF: {worst}")
    click.echo(f"wrote {output}")
