"""``metro annotate``: set the certificate metadata of a campaign."""

from __future__ import annotations

import json

import click

# old option -> the option it became (still accepted, hidden from --help)
_RENAMED = {
    "certificate": "instrument_certificate",
    "certificate_date": "instrument_certificate_date",
    "report_number": "certificate_number",
}


@click.command(
    epilog='Examples:\n\n\b\n  metro annotate campaign.h5 --operator "A. Tester" --lab "Metrology lab" \\\n'
    '      --instrument "Leica AT960" --instrument-serial 123456 \\\n'
    "      --instrument-certificate DAkkS-0815 --instrument-certificate-date 2026-03-01 \\\n"
    "      --temperature-c 20.1 --pressure-hpa 1013 --humidity-pct 45 --spec spec.toml\n"
    '  metro annotate campaign.h5 --certificate-number C-2026-17 --measurement-date 2026-03-02 \\\n'
    '      --payload-kg 25 --velocity "50 % of rated" --cycles 10 --warm-up "30 min"'
)
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--operator", help="Who measured.")
@click.option("--reviewer", help="Who reviews and signs the certificate (until set, every page says DRAFT).")
@click.option("--lab", help="Laboratory.")
@click.option("--customer", help="Customer.")
@click.option("--lab-address", help="Laboratory address (street, post code, city), for the DCC.")
@click.option("--lab-country", metavar="CC", help="Laboratory country, ISO 3166-1 code (DE, FR, GB...).")
@click.option("--customer-address", help="Customer address, for the DCC.")
@click.option("--measured-at", type=click.Choice(["laboratory", "customer", "laboratory-branch",
                                                  "customer-branch", "other"]),
              help="Where the robot was measured.")
@click.option("--robot-manufacturer", help="Manufacturer of the robot.")
@click.option("--measurement-end-date", metavar="YYYY-MM-DD",
              help="Last date of measurement, when it took several days [the date of measurement].")
@click.option("--robot-serial", help="Serial number of the robot.")
@click.option("--controller", help="Robot controller (model, firmware).")
@click.option("--instrument", help="Measuring instrument (make and model).")
@click.option("--instrument-serial", help="Serial number of the instrument.")
@click.option(
    "--instrument-accuracy", help="The instrument's accuracy statement, e.g. '15 µm + 6 µm/m (MPE)'."
)
@click.option("--instrument-certificate", help="Number of the instrument's calibration certificate.")
@click.option("--instrument-certificate-date", metavar="YYYY-MM-DD",
              help="Date of the instrument's calibration certificate.")
@click.option("--measurement-date", metavar="YYYY-MM-DD", help="Date of measurement.")
@click.option("--certificate-number", help="Number of this test certificate (printed on every page).")
@click.option("--temperature-c", type=float, help="Air temperature during the measurement (°C).")
@click.option("--pressure-hpa", type=float, help="Air pressure (hPa).")
@click.option("--humidity-pct", type=float, help="Relative humidity (%).")
@click.option("--payload-kg", type=float, help="Test load carried by the platform (kg; ISO 9283, 6.2).")
@click.option("--velocity", help="Test velocity, e.g. '50 % of rated, 250 mm/s' (ISO 9283, 6.5).")
@click.option("--cycles", type=int, help="Number of cycles programmed (ISO 9283, 6.6).")
@click.option("--warm-up", "warm_up", help="Warm-up before the test, e.g. '30 min at 50 % velocity' "
                                           "(ISO 9283, 6.3).")
@click.option(
    "--spec",
    "spec",
    type=click.Path(exists=True, dir_okay=False),
    help="Specification TOML: limits named after ISO 9283 characteristics (AP_p_mm, RT_p_mm...).",
)
@click.option("--certificate", "certificate", hidden=True)
@click.option("--certificate-date", "certificate_date", hidden=True)
@click.option("--report-number", "report_number", hidden=True)
def annotate(campaign: str, spec: str | None, **fields: object) -> None:
    """Record who, with what, under which conditions and against which specification.

    The values go to the campaign's metadata; `metro info` shows them and
    `metro report` prints them on the certificate (a field not given reads
    "not stated" there). Only the options given are changed.
    """
    from metro import workflows

    for old, new in _RENAMED.items():
        value = fields.pop(old)
        if value is None:
            continue
        old_flag, new_flag = (f"--{name.replace('_', '-')}" for name in (old, new))
        if fields.get(new) is not None:
            raise click.UsageError(f"{old_flag} is the old name of {new_flag}: give one of them")
        click.echo(f"note: {old_flag} is now {new_flag}", err=True)
        fields[new] = value
    written = workflows.annotate_campaign(campaign, fields, spec)
    if not written:
        raise click.UsageError("give at least one field to set (see --help)")
    for key, value in sorted(written.items()):
        click.echo(_specification_lines(value) if key == "specification" else f"{key}: {value}")
    click.echo(f"updated {len(written)} field(s) of {campaign}")


def _specification_lines(stored: object) -> str:
    """Return the stored specification in the lab's words: one limit a line, names and units."""
    from metro import reports

    table = json.loads(stored) if isinstance(stored, str) else dict(stored)
    rule = str(table.get("decision_rule", "guarded"))
    source = table.get("source")
    lines = [f"specification{f' ({source})' if source else ''}, decided by {rule} acceptance:"]
    for key, limit in table.items():
        info = reports.CHARACTERISTICS.get(key)
        if info is not None:
            lines.append(f"  {info.name} ({info.symbol}) ≤ {limit} {info.unit}")
    return "\n".join(lines)
