"""What a Digital Calibration Certificate (DCC) states, taken from the report model: the one mapping place.

:func:`dcc_record` reads the campaign metadata, the specification and the
characteristics the certificate shows (and the strings the PDF prints, from the
report's number registry) into a :class:`DccRecord` of plain values;
:mod:`reports._dcc` writes it as XML.  Every field the DCC schema requires and the
campaign does not state is listed in :attr:`DccRecord.missing` by its metadata
field name: then no DCC is written (the CLI names the ``metro annotate`` option for
each).  Nothing is substituted.  The field-by-field mapping is in docs/reports.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import tomllib

from metro.core import software_version

from ._characteristics import Result
from ._context import Context
from ._format import units_text
from ._sec_certificate import accuracy_statement, robot_name, robot_toml_of
from ._spec import CHARACTERISTICS, FAIL, NOT_PROVEN, PASS, RULES

#: the registry key prefix of the table listing every characteristic (the summary's); page 1
#: prints a subset of the same rows with the same strings
RESULTS_TABLE = "summary-results"
#: metro unit -> D-SI unit (BIPM SI brochure syntax of the D-SI schema)
DSI_UNITS: dict[str, str] = {
    "mm": r"\milli\metre",
    "deg": r"\degree",
    "°C": r"\degreecelsius",
    "hPa": r"\hecto\pascal",
    "%": r"\percent",
    "kg": r"\kilogram",
    "mm/s": r"\milli\metre\second\tothe{-1}",
    "1": r"\one",
}
#: influence conditions: metadata field, name, metro unit (each where the campaign states it)
CONDITIONS: tuple[tuple[str, str, str], ...] = (
    ("temperature_c", "air temperature", "°C"),
    ("pressure_hpa", "air pressure", "hPa"),
    ("humidity_pct", "relative humidity", "%"),
    ("payload_kg", "payload", "kg"),
)
#: the DCC good-practice refTypes of the ambient conditions (PTB's examples)
CONDITION_REFTYPES: dict[str, str] = {"temperature_c": "basic_temperature",
                                      "humidity_pct": "basic_humidityRelative"}
#: the run attribute ``conditions`` (logged by the instrument): condition key -> its logged key
LOGGED: dict[str, str] = {"temperature_c": "temperature_c", "pressure_hpa": "pressure_hpa",
                          "humidity_pct": "humidity_percent"}
#: metro annotate's "measured at" choices -> the schema's performanceLocation values
PERFORMANCE_LOCATIONS: dict[str, str] = {
    "laboratory": "laboratory",
    "customer": "customer",
    "laboratory-branch": "laboratoryBranch",
    "customer-branch": "customerBranch",
    "other": "other",
}
#: metro's decision -> the DCC conformity value (ILAC-G8:2009, 2.7: a value inside the limit
#: with the uncertainty interval across it is a conditional pass; outside, a conditional fail)
CONFORMITY: dict[str, str] = {PASS: "pass", FAIL: "fail"}
GUM = "JCGM 100:2008 (GUM)"
DECISION_NORMS = ("ISO 14253-1:2017", "ILAC-G8:09/2019")
METHOD_REFERENCE = "Zhou et al., Electronics 2025, 14, 4752"


@dataclass(frozen=True)
class DccResult:
    """One characteristic of one robot state, as the PDF prints it.

    Attributes
    ----------
    key : str
        Characteristic key (``AT_p_mm``).
    group : str
        Robot state (``as found``, ``after compensation``).
    label : str
        The characteristic in words (as in the PDF).
    clause : str
        Where it is defined (``ISO 9283:1998, 8.2``).
    unit : str
        ``mm`` or ``deg``.
    value, expanded_u, limit : str
        The printed strings; ``expanded_u`` and ``limit`` are ``""`` when not known / not set.
    conformity : str
        The DCC conformity value (``pass``, ``fail``, ``conditionalPass``, ``conditionalFail``),
        ``""`` without a limit.
    decision : str
        metro's decision (``pass``, ``fail``, ``not proven``), ``""`` without a limit.
    run : str
        The worst run, which gave the value.
    cycles, points : int
    """

    key: str
    group: str
    label: str
    clause: str
    unit: str
    value: str
    expanded_u: str
    limit: str
    conformity: str
    decision: str
    run: str
    cycles: int
    points: int

    @property
    def ident(self) -> str:
        """An XML ID for the result's value (``as_found.AT_p_mm``)."""
        return f"{self.group.replace(' ', '_')}.{self.key}"


