"""Set a campaign's certificate metadata (operator, instrument, conditions, specification).

:func:`annotate_campaign` checks every value, then writes them to the campaign's
``/metadata`` in one update through :meth:`metrology.Campaign.update_metadata`.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from metro.metrology import MetrologyError

# field -> (what it is, kind): "text", "date" (YYYY-MM-DD), "count" (a whole number >= 1),
# "country" (ISO 3166-1 alpha-2), "site" (where the robot was measured:
# reports.PERFORMANCE_LOCATIONS) or a numeric range (lo, hi, unit)
ANNOTATION_FIELDS: dict[str, tuple[str, Any]] = {
    "operator": ("who measured", "text"),
    "reviewer": ("who reviews and signs", "text"),
    "lab": ("laboratory", "text"),
    "customer": ("customer", "text"),
    # what a Digital Calibration Certificate (DCC) requires besides the certificate's fields
    "lab_address": ("laboratory address", "text"),
    "lab_country": ("laboratory country code (ISO 3166-1, two letters)", "country"),
    "customer_address": ("customer address", "text"),
    "measured_at": ("where the robot was measured", "site"),
    "robot_manufacturer": ("robot manufacturer", "text"),
    "measurement_end_date": ("last date of measurement (several days)", "date"),
    "robot_serial": ("robot serial number", "text"),
    "controller": ("robot controller (model, firmware)", "text"),
    "instrument": ("measuring instrument", "text"),
    "instrument_serial": ("instrument serial number", "text"),
    "instrument_accuracy": ("instrument accuracy statement", "text"),
    "instrument_certificate": ("number of the instrument's calibration certificate", "text"),
    "instrument_certificate_date": ("date of the instrument's calibration certificate", "date"),
    "measurement_date": ("date of measurement", "date"),
    "certificate_number": ("number of this test certificate", "text"),
    "temperature_c": ("air temperature", (-50.0, 80.0, "°C")),
    "pressure_hpa": ("air pressure", (500.0, 1200.0, "hPa")),
    "humidity_pct": ("relative humidity", (0.0, 100.0, "%")),
    # ISO 9283:1998, clause 6 (test conditions)
    "payload_kg": ("test load carried by the platform (ISO 9283, 6.2)", (0.0, 100000.0, "kg")),
    "velocity": ("test velocity (ISO 9283, 6.5), e.g. '50 % of rated, 250 mm/s'", "text"),
    "cycles": ("number of cycles programmed (ISO 9283, 6.6)", "count"),
    "warm_up": ("warm-up before the test (ISO 9283, 6.3), e.g. '30 min at 50 % velocity'", "text"),
}

# old field names, still read from campaigns and manifests written before they were renamed
RENAMED_FIELDS: dict[str, str] = {
    "certificate": "instrument_certificate",
    "certificate_date": "instrument_certificate_date",
    "report_number": "certificate_number",
}


def _checked(field: str, value: Any) -> Any:
    what, kind = ANNOTATION_FIELDS[field]
    if kind == "text":
        text = str(value).strip()
        if not text:
            raise MetrologyError(f"{field}: {what} is empty")
        return text
    if kind == "count":
        text = str(value).strip()
        if not text.isdigit() or int(text) < 1:
            raise MetrologyError(f"{field}: {text!r} is not a whole number of at least 1 ({what})")
        return int(text)
    if kind == "date":
        text = str(value).strip()
        try:
            _dt.date.fromisoformat(text)
        except ValueError:
            raise MetrologyError(f"{field}: {text!r} is not a date YYYY-MM-DD") from None
        return text
    if kind == "country":
        text = str(value).strip().upper()
        if len(text) != 2 or not text.isascii() or not text.isalpha():
            raise MetrologyError(f"{field}: {value!r} is not a two-letter country code (ISO 3166-1)")
        return text
    if kind == "site":
        from metro.reports import PERFORMANCE_LOCATIONS

        text = str(value).strip().lower()
        if text not in PERFORMANCE_LOCATIONS:
            raise MetrologyError(f"{field}: {value!r} unknown (known: {', '.join(PERFORMANCE_LOCATIONS)})")
        return text
    lo, hi, unit = kind
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise MetrologyError(f"{field}: {value!r} is not a number ({unit})") from None
    if not (math.isfinite(number) and lo <= number <= hi):
        raise MetrologyError(f"{field}: {number:g} {unit} is outside {lo:g}..{hi:g} {unit} ({what})")
    return number


def check_annotations(fields: Mapping[str, Any]) -> dict[str, Any]:
    """Check certificate metadata fields; ``None`` values are skipped.

    Parameters
    ----------
    fields : Mapping
        Field name (see :data:`ANNOTATION_FIELDS`; an old name of :data:`RENAMED_FIELDS`
        is stored under its new one) -> value.

    Returns
    -------
    dict
        The checked values (text stripped, numbers as float).

    Raises
    ------
    metrology.MetrologyError
        An unknown field or a value out of range.
    """
    out: dict[str, Any] = {}
    for field, value in fields.items():
        if value is None:
            continue
        field = RENAMED_FIELDS.get(field, field)
        if field not in ANNOTATION_FIELDS:
            raise MetrologyError(f"{field}: unknown metadata field (known: {', '.join(ANNOTATION_FIELDS)})")
        out[field] = _checked(field, value)
    return out


def annotate_campaign(campaign_path: str | Path, fields: Mapping[str, Any] | None = None,
                      spec_path: str | Path | None = None) -> dict[str, Any]:
    """Check and store certificate metadata in a campaign's ``/metadata``.

    Parameters
    ----------
    campaign_path : str or Path
        Campaign HDF5 file (metrology.Campaign).
    fields : Mapping, optional
        Field name (see :data:`ANNOTATION_FIELDS`) -> value; ``None`` values are skipped.
    spec_path : str or Path, optional
        Specification TOML (``[specification]`` table or top-level keys, see
        ``reports.Specification``), stored as ``specification`` with its source.

    Returns
    -------
    dict
        What was written.

    Raises
    ------
    metrology.MetrologyError
        An unknown field or a value out of range (nothing is written).
    reports.ReportError
        A malformed specification (nothing is written).
    """
    from metro import metrology, reports

    path = Path(campaign_path)
    if not path.is_file():
        raise metrology.MetrologyError(f"{path}: no such campaign file")
    updates = check_annotations(fields or {})
    if spec_path is not None:
        spec = reports.Specification.from_toml(spec_path)
        updates["specification"] = json.dumps({**spec.limits, "decision_rule": spec.rule,
                                               "source": Path(spec_path).name}, sort_keys=True)
    if updates:
        metrology.Campaign(path).update_metadata(updates)
    return updates
