"""Page 1: the certificate (item tested, instrument, conditions, method, results, sign-off)."""

from __future__ import annotations

import json
from typing import Any

import tomllib

from metro.core import software_version

from ._characteristics import Result, headline
from ._context import AS_LEFT, Context
from ._format import iso_datetime, units_text
from ._inputs import ReportInputs
from ._model import KeyValues, Paragraph, Section, Table
from ._spec import CHARACTERISTICS, FAIL, NOT_PROVEN, PASS, RULES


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
    """Return the instrument's accuracy statement in words.

    The stated one (``instrument_accuracy``), else the campaign's target uncertainty
    model; runs whose poses are the instrument's own 6-DoF poses carry the export's
    uncertainties instead, and say so (all such runs: no target model is claimed).
    """
    stated = ctx.meta.get("instrument_accuracy", default="")
    if stated:
        return units_text(stated)
    count, notes = _instrument_pose_notes(ctx)
    own = "the instrument's own poses, their uncertainties from the export: " + "; ".join(notes)
    with_poses = sum(r.measured is not None for r in ctx.inputs.runs)
    if count and count >= with_poses:
        return f"not stated ({own})"
    model = _model_statement(ctx)
    return f"{model}; {own}" if count else model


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


def report_number(ctx: Context, created_utc: str) -> str:
    """Return the certificate number: ``report_number`` in the metadata, else campaign and date."""
    stated = ctx.meta.get("report_number", "certificate_number", default="")
    if stated:
        return stated
    campaign = ctx.meta.get("campaign", default="campaign")
    return f"{campaign}-{created_utc[:10].replace('-', '')}"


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
        items.append((label, text or "not stated"))
    items.append(
        ("Date of measurement", meta.get("measurement_date", "date", "created_utc")[:10] or "not stated")
    )
    return items


def _method(ctx: Context) -> str:
    runs = ctx.inputs.runs
    n_path, n_pose = len(ctx.paths), len(ctx.poses)
    cycles = sorted(
        {p.cycles for p in ctx.paths.values()} | {int(c) for p in ctx.poses.values() for c in p.cycles}
    )
    parts = []
    if n_pose:
        poses = sorted({p.poses for p in ctx.poses.values()})
        parts.append(
            f"pose accuracy AP and repeatability RP (ISO 9283:1998, 7.2) on {n_pose} pose run(s) "
            f"of {', '.join(map(str, poses))} pose(s)"
        )
    if n_path:
        parts.append(
            f"path accuracy AT and repeatability RT (ISO 9283:1998, 8.2 and 8.3) on {n_path} "
            "trajectory run(s), attained points taken in the plane normal to the commanded path"
        )
    if not parts:
        return "no ISO 9283 characteristic could be computed (see the summary)."
    text = "; ".join(parts)
    if cycles:
        text += f"; {cycles[0]}" + (f"–{cycles[-1]}" if len(cycles) > 1 else "") + " cycles per run"
    return text + f"; {len(runs)} run(s) in all, measured − commanded pose."


def decision_cell(result: Result) -> str:
    """``pass``, ``fail``, ``not proven`` or ``no limit``."""
    return result.decision.outcome or "no limit"


def results_table(
    ctx: Context, results: list[Result], key: str, caption: str, with_run: bool = False
) -> Table:
    """Characteristic, robot state, value, U, limit, decision (numbers recorded under ``key``)."""
    num = ctx.num
    rows = []
    for r in results:
        info = CHARACTERISTICS[r.key]
        k = f"{key}/{r.group}/{r.key}"
        limit = num(f"{k}/limit", r.limit, r.unit) if r.limit is not None else "—"
        cycles = str(r.cycles) if not r.key.startswith("max_error") else "—"
        where = (r.run, cycles) if with_run else (cycles,)
        u_text = num(f"{k}/U", r.expanded_u, r.unit)
        rows.append(
            (
                info.label,
                r.group,
                *where,
                f"{num(f'{k}/value', r.value, r.unit)} {r.unit}",
                f"{u_text} {r.unit}" if u_text != "n/a" else "not known",
                f"{limit} {r.unit}" if r.limit is not None else limit,
                decision_cell(r),
            )
        )
    columns = (
        "characteristic",
        "robot state",
        *(("worst run", "cycles n") if with_run else ("n",)),
        "measured value",
        "U (k = 2)",
        "limit",
        "decision",
    )
    return Table.simple(
        key,
        caption,
        columns,
        rows,
        ("" if with_run else "n: cycles; ")
        + "value: the worst pose, path point or run of the group; U: expanded uncertainty "
        "of that value, coverage factor k = 2 (about 95 %); measured values only.",
    )


