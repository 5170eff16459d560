"""Options and output shared by ``metro pose`` and ``metro ingest --pose`` (no command here)."""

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
