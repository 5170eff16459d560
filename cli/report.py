"""``metro report``: HTML and PDF error reports of a campaign."""

from __future__ import annotations

import click


@click.command()
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--runs", "runs", metavar="R1,R2,...",
              help="Runs to report [all]; one run gives a single-run report.")
@click.option("--model", "model", type=click.Path(exists=True, dir_okay=False),
              help="Model checkpoint: add its predictions and training curves.")
@click.option("--calibration", "calibration", type=click.Path(exists=True, dir_okay=False),
              help="Calibration summary JSON (metro calibrate), if the campaign stores none.")
@click.option("--title", "title", help="Report title [Error report: <campaign>].")
@click.option("--format", "fmt", type=click.Choice(["html", "pdf", "both"]), default="both",
              show_default=True, help="Which files to write.")
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Output stem: writes OUT.html and/or OUT.pdf (atomically).")
def report(campaign: str, runs: str | None, model: str | None, calibration: str | None,
           title: str | None, fmt: str, out: str) -> None:
    """Write the error report of CAMPAIGN (HTML and PDF from one report model).

    Sections: header (metadata, input files with SHA-256), summary and verdict,
    trajectories, pose errors (time series, spectrum, histogram), ISO 9283 path
    accuracy AT and repeatability RT, measurement uncertainty (U, k = 2), error
    models, compensation and calibration. A section whose data the campaign lacks
    says what is missing.
    """
    import reports

    names = None if runs is None else [r.strip() for r in runs.split(",") if r.strip()]
    if names is not None and not names:
        raise click.BadParameter("expected comma-separated run names", param_hint="--runs")
    built = reports.build_report(campaign, runs=names, model=model, title=title, calibration=calibration)
    formats = reports.FORMATS if fmt == "both" else (fmt,)
    for path in reports.write_report(built, out, formats):
        click.echo(f"wrote {path}")
    click.echo(built.verdict)
    missing = [m for s in built.sections for m in s.missing]
    if missing:
        click.echo(f"{len(missing)} missing item(s) noted in the report, e.g.: {missing[0]}")
