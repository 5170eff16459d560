"""``metro dcc`` and ``metro dcc-check``: the Digital Calibration Certificate (PTB DCC 3.2.0, XML)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import click

from ._dcc_options import check_sign, missing_line, sign_options
from ._progress import Bar


@click.command(epilog="Examples:\n\n\b\n  metro dcc campaign.h5 -o out/report.dcc.xml\n"
                      "  metro dcc campaign.h5 -o out/report.dcc.xml --spec spec.toml\n"
                      "  metro dcc campaign.h5 -o out/signed.dcc.xml --sign lab-key.pem --cert lab-cert.pem")
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--runs", "runs", metavar="R1,R2,...", help="Runs to certify [all].")
@click.option("--spec", "spec", type=click.Path(exists=True, dir_okay=False),
              help="Specification TOML [the campaign's, else the robot's [specification]].")
@click.option("--calibration", "calibration", type=click.Path(exists=True, dir_okay=False),
              help="Calibration summary JSON (metro calibrate), if the campaign stores none.")
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False),
              help="The DCC file to write (atomically).")
@sign_options
def dcc(campaign: str, runs: str | None, spec: str | None, calibration: str | None, out: str,
        key: str | None, cert: str | None) -> None:
    """Write the Digital Calibration Certificate of CAMPAIGN alone (PTB DCC 3.2.0, XML).

    The same report model as `metro report`: the certificate's item, laboratory,
    people, instrument, conditions, the ISO 9283 characteristics with U (k = 2),
    limits and conformity, and the PDF report embedded. Validated against the DCC
    schema before it is written. A field the schema requires and the campaign does
    not state is named with its `metro annotate` option, and nothing is written.
    """
    from metro import reports

    check_sign(key, cert)
    names = None if runs is None else [r.strip() for r in runs.split(",") if r.strip()]
    if names is not None and not names:
        raise click.BadParameter("expected comma-separated run names", param_hint="--runs")
    with Bar("dcc", 3, "step") as bar:
        built = reports.build_report(campaign, runs=names, calibration=calibration, spec=spec)
        if built.dcc.missing:
            raise click.ClickException(missing_line(built.dcc.missing))
        bar.set(1, 3)
        with tempfile.TemporaryDirectory(prefix="metro-dcc-") as folder:
            pdf = Path(folder) / (Path(out).name.split(".")[0] + ".pdf")
            reports.render_pdf(built, pdf)
            bar.set(2, 3)
            written = reports.write_dcc(built, out, pdf, key, cert)
        bar.set(3, 3)
    click.echo(f"wrote {written}")
    click.echo(built.verdict)


def _results_table(reading) -> list[str]:
    """Return the results as aligned text lines: result, quantity, value, U (k), limit, conformity, n."""
    from metro.reports import format_dsi_unit

    header = ("result", "quantity", "value", "unit", "U (k)", "limit", "conformity", "n")
    rows: list[tuple[str, ...]] = [header]
    section = ""
    for r in reading.rows:
        if r.section != section and any(x.section != r.section for x in reading.rows):
            section = r.section
            rows.append((f"[{section}]", "", "", "", "", "", "", ""))
        if r.ref_type == "metro_cycles" and len(rows) > 1 and rows[-1][0] == r.result:
            rows[-1] = (*rows[-1][:-1], r.value)  # metro's cycles n of the result above
            continue
        u = f"{r.expanded_u} (k = {r.coverage_factor})" if r.expanded_u else "—"
        name = r.name if r.name != r.result else (r.label or "value")
        rows.append((r.result, name, r.value, format_dsi_unit(r.unit), u, r.limit or "—",
                     r.conformity or "—", "—"))
    table = [row for row in rows if not row[0].startswith("[") or any(row[1:])]
    widths = [min(max(len(row[i]) for row in table), 48) for i in range(len(header))]
    return [row[0] if row[0].startswith("[") and not any(row[1:]) else
            "  ".join(cell[:48].ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
            for row in rows]


@click.command("dcc-check", epilog="Examples:\n\n\b\n  metro dcc-check out/demo/reports/campaign.dcc.xml\n"
                                   "  metro dcc-check signed.dcc.xml --cert lab-cert.pem")
@click.argument("file", type=click.Path(exists=True, dir_okay=False))
@click.option("--cert", "cert", type=click.Path(exists=True, dir_okay=False), metavar="CERT.pem",
              help="Verify the signature against this X.509 certificate (PEM) [the one in the file].")
def dcc_check(file: str, cert: str | None) -> None:
    """Check a DCC against the DCC 3.2.0 schema and print its results.

    Any DCC, also one written by others: its schema version, whether it is valid
    (offline, against the schema metro ships), a signature's verification, and
    every measured quantity of its results (value, unit, U with k, limit and
    conformity). Exit status 1 when it is not a valid DCC 3.2.0 or a signature
    does not verify.
    """
    from metro import reports

    reading = reports.read_dcc(file, cert=cert)
    version = reading.schema_version or "not declared"
    if reading.schema_version == reports.DCC_SCHEMA_VERSION:
        state = "valid" if not reading.errors else f"NOT valid ({len(reading.errors)} problem(s))"
        click.echo(f"{file}: DCC schema {version}: {state}")
    else:
        click.echo(f"{file}: DCC schema {version}; metro holds the {reports.DCC_SCHEMA_VERSION} schema only: "
                   f"against it, {len(reading.errors)} problem(s)")
    for error in reading.errors[:5]:
        click.echo(f"  {error}")
    click.echo(f"certificate: {reading.identifier or 'no unique identifier'}")
    if reading.signature:
        who = f" (signer {reading.signer}" + ("" if cert else "; certificate taken from the file") + ")"
        click.echo(f"signature: {reading.signature}{who if reading.signer else ''}")
    else:
        click.echo("signature: none")
    if reading.document_name:
        click.echo(f"document: {reading.document_name} ({len(reading.document)} bytes)")
    lines = _results_table(reading)
    count = sum(not line.startswith("[") for line in lines) - 1
    click.echo(f"{count} measured quantit{'y' if count == 1 else 'ies'} "
               "(U: expanded uncertainty, k its coverage factor):")
    for line in lines:
        click.echo(f"  {line}")
    if not reading.valid:
        click.get_current_context().exit(1)
