"""Page 1: the certificate (item tested, instrument, conditions, method, results, sign-off)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import tomllib

from ._assess import compensation_source, robot_states, verdict
from ._characteristics import Result
from ._context import AS_LEFT, Context, group_of
from ._format import units_text
from ._inputs import ReportInputs
from ._model import (
    NOT_ASSESSED,
    NOT_STATED,
    Assessment,
    Columns,
    HeaderCell,
    KeyValues,
    Paragraph,
    Section,
    Table,
)
from ._spec import CHARACTERISTICS, RULES
from ._warnings import report_warnings

PAGE_ONE_LIMITS = 12          # more continue on page 2


def robot_name(robot_toml: Any) -> str:
    """Return the robot's name (and description) from its TOML, else "not stated"."""
    if not robot_toml:
        return "not stated"
    try:
        data = tomllib.loads(str(robot_toml))
    except tomllib.TOMLDecodeError:
        return "not stated (robot description unreadable)"
    robot = data.get("robot", {}) if isinstance(data.get("robot"), dict) else {}
    parts = [str(robot[k]) for k in ("name", "description") if isinstance(robot.get(k), str)]
    return " — ".join(parts) or "hexapod (unnamed in its description)"


def robot_toml_of(inputs: ReportInputs) -> Any:
    """Return the robot TOML text stored with the campaign or its first run."""
    return inputs.metadata.get("robot_toml") or next(
        (r.attrs["robot_toml"] for r in inputs.runs if r.attrs.get("robot_toml")), None
    )


def assumption(ctx: Context) -> dict[str, Any]:
    """Return the campaign's uncertainty assumption as a mapping ({} when absent)."""
    value = ctx.inputs.metadata.get("uncertainty_assumption")
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            return {"text": value}
    return dict(value) if isinstance(value, dict) else {}


def _instrument_pose_notes(ctx: Context) -> tuple[int, list[str]]:
    """Count the runs whose poses are the instrument's own (6-DoF probe, rigid body); how their U was read."""
    notes, count = [], 0
    for run in ctx.inputs.runs:
        provenance = run.attrs.get("pose_provenance")
        params = (provenance.get("parameters") or {}) if isinstance(provenance, dict) else {}
        if params.get("pose_source") == "instrument":
            count += 1
            note = str(params.get("uncertainty_assumption") or "no pose uncertainty in the export")
            if note not in notes:
                notes.append(note)
    return count, notes


def accuracy_statement(ctx: Context) -> str:
    """Return the instrument's accuracy statement in words: the stated one, else "not stated".

    Only ``instrument_accuracy`` (``metro annotate --instrument-accuracy``) is a
    statement; without it the text says "not stated" and, in brackets, which
    uncertainty model the poses were derived with (metro's default when the ingest
    named none), or that the runs' poses are the instrument's own with the export's
    uncertainties.
    """
    stated = ctx.meta.get("instrument_accuracy", default="")
    if stated:
        return units_text(stated)
    count, notes = _instrument_pose_notes(ctx)
    own = "the instrument's own poses, their uncertainties from the export: " + "; ".join(notes)
    with_poses = sum(r.measured is not None for r in ctx.inputs.runs)
    if count and count >= with_poses:
        return f"{NOT_STATED} ({own})"
    model = _model_statement(ctx)
    if model == NOT_STATED:
        return f"{NOT_STATED} ({own})" if count else NOT_STATED
    used = f"poses derived with {model}"
    return f"{NOT_STATED} ({used}; {own})" if count else f"{NOT_STATED} ({used})"


def _model_statement(ctx: Context) -> str:
    """Return the campaign's target uncertainty model ``a + b L`` in words."""
    a = assumption(ctx)
    if "constant_mm" in a:
        constant_um = 1000.0 * float(a["constant_mm"])
        per_m_um = 1000.0 * float(a.get("per_metre_mm", 0.0))
        readings = {
            "standard": "standard uncertainty per coordinate",
            "expanded_k2": "expanded uncertainty (k = 2) per coordinate",
            "bound": "maximum permissible error per coordinate",
        }
        reading = str(a.get("interpretation", a.get("kind", "")))
        how = readings.get(reading, reading or "as stated")
        return f"{constant_um:g} µm + {per_m_um:g} µm/m ({how})"
    return "not stated"