@dataclass(frozen=True)
class DccCondition:
    """One influence condition: a stated value, or the range the instrument logged."""

    key: str
    name: str
    unit: str
    value: float | None = None
    low: float | None = None
    high: float | None = None
    note: str = ""


@dataclass(frozen=True)
class DccRecord:
    """Everything the DCC states; ``missing`` names the required fields the campaign lacks.

    Text fields are ``""`` when not stated (required ones are then in ``missing``).
    """

    certificate_number: str
    issue_date: str
    begin_date: str
    end_date: str
    country: str
    performance_location: str
    lab: str
    lab_address: str
    customer: str
    customer_address: str
    operator: str
    reviewer: str
    robot: str
    robot_manufacturer: str
    robot_serial: str
    controller: str
    instrument: str
    instrument_serial: str
    instrument_certificate: str
    instrument_certificate_date: str
    accuracy: str
    conditions: tuple[DccCondition, ...]
    rule: str
    rule_text: str
    limits_source: str
    verdict: str
    results: tuple[DccResult, ...]
    software: str
    language: str = "en"
    missing: tuple[str, ...] = ()

    @property
    def complete(self) -> bool:
        """True when every field the schema requires is stated."""
        return not self.missing


def conformity(result: Result) -> str:
    """Return the DCC conformity value of a decision (``""`` without a limit).

    ``not proven`` (guarded acceptance: the uncertainty interval straddles the limit) is a
    ``conditionalPass`` when the value itself is within the limit, else a ``conditionalFail``
    (ILAC-G8:2009, 2.7).
    """
    outcome = result.decision.outcome
    if outcome == NOT_PROVEN:
        return "conditionalPass" if result.decision.margin >= 0 else "conditionalFail"
    return CONFORMITY.get(outcome, "")


def _stated(values: Mapping[str, Any], key: str) -> str:
    value = values.get(key)
    return "" if value is None else str(value).strip()


def _robot_manufacturer(ctx: Context) -> str:
    stated = _stated(ctx.inputs.metadata, "robot_manufacturer")
    if stated:
        return stated
    text = robot_toml_of(ctx.inputs)
    try:
        robot = tomllib.loads(str(text)).get("robot", {}) if text else {}
    except tomllib.TOMLDecodeError:
        return ""
    return str(robot.get("manufacturer") or "").strip() if isinstance(robot, dict) else ""


def _conditions(ctx: Context) -> tuple[DccCondition, ...]:
    out = []
    for key, name, unit in CONDITIONS:
        stated = ctx.inputs.metadata.get(key)
        if stated not in (None, ""):
            with contextlib.suppress(TypeError, ValueError):
                out.append(DccCondition(key, name, unit, value=float(stated)))
            continue
        lows, highs, runs = [], [], 0
        for run in ctx.inputs.runs:
            logged = (run.attrs.get("conditions") or {}).get(LOGGED.get(key, ""))
            if isinstance(logged, dict) and "min" in logged and "max" in logged:
                if str(logged.get("unit") or unit) != unit:
                    continue
                lows.append(float(logged["min"]))
                highs.append(float(logged["max"]))
                runs += 1
        if runs:
            out.append(DccCondition(key, name, unit, low=min(lows), high=max(highs),
                                    note=f"logged by the instrument, {runs} run(s)"))
    return tuple(out)


