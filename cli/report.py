"""``metro report``: the test report (certificate, summary, appendices) of a campaign as PDF and HTML."""

from __future__ import annotations

from pathlib import Path

import click

from ._dcc_options import check_sign, missing_line, sign_options
from ._progress import Bar


@click.command(epilog="Examples:\n\n\b\n  metro report campaign.h5 -o out/report\n"
                      "  metro report campaign.h5 -o out/report --spec spec.toml\n"
                      "  metro report campaign.h5 -o out/sine20 --runs sine_x_20 --format pdf")
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--runs", "runs", metavar="R1,R2,...",
              help="Runs to report [all]; one run gives a single-run report.")
@click.option("--spec", "spec", type=click.Path(exists=True, dir_okay=False),
              help="Specification TOML (limits such as AP_p_mm, RP_l_mm, AT_p_mm, RT_p_mm, optional "
                   "decision_rule = \"guarded\" or \"simple\") [the campaign's, else the robot's "
                   "[specification]].")
@click.option("--model", "model", type=click.Path(exists=True, dir_okay=False),
              help="Model checkpoint: add its predictions and training curves.")
@click.option("--calibration", "calibration", type=click.Path(exists=True, dir_okay=False),
              help="Calibration summary JSON (metro calibrate), if the campaign stores none.")
@click.option("--title", "title", default=None, help="Report title [Test report: <campaign>].")
@click.option("--format", "fmt", type=click.Choice(["html", "pdf", "both"]), default=None,
              help="Which files to write [both].")
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Output stem: writes OUT.html and/or OUT.pdf, and OUT.dcc.xml beside the PDF "
                   "(atomically); OUT.pdf or OUT.html writes that one only.")
@sign_options
def report(campaign: str, runs: str | None, spec: str | None, model: str | None, calibration: str | None,
           title: str | None, fmt: str | None, out: str, key: str | None, cert: str | None) -> None:
    """Write the test report of CAMPAIGN (PDF and HTML from one report model).

    Page 1 is a certificate: robot, instrument, conditions, method, every
    specified limit with the ISO 9283 value, U (k = 2) and the decision (pass,
    fail, not proven) or why it was not assessed, sign-off fields; DRAFT on
    every page until a reviewer is named (`metro annotate --reviewer`). Then the
    summary, method, uncertainty budget, error models (predictions, labelled),
    compensation (measured), calibration, and the appendices: details per run and
    provenance (input files with SHA-256). Set operator, instrument and conditions
    with `metro annotate`.

    Beside the PDF, OUT.dcc.xml: the Digital Calibration Certificate (PTB DCC
    3.2.0, XML, the PDF embedded), when the campaign states every field the DCC
    requires; otherwise one line names the missing fields and their `metro
    annotate` options.
    """
    from metro import reports

    names = None if runs is None else [r.strip() for r in runs.split(",") if r.strip()]
    if names is not None and not names:
        raise click.BadParameter("expected comma-separated run names", param_hint="--runs")
    check_sign(key, cert)
    formats = _formats(out, fmt)
    if key is not None and "pdf" not in formats:
        raise click.UsageError("--sign signs the DCC, which is written beside the PDF: "
                               "write the PDF too (--format pdf or both)")
    with Bar("report", 2, "step") as bar:
        built = reports.build_report(campaign, runs=names, model=model, title=title,
                                     calibration=calibration, spec=spec)
        bar.set(1, 2)
        written = reports.write_report(built, out, formats,
                                       progress=lambda done, total: bar.set(done + 1, total + 1),
                                       sign_key=key, sign_cert=cert)
    for path in written:
        click.echo(f"wrote {path}")
    if "pdf" in formats and built.dcc.missing:
        click.echo(missing_line(built.dcc.missing))
    click.echo(built.verdict)
    for section in built.sections:
        for block in section.blocks:
            if getattr(block, "style", "") == "warning" and section.key == "summary":
                click.echo(block.text)
    missing = [m for s in built.sections for m in s.missing]
    if missing:
        click.echo(f"{len(missing)} missing item(s) noted in the report, e.g.: {missing[0]}")


def _formats(out: str, fmt: str | None) -> tuple[str, ...]:
    """Return the formats to write: OUT's suffix decides (.html, .pdf), else --format; check targets.

    Without either, the formats are ``reports.ReportSettings.formats`` (the API's and a
    manifest's default too).
    """
    from metro import core, reports

    suffix = Path(out).suffix.lower()
    if suffix and fmt is not None and fmt != suffix[1:]:
        raise click.BadParameter(f"-o {out} names a {suffix[1:].upper()} file but --format is {fmt}; "
                                 f"give one of them (nothing was written)", param_hint="'--format'")
    if suffix:
        formats: tuple[str, ...] = (suffix[1:],)
    elif fmt is None:
        formats = reports.ReportSettings().formats
    else:
        formats = reports.FORMATS if fmt == "both" else (fmt,)
    stem = Path(out).with_suffix("") if suffix else Path(out)
    for name in formats:
        core.check_output(stem.with_suffix(f".{name}"), (f".{name}",), "metro report")
    return formats
