"""``metro pose``: derive a run's 6-DOF platform poses with uncertainty."""

from __future__ import annotations

import warnings

import click

from ._pose_options import echo_pose_result, pose_options, pose_run_options
from ._progress import Activity, Bar


def echo_registration(registration) -> None:
    """Print both registered transforms with their standard uncertainty, and the residual."""
    names = ("x", "y", "z", "alpha", "beta", "gamma")
    for label, values, sigma in (("instrument-to-base", registration.instrument2base,
                                  registration.instrument2base_sigma),
                                 ("body-to-platform", registration.body2platform,
                                  registration.body2platform_sigma)):
        parts = [f"{n} {v:.4f} ± {s:.2g} {'mm' if k < 3 else 'deg'}"
                 for k, (n, v, s) in enumerate(zip(names, values, sigma, strict=True))]
        click.echo(f"{label} (u, k = 1): " + ", ".join(parts))
    click.echo(f"registration residual over {registration.n_frames} frames: RMS "
               f"{registration.residual_rms_mm:.4f} mm, {registration.residual_rms_deg:.4f} deg; max "
               f"{registration.residual_max_mm:.4f} mm")


@click.command()
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--run", "run", required=True, help="Run to pose.")
@click.option("--robot", type=click.Path(exists=True, dir_okay=False),
              help="Robot TOML for the target-to-kinematic frames (default: the one stored).")
@click.option("--replace", is_flag=True, help="Derive the poses again when the run already has them.")
@click.option("--register", is_flag=True,
              help="The run holds instrument poses without a base body: estimate where the instrument "
                   "stands (instrument-to-base) and where the body sits on the platform from the whole "
                   "run against its commanded poses, and store the registered platform-to-base poses.")
@pose_options
def pose(campaign: str, run: str, robot: str | None, replace: bool, register: bool, **options) -> None:
    """Derive the platform's pose series of RUN from its targets, and its errors.

    Per frame: circle fits of the base and platform targets (or rigid fits of the
    layout's nominal positions, --frame-method rigid), their frames, and
    platform2base (mm, deg) with a 6x6 covariance and U (k = 2); frames with too
    few targets or a target beyond the residual gate are flagged. With commanded
    poses stored, the errors (measured - commanded) are computed too.

    \b
    Examples:
      metro pose campaign.h5 --run r1
      metro pose campaign.h5 --run r1 --frame-method rigid --uncertainty mc
      metro pose campaign.h5 --run qtm1 --measured-only --replace
    """
    from metro import metrology, workflows

    if register:
        context = click.get_current_context()
        given = [f"--{name.replace('_', '-')}" for name in options if name != "align"
                 and context.get_parameter_source(name) != click.core.ParameterSource.DEFAULT]
        if robot is not None:
            given.append("--robot")
        if given:
            raise click.UsageError(f"{', '.join(given)}: not used with --register (only --align is)")

        with Bar("register", 1, "fit") as bar:  # least squares over every frame: seconds on long runs
            result = workflows.register_run(campaign, run, align=options["align"])
            bar.update()
        echo_registration(result.registration)
        echo_pose_result(campaign, run, result.pose, [])
        return

    chosen = pose_run_options(**options)
    with warnings.catch_warnings(record=True) as caught, Activity("pose", f"deriving the poses of run {run}"):
        warnings.simplefilter("always", metrology.AlignmentWarning)
        try:
            result = workflows.pose_run(campaign, run, base_ids=chosen.base_ids,
                                        platform_ids=chosen.platform_ids, uncertainty=chosen.uncertainty,
                                        robot=robot, gate_k=chosen.gate_k, mc_samples=chosen.mc_samples,
                                        seed=chosen.seed, align=chosen.align,
                                        frame_method=chosen.frame_method, replace=replace,
                                        measured_only=chosen.measured_only)
        except workflows.PosesExistError as exc:
            raise click.ClickException(f"{exc} (use --replace to derive them again)") from None
    echo_pose_result(campaign, run, result, caught)