def overall(results: list[Result], has_spec: bool) -> Paragraph:
    """Return the statement of conformity, one clause per robot state (as found, after compensation)."""
    if not has_spec:
        return Paragraph(
            "No specification was given: the values are reported without a conformity decision.", "verdict"
        )
    decided = [r for r in results if r.decision.outcome]
    if not decided:
        return Paragraph(
            "The specification names no characteristic measured in this campaign: no conformity decision.",
            "verdict",
        )
    clauses = []
    for group in dict.fromkeys(r.group for r in decided):
        mine = [r for r in decided if r.group == group]
        count = {o: sum(r.decision.outcome == o for r in mine) for o in (PASS, FAIL, NOT_PROVEN)}
        names = {
            o: ", ".join(r.key.rsplit("_", 1)[0] for r in mine if r.decision.outcome == o)
            for o in (FAIL, NOT_PROVEN)
        }
        if count[FAIL]:
            text = f"does not conform ({names[FAIL]} fail{'s' if count[FAIL] == 1 else ''})"
        elif count[NOT_PROVEN]:
            text = f"conformity not proven ({names[NOT_PROVEN]} within the uncertainty of the limit)"
        else:
            text = f"conforms (all {len(mine)} specified characteristics pass)"
        clauses.append(f"{group[0].upper()}{group[1:]}: {text}")
    return Paragraph(". ".join(clauses) + ".", "verdict")


def _truncation_note(ctx: Context) -> list[Paragraph]:
    """One line naming the truncated input files accepted at ingest (``provenance["truncated"]``), if any."""
    cuts = [(run.name, cut) for run in ctx.inputs.runs
            for cut in ((run.attrs.get("provenance") or {}).get("truncated") or [])]
    if not cuts:
        return []
    listed = "; ".join(f"run {name}: {str(cut['path']).rsplit('/', 1)[-1]} holds {cut['found_frames']} of "
                       f"the {cut['declared_frames']} frames its header declares" for name, cut in cuts)
    return [Paragraph(f"Truncated input accepted ({listed}).", "missing")]


def certificate(ctx: Context, results: list[Result], created_utc: str) -> Section:
    """Return the certificate section (page 1)."""
    meta = ctx.meta
    spec = ctx.spec
    number = report_number(ctx, created_utc)
    item = KeyValues(
        (
            ("Certificate number", number),
            ("Item tested", robot_name(robot_toml_of(ctx.inputs))),
            ("Serial number", meta.get("robot_serial")),
            ("Controller", meta.get("controller")),
            ("Customer", meta.get("customer")),
        ),
        "Item tested",
    )
    instrument = KeyValues(
        (
            ("Instrument", units_text(meta.get("instrument"))),
            ("Serial number", meta.get("instrument_serial")),
            (
                "Calibration certificate",
                meta.get("certificate")
                + (
                    f", dated {meta.get('certificate_date')}"
                    if meta.get("certificate_date", default="")
                    else ""
                ),
            ),
            ("Accuracy statement", accuracy_statement(ctx)),
        ),
        "Measuring instrument",
    )
    conditions = KeyValues(tuple(_conditions(ctx)), "Conditions")
    method = KeyValues(
        (
            ("Method", _method(ctx)),
            ("Laboratory", meta.get("lab")),
            ("Campaign", meta.get("campaign")),
        ),
        "Method",
    )
    shown = headline(results, set(spec.limits))
    blocks: list[Any] = [item, instrument, conditions, method]
    if shown:
        blocks.append(results_table(ctx, shown, "certificate-results", "Results"))
    else:
        blocks.append(
            Paragraph(
                "No ISO 9283 characteristic could be computed from this campaign (see the summary).",
                "missing",
            )
        )
    blocks.append(overall(results, not spec.empty))
    if not spec.empty:
        source = f" Limits from {spec.source}." if spec.source else ""
        blocks.append(Paragraph(f"Decision rule: {RULES[spec.rule]}.{source}"))
    groups = {r.group for r in results}
    if AS_LEFT in groups:
        blocks.append(
            Paragraph(
                "'as found': the robot as received; 'after compensation': compensated "
                "commands executed and measured again."
            )
        )
    blocks += _truncation_note(ctx)
    blocks.append(
        Table.simple(
            "sign-off",
            "Sign-off",
            ("role", "name", "signature", "date"),
            [
                ("Operator", meta.get("operator"), "_" * 22, "____-__-__"),
                ("Reviewer", meta.get("reviewer"), "_" * 22, "____-__-__"),
            ],
        )
    )
    blocks.append(
        Paragraph(
            f"Issued {iso_datetime(created_utc)} by metro {software_version()}. This certificate "
            "shall not be reproduced except in full. Input file checksums: appendix "
            "Provenance."
        )
    )
    return Section("certificate", f"Test certificate {number}", tuple(blocks))
