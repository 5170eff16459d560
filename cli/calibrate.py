"""``metro calibrate``: identify the 42 geometric parameters from campaign runs."""

from __future__ import annotations

from pathlib import Path

import click

from ._progress import Activity


@click.command(epilog="Examples:\n\n\b\n"
                      "  metro calibrate lab.h5 --runs sine_x_10,sine_x_30,circle_xy_50 \\\n"
                      "      --robot robot.toml -o calibrated.toml\n"
                      "  metro calibrate lab.h5 --runs sine_x_10,sine_x_30 --robot robot.toml \\\n"
                      "      -o calibrated.toml --validate-runs sine_x_20 --json calibration.json\n"
                      "  metro calibrate lab.h5 --runs smr_grid --robot robot.toml -o calibrated.toml \\\n"
                      "      --positions")
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--runs", required=True, metavar="R1,R2,...", help="Runs used for the identification.")
@click.option("--robot", "robot_path", required=True, type=click.Path(exists=True, dir_okay=False),
              help="Nominal robot TOML (the controller's model).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Calibrated robot TOML to write (identified joints + length_offset_mm).")
@click.option("--json", "summary_path", type=click.Path(dir_okay=False),
              help="JSON summary: parameters, uncertainties, identifiability, validation.")
@click.option("--validate-runs", metavar="R3,...", help="Held-out runs: pose error before/after.")
@click.option("--suggest", type=int, default=0, show_default=True,
              help="Suggest N extra poses that best improve the conditioning (D-optimal).")
@click.option("--rcond", type=float, default=1e-6, show_default=True,
              help="Relative singular-value threshold of the rank decision.")
@click.option("--leg-sigma-mm", type=float, default=0.0, show_default=True,
              help="Actuator noise (standard uncertainty) added to the propagated pose covariance.")
@click.option("--typical-error-mm", type=float, default=2.0, show_default=True,
              help="Typical size of the robot's geometric errors (joint positions, leg zeros): a "
                   "parameter is estimated only where that lowers the expected error over the "
                   "workspace; the others stay at nominal.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the suggestion candidates.")
@click.option("--positions", is_flag=True,
              help="Calibrate from the measured positions of each run's single target (a 3-DoF laser "
                   "tracker's SMR, in the robot base frame) instead of poses; the SMR's offset on the "
                   "platform is identified too.")
@click.option("--store/--no-store", default=True, show_default=True,
              help="Also store the result in CAMPAIGN under /calibration/NAME (read by metro report).")
@click.option("--name", help="Group name under /calibration [default: the output file's stem].")
@click.option("--allow-unconverged", is_flag=True,
              help="Write (and store) the result even when the fit did not converge.")
def calibrate(campaign: str, runs: str, robot_path: str, output: str, summary_path: str | None,
              validate_runs: str | None, suggest: int, rcond: float, leg_sigma_mm: float,
              typical_error_mm: float, seed: int, positions: bool, store: bool, name: str | None,
              allow_unconverged: bool) -> None:
    """Calibrate ROBOT from measured poses and commanded leg lengths in CAMPAIGN.

    Levenberg-Marquardt on the IK residuals of the runs' valid frames, weighted by
    the pose covariances; reports rank, condition number, the non-identifiable
    parameter combinations and the parameters' standard uncertainties.  Parameters
    the runs cannot identify, or whose estimate would make the workspace worse,
    stay at their nominal values (one line names them); it fails only when nothing
    can be identified.
    """
    from metro import kinematics, workflows

    if name is not None and (not name or "/" in name):
        raise click.ClickException(f"--name: expected a group name without '/', got {name!r}")
    if not typical_error_mm > 0.0:
        raise click.ClickException(f"--typical-error-mm: expected a value > 0, got {typical_error_mm:g}")
    try:
        config = kinematics.CalibrationConfig(rcond=rcond, leg_sigma_mm=leg_sigma_mm,
                                              typical_error_mm=typical_error_mm)
    except kinematics.CalibrationError as exc:
        raise click.ClickException(str(exc)) from None
    held = workflows.parse_run_list(validate_runs, "--validate-runs") if validate_runs else []
    with Activity("calibrate", "identifying the geometric parameters"):
        outcome = workflows.calibrate_campaign(campaign, workflows.parse_run_list(runs, "--runs"), robot_path,
                                               validate_runs=held, config=config, suggest=suggest, seed=seed,
                                               positions=positions)
    result = outcome.result
    ident = result.identifiability
    what = "poses" if result.measurement == "pose" else "positions of one point"
    click.echo(f"{result.n_poses} {what} from {len(outcome.runs)} run(s), "
               f"{'covariance-weighted' if result.weighted else 'unweighted'}; {result.reason} "
               f"after {result.iterations} evaluations")
    n_params = len(result.parameter_names)
    residual = "leg" if result.measurement == "pose" else "position"
    click.echo(f"rank {ident.rank}/{n_params}, {ident.n_estimated} parameters estimated (condition number "
               f"{ident.subset_condition_number:.3g}); RMS {residual} residual "
               f"{result.rms_residual_before_mm:.4g} -> {result.rms_residual_after_mm:.4g} mm, "
               f"chi2/dof {result.chi2_reduced:.3g}")
    if result.measurement == "position":
        click.echo(f"positions only: {ident.gauge}")
    if ident.statement():
        click.echo(ident.statement())
    if result.smr_offset_mm is not None:
        smr = ", ".join(f"{v:.4g}" for v in result.smr_offset_mm)
        click.echo(f"SMR offset (platform frame, in the frame the fixed parameters define): ({smr}) mm")
    if outcome.validation is not None:
        val = outcome.validation
        click.echo(f"validation on {', '.join(outcome.validation_runs)} ({val.n_poses} poses): position "
                   f"MAE {val.before.position_mae_mm:.4g} -> {val.after.position_mae_mm:.4g} mm")
    if outcome.suggestion is not None:
        s = outcome.suggestion
        click.echo(f"{len(s.poses)} suggested poses: smallest singular value {s.min_singular_before:.3g} "
                   f"-> {s.min_singular_after:.3g} (in the JSON summary)")
    if not result.converged and not allow_unconverged:
        raise click.ClickException(f"calibration did NOT converge ({result.reason} after {result.iterations} "
                                   f"evaluations); nothing written (--allow-unconverged keeps the result)")
    outcome.write(output, summary_path)
    click.echo(f"wrote {output}" + (f" and {summary_path}" if summary_path else ""))
    if store:
        group = outcome.store(campaign, name or Path(output).stem)
        click.echo(f"stored {group} in {campaign}")
    if not result.converged:
        click.echo(f"warning: calibration did NOT converge ({result.reason} after {result.iterations} "
                   f"evaluations); the result was kept as asked")
