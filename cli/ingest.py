"""``metro ingest``: read photogrammetry target exports into a campaign run."""

from __future__ import annotations

import warnings
from pathlib import Path

import click

from ._defaults import LibraryDefault
from ._pose_options import echo_pose_result, pose_options, pose_run_options
from ._progress import Activity

_FORMATS = ("points", "points-per-epoch", "qualisys-tsv", "qualisys-6d-tsv", "optitrack-csv", "tracker-csv",
            "vicon-csv", "c3d", "trc")
_READ = "metro.workflows:ReadOptions."


@click.command()
@click.argument("inputs", metavar="FILE_OR_DIR...", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--output", "campaign", required=True, type=click.Path(dir_okay=False),
              help="Campaign HDF5 file (created when missing).")
@click.option("--run", "run", required=True, help="Run name inside the campaign.")
@click.option("--format", "format_", type=click.Choice(_FORMATS), cls=LibraryDefault,
              default_from=_READ + "format", show_default=False,
              help="Export format (default: detected from the file).")
@click.option("--units", cls=LibraryDefault, default_from=_READ + "units", show_default=False,
              help="Length unit of the coordinates when the file does not say (mm, m, cm, um or µm).")
@click.option("--columns", metavar="MAP", cls=LibraryDefault, default_from=_READ + "columns",
              show_default=False, help="Column names, e.g. frame=Epoch,time=T,id=Name,x=X,y=Y,z=Z.")
@click.option("--rate-hz", type=float, cls=LibraryDefault, default_from=_READ + "rate_hz", show_default=False,
              help="Frame rate for exports without a time column.")
@click.option("--commands", type=click.Path(dir_okay=False),
              help="Commanded trajectory CSV (time_s,x_mm,...,gamma_deg).")
@click.option("--truth", type=click.Path(dir_okay=False),
              help="Ground-truth pose CSV of a simulated run (stored in /runs/<run>/truth).")
@click.option("--layout", type=click.Path(dir_okay=False),
              help="Target layout TOML (base and platform ids; stored with the run).")
@click.option("--robot", type=click.Path(dir_okay=False),
              help="Robot description TOML (target-to-kinematic frames; stored with the run).")
@click.option("--instrument", type=click.Choice(["standard", "bound"]), cls=LibraryDefault,
              default_from="metro.metrology:InstrumentModel.kind",
              help="Read the instrument figure (5 um + 10 um/m) as a standard uncertainty or as a "
                   "rectangular bound (/sqrt 3); recorded when the campaign is created.")
@click.option("--target-id", metavar="NAME", cls=LibraryDefault, default_from=_READ + "target_id",
              show_default=False,
              help="Name of the one target of a single-target tracker log (its rows carry no id).")
@click.option("--platform-body", metavar="NAME",
              help="Store the instrument's pose of this rigid body / 6-DoF probe as the run's measured "
                   "poses (QTM 6D TSV, Motive CSV, tracker CSV).")
@click.option("--base-body", metavar="NAME",
              help="Rigid body fixed to the base: the poses are then platform-to-base, else "
                   "platform-to-instrument.")
@click.option("--replace", is_flag=True, help="Replace an existing run of that name.")
@click.option("--accept-truncated", is_flag=True, cls=LibraryDefault,
              default_from=_READ + "accept_truncated", show_default=False,
              help="Read an export that holds fewer frames than its header declares (a cut file); the cut "
                   "is recorded with the run and shown by `metro info` and on the certificate.")
@click.option("--pose", "with_pose", is_flag=True,
              help="Also derive the poses (and errors) in the same step, as `metro pose` would, with the "
                   "options below; the campaign is written once.")
