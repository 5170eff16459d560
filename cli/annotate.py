"""``metro annotate``: set the certificate metadata of a campaign."""

from __future__ import annotations

import click


@click.command(
    epilog='Example:\n\n\b\n  metro annotate campaign.h5 --operator "A. Tester" --lab "Metrology lab" \\\n'
    '      --instrument "Leica AT960" --instrument-serial 123456 \\\n'
    "      --certificate DAkkS-0815 --certificate-date 2026-03-01 \\\n"
    "      --temperature-c 20.1 --pressure-hpa 1013 --humidity-pct 45 --spec spec.toml"
)
@click.argument("campaign", type=click.Path(exists=True, dir_okay=False))
@click.option("--operator", help="Who measured.")
@click.option("--reviewer", help="Who reviews and signs the certificate.")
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
@click.option("--certificate", help="The instrument's calibration certificate number.")
@click.option("--certificate-date", metavar="YYYY-MM-DD", help="Date of the instrument's certificate.")
@click.option("--measurement-date", metavar="YYYY-MM-DD", help="Date of measurement.")
@click.option("--report-number", help="Certificate number printed on every page of the report.")
@click.option("--temperature-c", type=float, help="Air temperature during the measurement (°C).")
@click.option("--pressure-hpa", type=float, help="Air pressure (hPa).")
@click.option("--humidity-pct", type=float, help="Relative humidity (%).")
@click.option(
    "--spec",
    "spec",
    type=click.Path(exists=True, dir_okay=False),
    help="Specification TOML: limits named after ISO 9283 characteristics (AP_p_mm, RT_p_mm...).",
)
def annotate(campaign: str, spec: str | None, **fields: object) -> None:
    """Record who, with what, under which conditions and against which specification.

    The values go to the campaign's metadata; `metro info` shows them and
    `metro report` prints them on the certificate. Only the options given are
    changed.
    """
    from metro import workflows

    written = workflows.annotate_campaign(campaign, fields, spec)
    if not written:
        raise click.UsageError("give at least one field to set (see --help)")
    for key, value in sorted(written.items()):
        click.echo(f"{key}: {value}")
    click.echo(f"updated {len(written)} field(s) of {campaign}")