def certificate_number(ctx: Context) -> str:
    """Return this certificate's number as stated (``metro annotate --certificate-number``), else ""."""
    return ctx.meta.get("certificate_number", "report_number", default="")


def _logged_range(ctx: Context, key: str, unit: str) -> str:
    """Return the range of a condition the instrument logged with the runs (run attribute ``conditions``)."""
    lows, highs, n_runs = [], [], 0
    for run in ctx.inputs.runs:
        logged = (run.attrs.get("conditions") or {}).get(key)
        if isinstance(logged, dict) and "min" in logged and "max" in logged:
            lows.append(float(logged["min"]))
            highs.append(float(logged["max"]))
            unit = str(logged.get("unit") or unit)
            n_runs += 1
    if not n_runs:
        return ""
    low, high = min(lows), max(highs)
    same = high - low < 5e-5 * max(abs(high), 1.0)
    span = f"{low:.4g} {unit}" if same else f"{low:.4g} to {high:.4g} {unit}"
    return f"{span} (logged by the instrument, {n_runs} run(s))"


def _conditions(ctx: Context) -> list[tuple[str, str]]:
    meta = ctx.meta
    items = []
    for key, logged_key, label, unit in (
        ("temperature_c", "temperature_c", "Air temperature", "°C"),
        ("pressure_hpa", "pressure_hpa", "Air pressure", "hPa"),
        ("humidity_pct", "humidity_percent", "Relative humidity", "%"),
    ):
        value = meta.get(key, default="")
        text = f"{value} {unit}" if value else _logged_range(ctx, logged_key, unit)
        items.append((label, text or NOT_STATED))
    # the date someone gave (metro annotate, a manifest's [campaign] date); never a file's time
    items.append(("Date of measurement", meta.get("measurement_date", "date")))
    return items


def _cycle_range(ctx: Context) -> str:
    """Return the cycles n the ISO 9283 characteristics were evaluated over: ``10``, ``5–10`` or ""."""
    cycles = sorted({p.cycles for p in ctx.paths.values()}
                    | {int(c) for p in ctx.poses.values() for c in p.cycles})
    if not cycles:
        return ""
    return f"{cycles[0]}" + (f"–{cycles[-1]}" if len(cycles) > 1 else "")


def _test_conditions(ctx: Context) -> list[tuple[str, str]]:
    """ISO 9283:1998 clause 6 test conditions as stated with ``metro annotate``."""
    meta = ctx.meta
    payload = meta.get("payload_kg", default="")
    stated = meta.get("cycles", default="")
    evaluated = f"{_cycle_range(ctx)} per run evaluated" if _cycle_range(ctx) else ""
    cycles = f"{stated} programmed" if stated else NOT_STATED
    if evaluated:
        cycles += f"; {evaluated}" if stated else f" ({evaluated})"
    return [
        ("Test load", f"{payload} kg" if payload else NOT_STATED),
        ("Velocity", meta.get("velocity")),
        ("Cycles", cycles),
        ("Warm-up", meta.get("warm_up")),
    ]


def _method(ctx: Context) -> str:
    runs = ctx.inputs.runs
    n_path, n_pose = len(ctx.paths), len(ctx.poses)
    parts = []
    if n_pose:
        poses = sorted({p.poses for p in ctx.poses.values()})
        parts.append(f"pose accuracy AP and repeatability RP (7.2) on {n_pose} pose run(s) of "
                     f"{', '.join(map(str, poses))} pose(s)")
    if n_path:
        parts.append(f"path accuracy AT and repeatability RT (8.2, 8.3) on {n_path} trajectory run(s), "
                     "attained points in the plane normal to the path")
    if not parts:
        return "no ISO 9283 characteristic could be computed (see the summary)."
    cycles = _cycle_range(ctx)
    others = len(runs) - n_path - n_pose
    return ("ISO 9283:1998 " + "; ".join(parts) + (f"; {cycles} cycles per run" if cycles else "")
            + "; error = measured − commanded pose"
            + (f"; {others} more run(s) without ISO 9283 characteristics." if others > 0 else "."))