@pose_options
def ingest(inputs: tuple[str, ...], campaign: str, run: str, format_: str | None, units: str | None,
           columns: str | None, rate_hz: float | None, commands: str | None, truth: str | None,
           layout: str | None, robot: str | None, instrument: str, target_id: str | None,
           platform_body: str | None, base_body: str | None, replace: bool, accept_truncated: bool,
           with_pose: bool, **options) -> None:
    """Read target exports FILE_OR_DIR... into run RUN of a campaign file.

    Formats: point lists (any delimiter, decimal comma, vendor headers), a directory
    of per-epoch point files, Qualisys TSV, OptiTrack Motive CSV (labelled markers),
    laser-tracker CSV (one point per row), Vicon CSV, C3D, TRC. A file shorter than its
    header declares is refused unless --accept-truncated. Several C3D files are the parts of one
    capture (one rate and label set, frames that continue): they are stored as one run
    in frame order. Errors name the file,
    line and column; the campaign is only changed when everything was read. With
    --pose, the poses are derived and stored in the same write. With --platform-body,
    the instrument's own pose of that body (6-DoF probe, rigid body) is stored as the
    run's poses, with its uncertainties where the export gives them.

    \b
    Examples:
      metro ingest take.csv -o lab.h5 --run sine10 --platform-body Platform --base-body Base \\
          --commands sine10_commands.csv
      metro ingest probe_log.csv -o lab.h5 --run cubes --platform-body probe --target-id probe
      metro ingest take_part1.c3d take_part2.c3d -o lab.h5 --run long_take
      metro ingest cut_take.trc -o lab.h5 --run cut --accept-truncated
    """
    from metro import metrology, workflows

    for item in inputs:
        folder = Path(item)
        if folder.is_dir() and (folder / "simulation.json").is_file():
            exports = sorted(p.name for p in folder.glob("targets*"))
            raise click.ClickException(
                f"{item}: a `metro simulate` output folder, not one export: ingest one of its target "
                f"exports ({', '.join(exports)}), e.g. {folder / 'targets_points.csv'} --commands "
                f"{folder / 'commands.csv'} --layout {folder / 'layout.toml'}")
    context = click.get_current_context()
    if not with_pose:
        given = [f"--{name.replace('_', '-')}" for name in options
                 if context.get_parameter_source(name) != click.core.ParameterSource.DEFAULT]
        if given:
            raise click.UsageError(f"{', '.join(given)}: pose option(s) apply with --pose only")
    if base_body is not None and platform_body is None:
        raise click.UsageError("--base-body applies with --platform-body only")
    if platform_body is not None and with_pose:
        raise click.UsageError("--pose derives poses from targets; --platform-body stores the instrument's "
                               "poses: give one of them")
    chosen = pose_run_options(**options) if with_pose else None
    bodies = None if platform_body is None else workflows.BodyOptions(platform_body, base_body)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", metrology.AlignmentWarning)
        what = f"reading {len(inputs)} file(s)" + (" and deriving the poses" if chosen is not None else "")
        try:
            with Activity("ingest", what):
                result = workflows.ingest_run(
                    campaign, list(inputs), run,
                    reading=workflows.ReadOptions(format=format_, units=units, columns=columns,
                                                  rate_hz=rate_hz, target_id=target_id,
                                                  accept_truncated=accept_truncated),
                    files=workflows.RunFiles(commands=commands, truth=truth, layout=layout, robot=robot),
                    instrument=metrology.InstrumentModel(kind=instrument), replace=replace,
                    pose=chosen, bodies=bodies)
        except workflows.RunExistsError as exc:
            raise click.ClickException(f"{exc} (use --replace to overwrite it)") from None
        except metrology.TruncatedFileError as exc:
            raise click.ClickException(f"{exc.reason} (use --accept-truncated to read the "
                                       f"{exc.found} frame(s) it holds)") from None
    if bodies is not None:
        kind = result.pose.poses.parameters["pose_kind"]
        click.echo(f"{result.campaign}: run {result.run!r}: {result.n_frames} frames of body "
                   f"{platform_body!r} ({result.format}) as {kind} poses; stored {', '.join(result.parts)}")
        echo_pose_result(campaign, run, result.pose, caught)
        return
    click.echo(f"{result.campaign}: run {result.run!r}: {result.n_rows} target rows, {result.n_frames} "
               f"frames, {result.n_targets} targets ({result.format}); stored {', '.join(result.parts)}")
    for warning in result.warnings:
        click.echo(f"warning: {warning}")
    if result.pose is not None:
        echo_pose_result(campaign, run, result.pose, caught)
