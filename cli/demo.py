"""``metro demo``: run the whole pipeline on the shipped sample campaign."""

from __future__ import annotations

import click

from ._progress import Reporter


@click.command(epilog="Examples:\n\n\b\n  metro demo\n  metro demo --out lab-demo --jobs 1")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="out/demo",
              show_default=True, help="Output folder.")
@click.option("--jobs", "-j", type=int, default=None,
              help="Worker processes for the per-run steps  [default: number of cores]")
@click.option("--force", is_flag=True, help="Redo every step, even those that are up to date.")
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Show a progress bar per step on stderr.")
def demo(out_dir: str, jobs: int | None, force: bool, progress: bool) -> None:
    """Run the sample campaign (sample_data/campaign) end to end and say where to look.

    Ingests the simulated exports (mixed formats), derives poses, trains the error
    model on the 10/30/50 mm runs, evaluates it on 20/40/60 mm, compensates the test
    trajectories and writes the campaign HDF5, model, and HTML and PDF reports.
    """
    from metro import batch

    try:
        outcome = batch.run_demo(out_dir, jobs=jobs, force=force, progress=Reporter(progress))
    except batch.CampaignInterrupted as exc:  # Ctrl-C: one line saying what is kept, exit 130
        click.echo(f"interrupted {exc}; rerun `metro demo` to resume", err=True)
        raise click.exceptions.Exit(130) from None
    result = outcome.campaign
    click.echo(batch.format_summary(result))
    click.echo("")
    click.echo(f"metro demo finished in {outcome.wall_s:.1f} s. Where to look:")
    for label, path in _where(result):
        click.echo(f"  {label:<22} {path}")
    if not result.ok:
        click.get_current_context().exit(1)


def _where(result) -> list[tuple[str, object]]:
    rows = []
    for path in result.reports:
        dcc = path.name.endswith(".dcc.xml")
        rows.append(("certificate (DCC xml)" if dcc else f"report ({path.suffix.lstrip('.')})", path))
    if result.campaign_path is not None:
        rows.append(("campaign HDF5", result.campaign_path))
    if result.calibrated_path is not None:
        rows.append(("calibrated robot", result.calibrated_path))
    if result.model_path is not None:
        rows.append(("error model", result.model_path))
    if result.compensated:
        rows.append((f"compensated ({len(result.compensated)})", result.compensated[0].parent))
    if result.refined:
        rows.append(("next refined command", result.refined[-1]))
    rows.append(("summary", result.out_dir / "summary.json"))
    return rows
