"""``metro pose``: derive a run's 6-DOF platform poses with uncertainty."""

from __future__ import annotations

import click

from ._defaults import LibraryDefault

_POSE = "metro.metrology:PoseOptions."

def _ids(value: str | None) -> list[str] | None:
    return None if value is None else [part.strip() for part in value.split(",") if part.strip()]


#: the pose options shared by ``metro pose`` and ``metro ingest --pose``
POSE_OPTIONS = (
    click.option("--base-targets", metavar="B1,B2,...",
                 help="Base target ids, counter-clockwise, the first on +x (default: the stored "
                      "layout)."),
    click.option("--platform-targets", metavar="P1,P2,...",
                 help="Platform target ids, counter-clockwise, the first on +x (default: the stored "
                      "layout)."),
    click.option("--frame-method", type=click.Choice(["circle", "rigid"]), default=None,
                 help="Target frames from circle fits (targets on a circle, the first on +x) or from a "
                      "rigid fit of the layout's nominal positions (any 3 or more non-collinear "
                      "targets). Default: circle when the layout's targets lie on circles, else rigid."),
    click.option("--uncertainty", type=click.Choice(["linear", "mc", "none"]), cls=LibraryDefault,
                 default_from=_POSE + "uncertainty",
                 help="First-order propagation, Monte Carlo (JCGM 101), or none."),
    click.option("--gate-k", type=float, cls=LibraryDefault, default_from=_POSE + "gate_k",
                 help="Flag frames with a target more than k sigma off its fitted circle (or layout "
                      "position)."),
    click.option("--mc-samples", type=int, cls=LibraryDefault, default_from=_POSE + "mc_samples",
                 help="Monte Carlo draws per frame."),
    click.option("--seed", type=int, cls=LibraryDefault, default_from=_POSE + "seed",
                 help="Seed of the Monte Carlo draws."),
    click.option("--align", cls=LibraryDefault, default_from=_POSE + "align",
                 metavar="shared-clock|xcorr|offset=S",
                 help="Clock alignment of measured and commanded poses for the errors."),
    click.option("--measured-only", is_flag=True,
                 help="Use only target samples the export marks as measured (QTM Type columns): gap-filled, "
                      "virtual and edited samples are left out and counted."),
)


def pose_options(command):
    """Apply :data:`POSE_OPTIONS` to a click command."""
    for option in reversed(POSE_OPTIONS):
        command = option(command)
    return command


def pose_run_options(base_targets: str | None, platform_targets: str | None, uncertainty: str, gate_k: float,
                     mc_samples: int, seed: int, align: str, frame_method: str | None = None,
                     measured_only: bool = False):
    """Return the :class:`metrology.PoseOptions` of the parsed options."""
    from metro import metrology

    base, platform = _ids(base_targets), _ids(platform_targets)
    return metrology.PoseOptions(base_ids=None if base is None else tuple(base),
                                 platform_ids=None if platform is None else tuple(platform),
                                 uncertainty=uncertainty, gate_k=gate_k, mc_samples=mc_samples, seed=seed,
                                 align=align, frame_method=frame_method, measured_only=measured_only)


def echo_pose_result(campaign: str, run: str, result, caught) -> None:
    """Print a pose result's summary, errors and warnings (``metro pose``, ``metro ingest --pose``)."""
    series = result.poses
    summary = series.summary()
    click.echo(f"{campaign}: run {run!r}: {summary['frames']} frames, {summary['valid']} valid; "
               f"uncertainty {summary['uncertainty_method']}")
    if summary["median_expanded_uncertainty"]:
        click.echo("median U (k=2): " + ", ".join(
            f"{name} {value:.4g}" for name, value in summary["median_expanded_uncertainty"].items()))
    if result.errors is not None:
        click.echo(f"errors: {int(result.errors.valid.sum())} frames matched to the commands "
                   f"({result.errors.alignment}, offset {result.errors.offset_s:.6g} s)")
    for line in (*series.warnings, *result.notes):
        click.echo(f"warning: {line}")
    for item in caught:
        click.echo(f"warning: {item.message}")
    if not summary["valid"]:
        raise click.ClickException(f"{campaign}: run {run!r}: none of the {summary['frames']} frames gave a "
                                   f"valid pose (stored, every frame flagged): check the target ids and "
                                   f"the layout")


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
    import warnings

    from metro import metrology, workflows

    if register:
        context = click.get_current_context()
        given = [f"--{name.replace('_', '-')}" for name in options if name != "align"
                 and context.get_parameter_source(name) != click.core.ParameterSource.DEFAULT]
        if robot is not None:
            given.append("--robot")
        if given:
            raise click.UsageError(f"{', '.join(given)}: not used with --register (only --align is)")
        from ._progress import Bar

        with Bar("register", 1, "fit") as bar:  # least squares over every frame: seconds on long runs
            result = workflows.register_run(campaign, run, align=options["align"])
            bar.update()
        echo_registration(result.registration)
        echo_pose_result(campaign, run, result.pose, [])
        return
    from ._progress import Activity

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