def decision_cell(result: Result) -> str:
    """``pass``, ``fail``, ``not proven`` or ``no limit``."""
    return result.decision.outcome or "no limit"


def results_table(
    ctx: Context, results: list[Result], key: str, caption: str, with_run: bool = False
) -> Table:
    """Characteristic, unit, robot state, value, U, limit, decision (numbers recorded under ``key``)."""
    num = ctx.num
    rows = []
    for r in results:
        info = CHARACTERISTICS[r.key]
        k = f"{key}/{r.group}/{r.key}"
        if r.limit is not None:
            num.values[f"{k}/limit"] = f"{r.limit:g}"
        cycles = str(r.cycles) if not r.key.startswith("max_error") else "—"
        where = (r.run, cycles) if with_run else (cycles,)
        value_text, u_text = num.measurement(k, r.value, r.expanded_u, r.unit)
        u_shown = u_text if u_text != "n/a" else "not known"
        limit = f"{r.limit:g}" if r.limit is not None else "—"
        rows.append((info.label, r.unit, r.group, *where, value_text, u_shown, limit, decision_cell(r)))
    columns = ("characteristic", "unit", "robot state", *(("worst run", "cycles n") if with_run else ("n",)),
               "value", "U (k = 2)", "limit", "decision")
    return Table.simple(
        key,
        caption,
        columns,
        rows,
        ("" if with_run else "n: cycles; ")
        + "value: measured, the worst pose, path point or run of the group; U: its expanded uncertainty "
        "(k = 2, about 95 %) to two significant digits, the value to the same decimal place (GUM 7.2.6).",
    )


