"""``metro campaign``: run, validate and inspect measurement campaigns (manifest TOML)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ._progress import Reporter


@click.group()
def campaign() -> None:
    """Process whole measurement campaigns described by a manifest TOML.

    The manifest (docs/campaigns.md) names the robot, target layout, instrument,
    runs (export files, commanded trajectory, role train/test/compensate) and the
    processing plan.  `metro campaign run` does ingest, pose, train, evaluate,
    compensate and report in one go, resumably.
    """


@campaign.command("run", epilog="Examples:\n\n\b\n"
                  "  metro campaign run lab_campaign.toml\n"
                  "  metro campaign run lab_campaign.toml --out out/lab --jobs 2\n"
                  "  metro campaign run lab_campaign.toml --executor dask --scheduler tcp://head:8786")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Output folder  [default: out/<campaign name>]")
@click.option("--jobs", "-j", type=int, default=None,
              help="Worker processes for the per-run steps  [default: number of cores]")
@click.option("--force", is_flag=True, help="Redo every step, even those that are up to date.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="Where per-run steps run: a local process pool, or a Dask cluster.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Dask scheduler address (tcp://host:8786), with --executor dask.")
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Show progress per step on stderr (a bar on a terminal, a line every few seconds "
                   "in a log).")
def run(manifest: str, out_dir: str | None, jobs: int | None, force: bool, executor: str,
        scheduler: str | None, progress: bool) -> None:
    """Run (or resume) the campaign MANIFEST into one campaign HDF5 and a reports folder.

    Each step records the hashes of its inputs: a rerun skips what is up to date, and
    a killed run completes when rerun.  A run that fails (corrupt file, missing
    targets) fails alone; the summary names it and the exit status is 1.
    """
    from metro import batch

    pool = batch.make_executor(executor, jobs=jobs, scheduler=scheduler)
    try:
        result = batch.run_campaign(manifest, out_dir, executor=pool, force=force,
                                    progress=Reporter(progress))
    except batch.CampaignInterrupted as exc:  # Ctrl-C: one line saying what is kept, exit 130
        click.echo(f"interrupted {exc}; rerun `metro campaign run` to resume", err=True)
        raise click.exceptions.Exit(130) from None
    click.echo(batch.format_summary(result))
    _echo_outputs(result)
    if not result.ok:
        click.get_current_context().exit(1)


def _echo_outputs(result) -> None:
    click.echo("")
    click.echo(f"Outputs in {result.out_dir}:")
    if result.campaign_path is not None:
        click.echo(f"  campaign HDF5  {result.campaign_path}")
    if result.calibrated_path is not None:
        click.echo(f"  calibrated     {result.calibrated_path}")
    if result.model_path is not None:
        click.echo(f"  model          {result.model_path}")
    for path in result.compensated:
        click.echo(f"  compensated    {path}")
    for path in result.refined:
        click.echo(f"  refined        {path}")
    for path in result.reports:
        click.echo(f"  report         {path}")
    click.echo(f"  summary        {result.out_dir / 'summary.json'}")


@campaign.command(epilog="Example:\n\n\b\n  metro campaign validate lab_campaign.toml")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False))
def validate(manifest: str) -> None:
    """Check a manifest: keys, values and referenced files."""
    from metro import batch
    from metro.batch._checks import check_bodies, check_plan

    loaded = batch.Manifest.from_toml(manifest)
    check_plan(loaded)  # the model and compensation libraries judge the plan as a run would
    check_bodies(loaded)  # the instrument bodies named by runs are in their exports
    click.echo(f"campaign {loaded.campaign.name!r}: {len(loaded.runs)} run(s)")
    for run in loaded.runs:
        roles = ",".join(run.roles) or "-"
        click.echo(f"  {run.name:<20} {roles:<16} {len(run.files)} file(s)"
                   f"{'  commands' if run.commands else ''}{'  truth' if run.truth else ''}")
    click.echo(f"plan: {', '.join(loaded.plan.steps)}")
    missing = loaded.missing_files()
    for problem in missing:
        click.echo(f"missing file: {problem}", err=True)
    if missing:
        raise click.ClickException(f"{len(missing)} referenced file(s) missing (first: {missing[0]})")
    click.echo("manifest OK")


@campaign.command(epilog="Example:\n\n\b\n  metro campaign status out/lab")
@click.argument("out_dir", type=click.Path(exists=True, file_okay=False))
def status(out_dir: str) -> None:
    """Show the last summary of a campaign output folder (written by `metro campaign run`)."""
    from metro import batch

    summary = Path(out_dir) / "summary.json"
    if not summary.exists():
        raise click.ClickException(f"{summary}: no summary yet (run `metro campaign run` first)")
    try:
        result = batch.CampaignResult.from_dict(json.loads(summary.read_text(encoding="utf-8")))
    except (ValueError, KeyError, TypeError) as exc:
        raise click.ClickException(f"{summary}: unreadable summary ({exc})") from None
    click.echo(batch.format_summary(result))
    _echo_outputs(result)


def _bar(desc: str, unit: str):
    from ._progress import Bar

    return Bar(desc, 0, unit, True)


@campaign.command(epilog="Examples:\n\n\b\n  metro campaign check campaign.h5\n"
                  "  metro campaign check out/lab/campaign.h5")
@click.argument("campaign_file", metavar="CAMPAIGN", type=click.Path(exists=True, dir_okay=False))
def check(campaign_file: str) -> None:
    """Verify every run file of CAMPAIGN against the SHA-256 its index recorded.

    Each mismatch is one line naming the run and the file; the exit status is 1 when
    any file differs or is missing. A single-file campaign (no hashes recorded) has
    every dataset read instead.
    """
    from metro import workflows

    with _bar("check", "file") as bar:  # a MetroError becomes one line in cli.main
        result = workflows.check_campaign(campaign_file,
                                          lambda done, total, _what: bar.set(done, total))
    for problem in result.problems:
        click.echo(f"{result.campaign}: {problem}", err=True)
    for path in result.leftovers:
        click.echo(f"{result.campaign}: {path}: left by an interrupted write (no index names it; removed at "
                   "the next write of its run)", err=True)
    if result.schema_version == 1:
        click.echo(f"{result.campaign}: single-file campaign, {result.runs} run(s): every dataset read; no "
                   "hashes recorded in this layout")
    else:
        click.echo(f"{result.campaign}: {result.runs} run(s), {result.files} file(s) checked, "
                   f"{len(result.problems)} mismatch(es)")
    if not result.ok:
        raise click.ClickException(f"{len(result.problems)} run file(s) differ from what the index recorded")


@campaign.command(epilog="Examples:\n\n\b\n  metro campaign pack campaign.h5 campaign_archive.h5\n"
                  "  metro campaign pack out/lab/campaign.h5 lab_2026-12.h5")
@click.argument("campaign_file", metavar="CAMPAIGN", type=click.Path(exists=True, dir_okay=False))
@click.argument("out", metavar="OUT.h5", type=click.Path(dir_okay=False))
def pack(campaign_file: str, out: str) -> None:
    """Write CAMPAIGN as one self-contained HDF5 file OUT.h5, for archiving or sending.

    OUT.h5 holds every run's datasets (no run folder beside it) and is read by metro
    and by plain h5py; `metro campaign upgrade` turns it back into a campaign to add to.
    """
    from pathlib import Path

    from metro import workflows

    if Path(out).exists():
        raise click.ClickException(f"{out}: already exists; nothing was written (name a new file)")
    with _bar("pack", "object") as bar:  # a MetroError becomes one line in cli.main
        result = workflows.pack_campaign(campaign_file, out,
                                         lambda done, total, _what: bar.set(done, total))
    click.echo(f"{result.out}: {result.runs} run(s) in one file, {result.size_bytes / 1e6:.1f} MB")


@campaign.command(epilog="Examples:\n\n\b\n  metro campaign upgrade campaign.h5\n"
                  "  metro campaign upgrade archive/lab_2025.h5")
@click.argument("campaign_file", metavar="CAMPAIGN", type=click.Path(exists=True, dir_okay=False))
def upgrade(campaign_file: str) -> None:
    """Convert a single-file CAMPAIGN (schema_version 1) into the index layout, in place.

    The run files are written to CAMPAIGN.d/ and the new index is compared with the
    original, object by object, before it replaces it. Refused while another process
    writes the campaign.
    """
    from metro import workflows

    with _bar("upgrade", "file") as bar:  # a MetroError becomes one line in cli.main
        result = workflows.upgrade_campaign(campaign_file,
                                            lambda done, total, _what: bar.set(done, total))
    click.echo(f"{result.campaign}: {result.runs} run(s) in {result.files} run file(s); "
               f"{result.objects_compared} object(s) compared with the original: equal")