def _results(ctx: Context, results: list[Result]) -> tuple[DccResult, ...]:
    numbers = ctx.num.values
    out = []
    for r in results:
        key = f"{RESULTS_TABLE}/{r.group}/{r.key}"
        if f"{key}/value" not in numbers:
            continue
        u_text = numbers.get(f"{key}/U", "n/a")
        info = CHARACTERISTICS[r.key]
        out.append(DccResult(
            key=r.key, group=r.group, label=info.label, clause=info.clause, unit=r.unit,
            value=numbers[f"{key}/value"], expanded_u="" if u_text == "n/a" else u_text,
            limit=numbers.get(f"{key}/limit", "") if r.limit is not None else "",
            conformity=conformity(r), decision=r.decision.outcome, run=r.run,
            cycles=int(r.cycles), points=int(r.points)))
    return tuple(out)


def _date(text: str) -> str:
    """Return ``YYYY-MM-DD`` when ``text`` starts with a valid date, else ``""``."""
    try:
        return _dt.date.fromisoformat(str(text).strip()[:10]).isoformat()
    except ValueError:
        return ""


def dcc_record(ctx: Context, results: list[Result], created_utc: str, verdict: str) -> DccRecord:
    """Return what the DCC of this report states, and the required fields the campaign lacks.

    Parameters
    ----------
    ctx : Context
        After the sections were built (the number registry holds the printed strings).
    results : list of Result
        Every characteristic (``reports.characteristics``).
    created_utc : str
        The report's issue time stamp.
    verdict : str
        The statement of conformity (the certificate's verdict line).

    Returns
    -------
    DccRecord
    """
    meta = ctx.inputs.metadata

    def stated(key: str) -> str:
        return _stated(meta, key)

    begin = _date(stated("measurement_date"))
    end = _date(stated("measurement_end_date")) or begin
    location = PERFORMANCE_LOCATIONS.get(stated("measured_at"), "")
    country = stated("lab_country").upper()
    robot = robot_name(robot_toml_of(ctx.inputs))
    accuracy = accuracy_statement(ctx)
    record = DccRecord(
        certificate_number=stated("certificate_number") or stated("report_number"),
        issue_date=_date(created_utc), begin_date=begin, end_date=end, country=country,
        performance_location=location, lab=stated("lab"), lab_address=stated("lab_address"),
        customer=stated("customer"), customer_address=stated("customer_address"),
        operator=stated("operator"), reviewer=stated("reviewer"),
        robot="" if robot.startswith("not stated") else robot,
        robot_manufacturer=_robot_manufacturer(ctx), robot_serial=stated("robot_serial"),
        controller=stated("controller"), instrument=units_text(stated("instrument")),
        instrument_serial=stated("instrument_serial"),
        instrument_certificate=stated("instrument_certificate") or stated("certificate"),
        instrument_certificate_date=_date(stated("instrument_certificate_date")
                                          or stated("certificate_date")),
        accuracy="" if accuracy.startswith("not stated") else accuracy,
        conditions=_conditions(ctx), rule=ctx.spec.rule if not ctx.spec.empty else "",
        rule_text=RULES[ctx.spec.rule] if not ctx.spec.empty else "",
        limits_source=ctx.spec.source, verdict=verdict, results=_results(ctx, results),
        software=software_version())
    required = {
        "certificate_number": record.certificate_number,
        "measurement_date": record.begin_date,
        "lab": record.lab,
        "lab_address": record.lab_address,
        "lab_country": country if len(country) == 2 and country.isalpha() else "",
        "measured_at": location,
        "customer": record.customer,
        "customer_address": record.customer_address,
        "operator": record.operator,
        "robot_manufacturer": record.robot_manufacturer,
        "robot_serial": record.robot_serial,
    }
    missing = [field for field, value in required.items() if not value]
    if record.end_date and record.begin_date and record.end_date < record.begin_date:
        missing.append("measurement_end_date")
    if not record.results:
        missing.append("results")
    return dataclasses.replace(record, missing=tuple(missing))

