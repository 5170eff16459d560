"""Method (ISO 9283 characteristics per run) and the uncertainty budget (GUM)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._characteristics import Result
from ._context import DOF_TITLES, Context, missing_paragraphs, run_expanded_uncertainty
from ._format import units_text
from ._model import HeaderCell, KeyValues, Paragraph, Section, Table
from ._sec_certificate import accuracy_statement, assumption
from ._spec import CHARACTERISTICS

METHOD_TEXT = (
    "Pose characteristics after ISO 9283:1998, clause 7.2: for each commanded pose c visited n times, "
    "pose accuracy AP_p = |x̄ − c| (7.2.1), the distance of the barycentre x̄ of the n attained positions "
    "from the command, and AP_a = ā − a_c (likewise b, c); pose repeatability RP_l = l̄ + 3·S_l (7.2.2), "
    "with l the distances of the attained positions from their barycentre and S_l their sample standard "
    "deviation (n − 1), and RP_a = 3·S_a. Path characteristics after clauses 8.2 and 8.3: the path is "
    "repeated n times; for each of m points c_i of the commanded path the attained point of a cycle is "
    "where it crosses the plane through c_i normal to the path; path accuracy AT_p = max_i |b_i − c_i| "
    "with b_i the barycentre of the n attained points, path repeatability RT_p = max_i (l̄_i + 3·S_li). "
    "Orientation AT_a = max_i |ā_i − a_ci| and RT_a = max_i 3·S_ai (likewise b, c) use the attained "
    "orientation at the same points (by time in the cycle only where the position does not move). The "
    "worst pose or path point is reported; every recorded complete cycle is used, the first included."
)


def _path_tables(ctx: Context) -> list[Table]:
    num = ctx.num
    position, orientation = [], []
    for run in ctx.inputs.runs:
        path = ctx.paths.get(run.name)
        if path is None:
            continue
        key = f"iso9283/{run.name}"
        position.append(
            (
                run.name,
                num(f"{key}/cycles", path.cycles, "count"),
                num(f"{key}/normal_points", path.normal_points, "count"),
                num(f"{key}/period_s", path.period_s, "s"),
                num(f"{key}/at_p_normal_mm", path.at_p_normal_mm, "mm"),
                num(f"{key}/rt_p_normal_mm", path.rt_p_normal_mm, "mm"),
                num(f"{key}/at_p_mm", path.at_p_mm, "mm"),
                num(f"{key}/rt_p_mm", path.rt_p_mm, "mm"),
            )
        )
        by_plane = path.orientation_pairing == "normal plane"
        orientation.append(
            (
                run.name,
                "normal plane" if by_plane else "by time",
                num(f"{key}/orientation_points", path.normal_points if by_plane else path.points, "count"),
                *(
                    num(f"{key}/at_{n}_deg", v, "deg")
                    for n, v in zip("abc", path.at_orientation_deg, strict=True)
                ),
                *(
                    num(f"{key}/rt_{n}_deg", v, "deg")
                    for n, v in zip("abc", path.rt_orientation_deg, strict=True)
                ),
            )
        )
    if not position:
        return []
    header = (
        (
            HeaderCell("run"),
            HeaderCell("cycles n"),
            HeaderCell("points m"),
            HeaderCell("period (s)"),
            HeaderCell("ISO 9283 (mm)", 2),
            HeaderCell("paired by time (mm)", 2),
        ),
        (
            *(HeaderCell("") for _ in range(4)),
            HeaderCell("AT_p"),
            HeaderCell("RT_p"),
            HeaderCell("AT_p"),
            HeaderCell("RT_p"),
        ),
    )
    orient_header = (
        (HeaderCell("run"), HeaderCell("pairing"), HeaderCell("points m"), HeaderCell("AT (deg)", 3),
         HeaderCell("RT (deg)", 3)),
        (
            HeaderCell(""),
            HeaderCell(""),
            HeaderCell(""),
            HeaderCell("a (α)"),
            HeaderCell("b (β)"),
            HeaderCell("c (γ)"),
            HeaderCell("a (α)"),
            HeaderCell("b (β)"),
            HeaderCell("c (γ)"),
        ),
    )
    return [
        Table(
            "iso9283-path",
            "Path accuracy and repeatability per run, position",
            header,
            tuple(position),
            "ISO 9283: attained points in the plane normal to the path (lag along the path does not "
            "count); points m: path points crossed in every cycle (the turning points of a back-and-forth "
            "path have none). Paired by time: points paired by their time in the cycle, so lag along the "
            "path counts (the trajectory error the error models learn).",
        ),
        Table(
            "iso9283-path-orientation",
            "Path accuracy and repeatability per run, orientation",
            orient_header,
            tuple(orientation),
            "normal plane: the attained orientation where each cycle crosses the plane through c_i normal "
            "to the path, the same points as the position's AT_p and RT_p (ISO 9283 8.2, 8.3); by time: "
            "a path whose position does not move has no normal plane, its points are paired by their time "
            "in the cycle.",
        ),
    ]


def _pose_table(ctx: Context) -> Table | None:
    num = ctx.num
    rows = []
    for run in ctx.inputs.runs:
        pose = ctx.poses.get(run.name)
        if pose is None:
            continue
        for j in range(pose.poses):
            key = f"iso9283/{run.name}/P{j + 1}"
            rows.append(
                (
                    run.name if j == 0 else "",
                    f"P{j + 1}",
                    num(f"{key}/cycles", pose.cycles[j], "count"),
                    num(f"{key}/ap_p_mm", pose.ap_p_mm[j], "mm"),
                    num(f"{key}/rp_l_mm", pose.rp_l_mm[j], "mm"),
                    *(
                        num(f"{key}/ap_{n}_deg", pose.ap_orientation_deg[j, a], "deg")
                        for a, n in enumerate("abc")
                    ),
                    *(
                        num(f"{key}/rp_{n}_deg", pose.rp_orientation_deg[j, a], "deg")
                        for a, n in enumerate("abc")
                    ),
                )
            )
    if not rows:
        return None
    header = (
        (
            HeaderCell("run"),
            HeaderCell("pose"),
            HeaderCell("cycles n"),
            HeaderCell("AP_p (mm)"),
            HeaderCell("RP_l (mm)"),
            HeaderCell("AP orientation (deg)", 3),
            HeaderCell("RP orientation (deg)", 3),
        ),
        (
            *(HeaderCell("") for _ in range(5)),
            HeaderCell("a (α)"),
            HeaderCell("b (β)"),
            HeaderCell("c (γ)"),
            HeaderCell("a (α)"),
            HeaderCell("b (β)"),
            HeaderCell("c (γ)"),
        ),
    )
    return Table(
        "iso9283-pose",
        "Pose accuracy and repeatability per pose",
        header,
        tuple(rows),
        "AP_a, AP_b, AP_c signed (mean attained − commanded); a pose is a commanded pose visited "
        "at least twice; one visit = the consecutive frames at that command, averaged.",
    )


def method(ctx: Context) -> Section:
    """How the characteristics were obtained, per run."""
    blocks: list[Any] = [Paragraph(METHOD_TEXT)]
    missing = []
    pose_table = _pose_table(ctx)
    for table in ([pose_table] if pose_table is not None else []) + _path_tables(ctx):
        blocks.append(table)
    for name, why in ctx.problems.items():
        missing.append(f"run {name}: {why}")
    blocks += missing_paragraphs(missing)
    return Section("method", "Method: ISO 9283 characteristics per run", tuple(blocks), tuple(missing))


def _registration_text(ctx: Context) -> str:
    """Return how registration and alignment enter, in words (registered instrument poses named)."""
    registered = []
    for run in ctx.inputs.runs:
        provenance = run.attrs.get("pose_provenance")
        params = (provenance.get("parameters") or {}) if isinstance(provenance, dict) else {}
        if isinstance(params.get("registration"), dict):
            registered.append(run.name)
    text = "base frames fitted to the same targets: included in the pose covariance"
    if registered:
        text += (f"; run(s) {', '.join(registered)}: the instrument's poses registered to the robot by a "
                 "best fit to the commanded poses, the pose covariance carried through with the two "
                 "transforms held fixed; the transforms' own uncertainty (in the provenance) is not "
                 "included: it is one rigid transform for all poses (it changes AP, not RP), and the best "
                 "fit takes up the rigid part of the robot's error")
    return text


def _um(value_mm: float) -> float:
    return 1000.0 * value_mm


def budget(ctx: Context, results: list[Result]) -> Section:
    """Per-DOF pose uncertainty and the budget of each reported characteristic."""
    missing: list[str] = []
    tables = (_dof_table(ctx, missing), _budget_table(ctx, results))
    blocks: list[Any] = [_assumptions(ctx), *(t for t in tables if t is not None)]
    blocks += missing_paragraphs(missing)
    return Section("uncertainty", "Measurement uncertainty", tuple(blocks), tuple(missing))


def _assumptions(ctx: Context) -> KeyValues:
    """Return the assumptions of the uncertainty evaluation, one line each."""
    a = assumption(ctx)
    return KeyValues(
        (
            ("Instrument", f"{units_text(ctx.meta.get('instrument'))}: {accuracy_statement(ctx)}"
             if ctx.meta.get("instrument", default="") else accuracy_statement(ctx)),
            (
                "Per-target uncertainties from the export",
                "used where the export gives them"
                if a.get("use_export_sigmas")
                else "not used (the accuracy statement applies to every target)",
            ),
            (
                "Instrument terms",
                "the accuracy statement a + b·L is one standard uncertainty per target coordinate "
                "(L: the target's distance from the instrument); its two terms add linearly, so the "
                "budget shows the part of the pose variance due to a alone, to b·L alone, and their "
                "cross term (2·u_a·u_b for targets at one distance, correlation +1); these lines and "
                "the export's per-target uncertainties are parts of the same pose covariance and "
                "combine in quadrature to it. Where the poses were derived without this split "
                "(older campaigns, Monte Carlo propagation, an instrument's own 6-DoF poses) the "
                "budget shows one instrument line",
            ),
            (
                "Target fit residuals",
                "the residuals of the circle or layout fits, against the stated target uncertainty: "
                "s0² = Σ(r/σ)² / ν over the usable frames (ν degrees of freedom); when s0² exceeds the "
                "95 % quantile of χ²/ν the targets scatter more than stated and (s0² − 1)·u² is added "
                "(type A); otherwise nothing is added",
            ),
            (
                "Propagation",
                "first order (JCGM 102) from the target coordinates through the circle fits, the "
                "base and platform frames and the pose: the 6×6 pose covariance of every frame",
            ),
            ("Registration and alignment", _registration_text(ctx)),
            (
                "Time base",
                "commands and poses share the clock of the recording; a time offset moves points "
                "along the path and does not change the ISO 9283 path characteristics",
            ),
            ("Model residual", "not applicable: no reported value depends on an error model"),
            ("Coverage factor", "k = 2 (about 95 % for a normal distribution); U = k·u_c"),
        ),
        "Assumptions",
    )


def _dof_table(ctx: Context, missing: list[str]) -> Table | None:
    """Return the median standard uncertainty per DOF of each run (a run without one: ``missing``)."""
    num = ctx.num
    rows = []
    for run in ctx.inputs.runs:
        u = run_expanded_uncertainty(run)
        if u is None:
            missing.append(f"run {run.name}: no pose uncertainty stored")
            continue
        ok = run.usable & np.all(np.isfinite(u), axis=1)
        if not ok.any():
            continue
        median = np.median(u[ok], axis=0) / 2.0
        key = f"uncertainty/{run.name}"
        rows.append(
            (
                run.name,
                *(
                    num(f"{key}/u/{d}", _um(median[d]) if d < 3 else median[d], "µm" if d < 3 else "deg")
                    for d in range(6)
                ),
            )
        )
    if not rows:
        return None
    return Table.simple(
        "uncertainty-dof",
        "Standard uncertainty u of the measured pose per DOF (median over the usable frames)",
        ("run", *(f"{t} (µm)" for t in DOF_TITLES[:3]), *(f"{t} (deg)" for t in DOF_TITLES[3:])),
        rows,
        "from the pose covariance; the expanded uncertainty is U = 2u.",
    )


def _budget_table(ctx: Context, results: list[Result]) -> Table | None:
    """Return the uncertainty budget (contributions, combined, expanded) of each characteristic."""
    num = ctx.num
    budget_rows = []
    for r in results:
        if r.key.startswith("max_error"):
            continue
        scale, unit = (1000.0, "µm") if r.unit == "mm" else (1.0, "deg")
        key = f"budget/{r.group}/{r.key}"
        # the symbol and the robot state on two lines of the first column: the contribution column
        # keeps the width for its words
        first = (CHARACTERISTICS[r.key].label, r.group)
        for i, c in enumerate(r.contributions):
            budget_rows.append(
                (
                    first[i] if i < len(first) else "",
                    c.name,
                    c.kind,
                    f"{num(f'{key}/{i}/u', scale * c.u, unit)} {unit}",
                    f"{c.sensitivity:g}",
                    f"{num(f'{key}/{i}/ci_u', scale * c.contribution, unit)} {unit}",
                )
            )
        budget_rows.append(
            (
                "",
                "combined u_c; U (k = 2)",
                "",
                f"{num(f'{key}/uc', scale * r.standard_u, unit)} {unit}",
                "",
                f"U = {num(f'{key}/U', scale * r.expanded_u, unit)} {unit}",
            )
        )
    if not budget_rows:
        return None
    return Table.simple(
        "uncertainty-budget",
        "Uncertainty budget of each reported characteristic",
        ("characteristic, robot state", "contribution", "type", "u(x_i)", "c_i", "|c_i|·u(x_i)"),
        budget_rows,
        "instrument: the pose uncertainty in its worst direction (per DOF for orientation), split "
        "into the accuracy statement's terms a, b·L (L: mean target distance) and their cross term "
        "where the poses store the split, taken as fully correlated between cycles (averaging does "
        "not reduce it); target fit residuals: s0² = Σ(r/σ)²/ν, nothing added when consistent "
        "with the statement (χ² test, 95 %), else (s0² − 1)·u²; cycles: for AP and AT the "
        "standard uncertainty of the barycentre, sqrt(Σ l² / (3 n (n − 1))); for RP and RT that "
        "of l̄ + 3·S_l, S_l·sqrt(1/n + 9/(2(n − 1))). Contributions uncorrelated, combined in "
        "quadrature.",
    )
