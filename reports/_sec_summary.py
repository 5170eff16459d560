"""The summary: every characteristic, warnings, the measured effect of compensation, error figures."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._characteristics import Result
from ._context import AS_FOUND, REFINED, Context, group_of, kind, missing_paragraphs, trajectory_text
from ._model import Figure, HeaderCell, Paragraph, Section, Table
from ._sec_certificate import results_table
from ._spec import CHARACTERISTICS
from ._warnings import report_warnings


def measured_compensation(ctx: Context) -> Table | None:
    """Before/after of compensated commands executed and measured again (no predictions)."""
    num = ctx.num
    rows = []
    for pair in ctx.inputs.compensation:
        before, after = ctx.stats.get(pair.before), ctx.stats.get(pair.after)
        if before is None or after is None:
            continue
        reduction = (
            100.0 * (1.0 - after.position_mae_mm / before.position_mae_mm)
            if before.position_mae_mm > 0
            else float("nan")
        )
        key = f"summary/compensation/{pair.before}/{pair.method or 'unnamed'}"
        rows.append(
            (
                trajectory_text(ctx.run(pair.before)),
                pair.method or "not recorded",
                f"{pair.before} → {pair.after}",
                num(f"{key}/before_mae_mm", before.position_mae_mm, "mm"),
                num(f"{key}/after_mae_mm", after.position_mae_mm, "mm"),
                num(f"{key}/before_max_mm", before.position_max_mm, "mm"),
                num(f"{key}/after_max_mm", after.position_max_mm, "mm"),
                num(f"{key}/reduction_pct", reduction, "%"),
            )
        )
    if not rows:
        return None
    header = (
        (
            HeaderCell("trajectory"),
            HeaderCell("method"),
            HeaderCell("measured runs"),
            HeaderCell("mean |e_p| (mm)", 2),
            HeaderCell("max |e_p| (mm)", 2),
            HeaderCell("reduction of"),
        ),
        (
            HeaderCell(""),
            HeaderCell(""),
            HeaderCell("before → after"),
            HeaderCell("before"),
            HeaderCell("after"),
            HeaderCell("before"),
            HeaderCell("after"),
            HeaderCell("the mean (%)"),
        ),
    )
    return Table(
        "summary-compensation",
        "Measured effect of compensation",
        header,
        tuple(rows),
        "|e_p|: Euclidean position error, measured − commanded (desired), over the usable frames; "
        "before and after both measured: the run as found and the run that executed its compensated command.",
    )


def _limit_for(ctx: Context, group_kind: str) -> tuple[float | None, str]:
    key = "AP_p_mm" if group_kind == "poses" else "AT_p_mm"
    limit = ctx.spec.limits.get(key)
    if limit is not None:
        return limit, f"{CHARACTERISTICS[key].label} limit {limit:g} mm"
    return None, ""


def error_figures(ctx: Context) -> list[Figure]:
    """One figure per group of runs (kind, as found or after compensation): |e_p| against time."""
    groups: dict[tuple[str, str], list[Any]] = {}
    for run in ctx.inputs.runs:
        if run.error is None or not run.usable.any():
            continue
        if group_of(run) == REFINED:  # its error is against its learnt command: refinement section
            continue
        g = "poses" if run.name in ctx.poses else (kind(run) or "other")
        groups.setdefault((g, group_of(run)), []).append(run)
    out = []
    for (g, state), runs in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1] != AS_FOUND)):
        limit, label = _limit_for(ctx, g)
        series = [
            (trajectory_text(r), r.time_s, np.where(r.usable, np.linalg.norm(r.error[:, :3], axis=1), np.nan))
            for r in runs
        ]
        what = "pose" if g == "poses" else g
        caption = (
            f"Position error |e_p| against time, {what} runs {state}"
            + (
                f"; dashed: the {label} (for scale: the limit applies to the barycentre over the "
                f"cycles, not to each frame)"
                if limit
                else ""
            )
            + "."
        )
        out.append(
            Figure(
                f"summary-error-{g}-{'found' if state == AS_FOUND else 'compensated'}",
                caption,
                "error_band",
                {"series": series, "limit": limit, "limit_label": label},
                (6.8, 2.4),
            )
        )
    return out


def summary(ctx: Context, results: list[Result]) -> Section:
    """Return the summary section."""
    blocks: list[Any] = []
    missing: list[str] = []
    warnings = report_warnings(ctx)
    for problem in warnings:
        blocks.append(Paragraph(f"Warning: {problem}.", "warning"))
    if results:
        blocks.append(
            results_table(
                ctx,
                results,
                "summary-results",
                "All measured characteristics (ISO 9283:1998 and the largest error per DOF)",
                with_run=True,
            )
        )

    else:
        missing.append("no run holds both commanded and measured poses over two or more cycles")
    table = measured_compensation(ctx)
    if table is not None:
        blocks.append(table)
    blocks.extend(error_figures(ctx))
    problems = [f"run {name}: {why}" for name, why in ctx.problems.items()]
    if problems:
        missing.append("no ISO 9283 characteristic for " + "; ".join(problems))
    without = [r.name for r in ctx.inputs.runs if r.name not in ctx.stats]
    if without:
        missing.append(f"no commanded trajectory (so no pose error) for run(s) {', '.join(without)}")
    blocks += missing_paragraphs(missing)
    return Section("summary", "Summary", tuple(blocks), tuple(missing))