def _superscript(number: int) -> str:
    return str(number).translate(str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹"))


def _results_rows(rows: list[Assessment], states: list[str], notes: dict[str, str]) -> list[tuple[str, ...]]:
    """Table rows of page 1: one per limit; per robot state value, U and decision (reasons lettered)."""

    def cells(a: Assessment | None) -> tuple[str, ...]:
        if a is None:
            return ("—", "—", "—")
        if not a.assessed:
            mark = notes.setdefault(a.reason, _superscript(len(notes) + 1))
            return ("—", "—", f"{NOT_ASSESSED}{mark}")
        return (a.value_text, a.u_text if a.u_text != "n/a" else "not known", a.decision)

    by = {(a.key, a.group): a for a in rows}
    out = []
    for key in dict.fromkeys(a.key for a in rows):
        first = next(a for a in rows if a.key == key)
        head = (first.characteristic, first.unit, first.limit_text)
        if len(states) == 1:
            a = by.get((key, states[0]))
            n = str(a.cycles) if a is not None and a.assessed and not key.startswith("max_error") else "—"
            out.append((*head, n, *cells(a)))
        else:
            out.append((*head, *(c for g in states for c in cells(by.get((key, g))))))
    return out


def _truncation_note(ctx: Context) -> list[Paragraph]:
    """One line naming the truncated input files accepted at ingest (``provenance["truncated"]``), if any."""
    cuts = [(run.name, cut) for run in ctx.inputs.runs
            for cut in ((run.attrs.get("provenance") or {}).get("truncated") or [])]
    if not cuts:
        return []
    listed = "; ".join(f"run {name}: {str(cut['path']).rsplit('/', 1)[-1]} holds {cut['found_frames']} of "
                       f"the {cut['declared_frames']} frames its header declares" for name, cut in cuts)
    return [Paragraph(f"Truncated input accepted ({listed}).", "missing")]


def _results_tables(ctx: Context, rows: list[Assessment], states: list[str],
                    extra: str = "") -> tuple[Table, Table | None]:
    """Page 1's results table (the first ``PAGE_ONE_LIMITS`` limits) and its continuation, if any.

    ``extra``: more notes under page 1's table (decision rule, what the robot states are).
    """
    notes: dict[str, str] = {}
    table_rows = _results_rows(rows, states, notes)
    if len(states) == 1:
        header = (tuple(HeaderCell(c) for c in ("characteristic", "unit", "limit", "n", "value", "U (k = 2)",
                                                "decision")),)
        legend = "n: cycles; "
    else:
        header = ((HeaderCell("characteristic"), HeaderCell("unit"), HeaderCell("limit"),
                   *(HeaderCell(g, 3) for g in states)),
                  (HeaderCell(""), HeaderCell(""), HeaderCell(""),
                   *(HeaderCell(c) for _ in states for c in ("value", "U (k = 2)", "decision"))))
        legend = ""
    legend += ("value: measured, the worst of the robot state; U: its expanded uncertainty (k = 2, about "
               "95 %) to two significant digits, the value to the same decimal place (GUM 7.2.6).")

    def notes_of(part: list[tuple[str, ...]]) -> str:
        """Return the legend with the reasons the rows of ``part`` refer to."""
        used = [f"{mark} {reason}." for reason, mark in notes.items()
                if any(cell == f"{NOT_ASSESSED}{mark}" for row in part for cell in row)]
        return f"{legend} Not assessed: {' '.join(used)}" if used else legend
    first, rest = table_rows[:PAGE_ONE_LIMITS], table_rows[PAGE_ONE_LIMITS:]
    what = "limits" if not ctx.spec.empty else "characteristics"
    caption = "Results" + (f" ({states[0]})" if len(states) == 1 else "")
    extra = f" {extra}" if extra else ""
    if not rest:
        return Table("certificate-results", caption, header, tuple(first), notes_of(first) + extra), None
    n = len(table_rows)
    more = f" {what.capitalize()} {PAGE_ONE_LIMITS + 1}–{n} of {n} continue on page 2 (Results, continued)."
    return (Table("certificate-results", f"{caption}, {what} 1–{PAGE_ONE_LIMITS} of {n}", header,
                  tuple(first), notes_of(first) + more + extra),
            Table("certificate-results-continued", f"{caption}, continued from page 1: {what} "
                  f"{PAGE_ONE_LIMITS + 1}–{n} of {n}", header, tuple(rest), notes_of(rest)))


def _states_note(ctx: Context, rows: list[Assessment], states: list[str]) -> str:
    """Say what 'as found' and 'after compensation' mean here, naming the compensations and runs."""
    if AS_LEFT not in states:
        return ""
    runs = [r.name for r in ctx.inputs.runs if group_of(r) == AS_LEFT]
    methods = ", ".join(dict.fromkeys(compensation_source(ctx, name).partition(" of run ")[0]
                                      for name in runs))
    sources = f"{methods}, {len(runs)} measured run{'s' if len(runs) > 1 else ''}"
    worst: dict[str, list[str]] = {}
    for a in rows:
        if a.group == AS_LEFT and a.run:
            # several methods: each value names the one its run executed
            run = f"run {a.run}" + (f" ({a.source})" if "," in methods else "")
            worst.setdefault(run, []).append(CHARACTERISTICS[a.key].symbol or a.characteristic)
    which = "; ".join(f"{', '.join(symbols)} from {run}" for run, symbols in worst.items())
    return ("'As found': the robot as received; 'after compensation': compensated commands executed and "
            f"measured again ({sources})." + (f" Values after compensation: {which}." if which else ""))


def certificate_fields(ctx: Context) -> dict[str, str]:
    """Return the certificate's fields by annotation name, as printed ("not stated" where not given)."""
    meta = ctx.meta
    out = {name: meta.get(name) for name in (
        "operator", "reviewer", "lab", "customer", "robot_serial", "controller", "instrument_serial",
        "velocity", "warm_up", "campaign")}
    out["robot"] = robot_name(robot_toml_of(ctx.inputs))
    out["instrument"] = units_text(meta.get("instrument"))
    out["instrument_certificate"] = meta.get("instrument_certificate", "certificate")
    out["instrument_certificate_date"] = meta.get("instrument_certificate_date", "certificate_date")
    out["instrument_accuracy"] = accuracy_statement(ctx)
    out["certificate_number"] = certificate_number(ctx) or NOT_STATED
    names = {"Air temperature": "temperature_c", "Air pressure": "pressure_hpa",
             "Relative humidity": "humidity_pct", "Date of measurement": "measurement_date",
             "Test load": "payload_kg", "Cycles": "cycles"}
    for label, value in _conditions(ctx) + _test_conditions(ctx):
        if label in names:
            out[names[label]] = value
    return out


def certificate(ctx: Context, results: list[Result],
                rows: list[Assessment]) -> tuple[Section, Section | None]:
    """Return the certificate (page 1) and, past ``PAGE_ONE_LIMITS`` limits, its continuation (page 2)."""
    spec = ctx.spec
    f = certificate_fields(ctx)
    number = certificate_number(ctx)
    cert_date = f["instrument_certificate_date"]
    item = KeyValues(
        (
            ("Robot", f["robot"]),
            ("Serial number", f["robot_serial"]),
            ("Controller", f["controller"]),
            ("Customer", f["customer"]),
        ),
        "Item tested",
    )
    instrument = KeyValues(
        (
            ("Instrument", f["instrument"]),
            ("Serial number", f["instrument_serial"]),
            ("Calibration certificate", f["instrument_certificate"]
             + (f", dated {cert_date}" if cert_date != NOT_STATED else "")),
            ("Accuracy statement", f["instrument_accuracy"]),
        ),
        "Measuring instrument",
    )
    method = KeyValues(
        (
            ("Method", _method(ctx)),
            ("Laboratory", f["lab"]),
        ),
    )
    blocks: list[Any] = [Columns((item, instrument)),
               Columns((KeyValues(tuple(_conditions(ctx)), "Environment"),
                        KeyValues(tuple(_test_conditions(ctx)), "Test conditions (ISO 9283:1998, 6)"))),
               method]
    states = robot_states(ctx, results)
    continued = None
    extra = []
    if not spec.empty:
        # a file by its name only: its path is in the provenance appendix
        source = f" Limits from {Path(spec.source).name}." if spec.source else ""
        extra.append(f"Decision rule: {RULES[spec.rule]}.{source}")
    note = _states_note(ctx, rows, states)
    if note:
        extra.append(note)
    # the issue time and software are in every page's footer
    extra.append("Not to be reproduced except in full; input files and checksums: appendix Provenance.")
    if rows:
        table, rest = _results_tables(ctx, rows, states, " ".join(extra))
        blocks.append(table)
        if rest is not None:
            continued = Section("certificate-continued",
                                f"Test certificate {number or '(number not stated)'}, continued", (rest,))
    else:
        blocks.append(Paragraph("No ISO 9283 characteristic could be computed from this campaign (see the "
                                "summary).", "missing"))
    blocks.append(verdict(ctx, rows))
    blocks += [Paragraph(f"Warning: {w}.", "warning") for w in report_warnings(ctx)]
    blocks += _truncation_note(ctx)
    if not rows:
        blocks += [Paragraph(text) for text in extra]
    blocks.append(
        Table.simple(
            "sign-off",
            "Sign-off",
            ("role", "name", "signature", "date"),
            [
                ("Operator", f["operator"], "_" * 22, "____-__-__"),
                ("Reviewer", f["reviewer"], "_" * 22, "____-__-__"),
            ],
        )
    )
    title = f"Test certificate {number}" if number else "Test certificate (number not stated)"
    return Section("certificate", title, tuple(blocks)), continued
