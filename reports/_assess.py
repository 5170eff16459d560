"""Page 1's results: every specification limit assessed, or not assessed and why; the verdict.

:func:`assessments` turns the measured characteristics (:func:`reports.characteristics`)
and the specification into one :class:`reports.Assessment` per limit and robot state;
without a specification, the headline characteristics with "no limit".  The
statement of conformity (:func:`verdict`) is made from the same list, so it never
claims what a row does not show.
"""

from __future__ import annotations

import math

from ._characteristics import Result, headline
from ._context import AS_FOUND, AS_LEFT, Context, group_of
from ._model import NOT_ASSESSED, Assessment, Paragraph
from ._spec import CHARACTERISTICS, FAIL, NOT_PROVEN, PASS


def robot_states(ctx: Context, results: list[Result]) -> list[str]:
    """Return the robot states page 1 reports: ``as found`` and, where measured, ``after compensation``."""
    present = {group_of(r) for r in ctx.inputs.runs} | {r.group for r in results}
    return [g for g in (AS_FOUND, AS_LEFT) if g in present] or [AS_FOUND]


def compensation_source(ctx: Context, run_name: str) -> str:
    """``dual-loop compensation of run sine_x_20``: what a measured run after compensation executed."""
    attrs = ctx.run(run_name).attrs
    source = attrs.get("compensated_from")
    if not source:
        return ""
    method = str(attrs.get("compensation_method") or "") or next(
        (p.method for p in ctx.inputs.compensation if p.after == run_name and p.method), "")
    how = f"{method} compensation" if method else "compensation (method not recorded)"
    return f"{how} of run {source}"


def _why_not_assessed(ctx: Context, key: str, group: str) -> str:
    """Why no value of ``key`` was measured in the runs of ``group``, in a few words."""
    runs = [r for r in ctx.inputs.runs if group_of(r) == group]
    if not runs:
        return f"no run {group}"
    poses = [r.name for r in runs if r.name in ctx.poses]
    paths = [r.name for r in runs if r.name in ctx.paths]
    if key.startswith(("AP_", "RP_")):
        why = ("no pose run: ISO 9283, 7.2 needs repeated visits to commanded poses"
               + ("; the runs are trajectories" if paths else "")) if not poses else \
            "not computable from the pose runs"
    elif key.startswith(("AT_", "RT_")):
        why = ("no trajectory run repeated over cycles (ISO 9283, 8)"
               + ("; the runs are pose runs" if poses else "")) if not paths else \
            "not computable from the trajectory runs"
    else:
        why = "no run with both commanded and measured poses"
    problems = [f"run {r.name}: {ctx.problems[r.name]}" for r in runs if r.name in ctx.problems]
    if problems:
        why += " (" + "; ".join(problems[:2]) + ("; …" if len(problems) > 2 else "") + ")"
    return why


def assessments(ctx: Context, results: list[Result]) -> list[Assessment]:
    """One row per limit (catalogue order) and robot state: assessed, or not assessed with the reason.

    Without a specification: the headline characteristics measured (position,
    a pose test's orientation), decision "no limit".  Numbers are recorded in
    ``ctx.num`` under ``certificate-results/<state>/<key>/value|U|limit``.

    Parameters
    ----------
    ctx : Context
    results : list of Result

    Returns
    -------
    list of Assessment
    """
    found = {(r.group, r.key): r for r in results}
    spec = ctx.spec
    if spec.empty:
        keys = list(dict.fromkeys(r.key for r in headline(results, set())))
    else:
        keys = [k for k in CHARACTERISTICS if k in spec.limits]
    out = []
    for key in keys:
        info = CHARACTERISTICS[key]
        limit = spec.limits.get(key)
        for group in robot_states(ctx, results):
            k = f"certificate-results/{group}/{key}"
            limit_text = "—" if limit is None else f"{limit:g}"
            if limit is not None:
                ctx.num.values[f"{k}/limit"] = limit_text
            r = found.get((group, key))
            if r is None:
                out.append(Assessment(key, info.label, group, info.unit, limit, math.nan, math.nan, "—", "—",
                                      limit_text, NOT_ASSESSED, _why_not_assessed(ctx, key, group)))
                continue
            value_text, u_text = ctx.num.measurement(k, r.value, r.expanded_u, r.unit)
            out.append(Assessment(key, info.label, group, info.unit, limit, r.value, r.expanded_u, value_text,
                                  u_text, limit_text, r.decision.outcome or "no limit", "", r.run, r.cycles,
                                  compensation_source(ctx, r.run)))
    return out


def _names(items: list[Assessment], most: int = 4) -> str:
    """Name the characteristics; past ``most``, give their number (the results table names them)."""
    names = list(dict.fromkeys(a.characteristic for a in items))
    if len(names) <= most:
        return ", ".join(names)
    return f"{len(names)} characteristics (see the results)"


def verdict(ctx: Context, rows: list[Assessment]) -> Paragraph:
    """Return the statement of conformity, one clause per robot state; names in words, never keys.

    A limit not assessed keeps a state from "conforms": the clause says which are
    missing.  The clause after compensation names the compensation and the measured
    runs it comes from.
    """
    if ctx.spec.empty:
        return Paragraph("No specification was given: the values are reported without a conformity decision.",
                         "verdict")
    specified = [a for a in rows if a.limit is not None]
    if not any(a.assessed for a in specified):
        return Paragraph("No specified limit could be assessed from the runs of this campaign (reasons in "
                         "the results table): no conformity decision.", "verdict")
    clauses = []
    for group in dict.fromkeys(a.group for a in specified):
        mine = [a for a in specified if a.group == group]
        by = {o: [a for a in mine if a.decision == o] for o in (PASS, FAIL, NOT_PROVEN, NOT_ASSESSED)}
        missing = (f"; not assessed: {_names(by[NOT_ASSESSED], 2)}" if len(by[NOT_ASSESSED]) <= 2 else
                   f"; {len(by[NOT_ASSESSED])} not assessed") if by[NOT_ASSESSED] else ""
        if len(by[NOT_ASSESSED]) == len(mine):
            text = f"not assessed ({_names(mine, 2)})"
        elif by[FAIL]:
            verb = "fails" if len(by[FAIL]) == 1 else "fail"
            text = f"does not conform ({_names(by[FAIL])} {verb}{missing})"
        elif by[NOT_PROVEN]:
            text = (f"conformity not proven ({_names(by[NOT_PROVEN])} within the uncertainty of the "
                    f"limit{missing})")
        elif by[NOT_ASSESSED]:
            text = (f"conformity with the whole specification not established: the {len(by[PASS])} assessed "
                    f"characteristic(s) pass{missing}")
        else:
            text = f"conforms (all {len(mine)} specified characteristics pass)"
        label = group[0].upper() + group[1:]
        if group == AS_LEFT:
            label += _compensation_clause(ctx)
        clauses.append(f"{label}: {text}")
    return Paragraph(". ".join(clauses) + ".", "verdict")


def _compensation_clause(ctx: Context) -> str:
    """`` (dual-loop compensation, worst of 6 measured runs)``: what the state after compensation is."""
    runs = [r.name for r in ctx.inputs.runs if group_of(r) == AS_LEFT]
    methods = list(dict.fromkeys(compensation_source(ctx, name).split(" of run ")[0] for name in runs))
    return f" ({', '.join(methods)}, worst of {len(runs)} measured run{'s' if len(runs) > 1 else ''})"
