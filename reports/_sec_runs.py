"""Appendix: details per run (frames used, error statistics, error figure) and provenance."""

from __future__ import annotations

import contextlib
import os
from typing import Any

import numpy as np
import tomllib

from metro.core import POSE_UNITS, software_version

from ._context import (
    DOF_HEADERS,
    DOF_KEYS,
    REFINED,
    Context,
    amplitude_mm,
    group_of,
    kind,
    missing_paragraphs,
    trajectory_text,
)
from ._format import iso_datetime, units_text
from ._inputs import RunInput
from ._model import Figure, KeyValues, Paragraph, Section, Table
from ._sec_certificate import assumption, robot_toml_of


def _flag_counts(run: RunInput, subset: np.ndarray) -> str:
    flags = run.flags[subset]
    parts = []
    for bit in sorted(int(b) for b in run.flag_reasons):
        count = int(np.count_nonzero(flags & np.uint32(bit)))
        if count:
            parts.append(f"{run.flag_reasons[bit]}: {count}")
    return "; ".join(parts)


def usable_text(run: RunInput) -> str:
    """How many frames the statistics use, and why the others are left out."""
    usable = run.usable
    text = f"{int(usable.sum())} of {run.n_frames} frames used"
    flagged = np.zeros(run.n_frames, dtype=bool) if run.flags is None else run.flags != 0
    excluded = ~usable & flagged
    if excluded.any():
        reasons = _flag_counts(run, excluded)
        text += f"; {int(excluded.sum())} flagged frame(s) excluded from every statistic" + (
            f" (flags: {reasons})" if reasons else ""
        )
    kept = usable & flagged
    if kept.any():
        reasons = _flag_counts(run, kept)
        text += f"; {int(kept.sum())} flagged frame(s) kept" + (f" (flags: {reasons})" if reasons else "")
    other = ~usable & ~flagged
    if other.any():
        text += f"; {int(other.sum())} frame(s) outside the commanded span or without a valid pose, excluded"
    return text + "."


def _magnification(radius_mm: float, peak_error_mm: float) -> float:
    """Return a round factor that makes the peak error about 15 % of the radius."""
    if peak_error_mm <= 0 or radius_mm <= 0:
        return 1.0
    raw = 0.15 * radius_mm / peak_error_mm
    exponent = np.floor(np.log10(raw))
    for mantissa in (5.0, 2.0, 1.0):
        if mantissa * 10**exponent <= raw:
            return float(max(1.0, mantissa * 10**exponent))
    return 1.0


def run_details(ctx: Context) -> Section:
    """One sub-block per run: what was used, the statistics, the error against time."""
    num = ctx.num
    blocks: list[Any] = []
    missing = []
    for run in ctx.inputs.runs:
        stats = ctx.stats.get(run.name)
        if stats is None:
            missing.append(
                f"run {run.name}: "
                + ("no poses" if run.measured is None else "no commanded trajectory, so no pose error")
            )
            continue
        source = run.attrs.get("compensated_from")
        loop = run.attrs.get("refinement_of")
        what = f"{trajectory_text(run)}, {group_of(run)}" + (
            f" (compensated command of run {source})" if source else ""
        ) + (f" {run.attrs.get('refinement_iteration')} of loop {loop}: the errors below are against the "
             "command it executed" if loop and group_of(run) == REFINED else "")
        blocks.append(Paragraph(f"Run {run.name} ({what}): {usable_text(run)}", "subheading"))
        rows = []
        for d, dof in enumerate(DOF_KEYS):
            unit = POSE_UNITS[d]
            key = f"errors/{run.name}/{dof}"
            rows.append(
                (
                    DOF_HEADERS[d],
                    num(f"{key}/rmse", stats.rmse[d], unit),
                    num(f"{key}/mae", stats.mae[d], unit),
                    num(f"{key}/max_ae", stats.max_ae[d], unit),
                    num(f"{key}/mean", stats.mean[d], unit),
                    num(f"{key}/std", stats.std[d], unit),
                )
            )
        blocks.append(
            Table.simple(
                f"errors-{run.name}",
                f"Run {run.name}: pose error statistics",
                ("DOF", "RMSE", "MAE", "max |error|", "mean", "std"),
                rows,
                f"error = measured − commanded over the {stats.n_frames} usable frames; std with n − 1.",
            )
        )
        blocks.append(
            Figure(
                f"error-{run.name}",
                f"Run {run.name}: measured pose error against time (excluded frames: red "
                "ticks on the time axis). Left: positions, right: orientations.",
                "group_series",
                {
                    "time_s": run.time_s,
                    "series": [("measured error", np.where(run.usable[:, None], run.error, np.nan))],
                    "flagged": ~run.usable,
                },
                (6.8, 2.3),
            )
        )
        if kind(run).startswith("circ"):
            ok = run.usable
            err = np.linalg.norm(run.error[ok, :2], axis=1)
            radius = amplitude_mm(run) or float(np.ptp(run.commanded[ok, 0])) / 2.0
            factor = _magnification(radius, float(err.max()) if err.size else 0.0)
            scale = f"the error magnified {factor:g} times" if factor > 1 else "the error at true scale"
            blocks.append(
                Figure(
                    f"xy-{run.name}",
                    f"Run {run.name}: xy path, commanded and measured with {scale} "
                    "(excluded frames leave gaps).",
                    "xy_path",
                    {
                        "commanded_xy": np.where(ok[:, None], run.commanded[:, :2], np.nan),
                        "measured_xy": np.where(ok[:, None], run.measured[:, :2], np.nan),
                        "magnification": factor,
                    },
                    (4.0, 3.6),
                )
            )
    blocks += missing_paragraphs(missing)
    return Section("runs", "Details per run", tuple(blocks), tuple(missing), appendix=True)


def robot_text(robot_toml: Any) -> str:
    """One line describing a robot TOML: name, joint radii, stroke, home pose."""
    if not robot_toml:
        return "not stated"

    try:
        data = tomllib.loads(str(robot_toml))
    except tomllib.TOMLDecodeError:
        return "stored (unreadable TOML)"
    robot = data.get("robot", {}) if isinstance(data.get("robot"), dict) else {}
    parts = [str(robot[k]) for k in ("name", "description") if isinstance(robot.get(k), str)]
    joints = data.get("joints", {})
    for key, label in (("base_mm", "base joint radius"), ("platform_mm", "platform joint radius")):
        try:
            radius = float(np.mean(np.linalg.norm(np.asarray(joints[key], dtype=float)[:, :2], axis=1)))
            parts.append(f"{label} {radius:.1f} mm")
        except (KeyError, ValueError, TypeError, IndexError):
            continue
    stroke = data.get("stroke", {})
    if "min_length_mm" in stroke and "max_length_mm" in stroke:
        parts.append(f"leg stroke {stroke['min_length_mm']:g}–{stroke['max_length_mm']:g} mm")
    home = data.get("home", {}).get("pose")
    if isinstance(home, list) and len(home) == 6:
        parts.append("home pose (" + ", ".join(f"{v:g}" for v in home) + ") mm, deg")
    return "; ".join(parts) if parts else "stored with the campaign"


_LABELS = {
    "constant_mm": "instrument constant a (µm)",
    "per_metre_mm": "distance term b (µm per m)",
    "interpretation": "the figures are",
    "use_export_sigmas": "per-target uncertainties from the export",
    "instrument": "instrument",
    "divisor": "divisor to a standard uncertainty",
}


def _input_files(ctx: Context) -> Table | None:
    """Each input file once (path and SHA-256), with what used it: the campaign or which runs.

    Paths are shown relative to the folder all of them share, named in the caption.
    """
    users: dict[tuple[str, str], list[str]] = {}
    for source in ctx.inputs.sources:
        # named when the report is made (campaign, model): relative to this working folder
        users.setdefault((os.path.abspath(source.path), source.sha256), []).append("campaign")
    run_names = [r.name for r in ctx.inputs.runs]
    for run in ctx.inputs.runs:
        for source in run.sources:
            names = users.setdefault((source.path, source.sha256), [])
            if run.name not in names:
                names.append(run.name)
    if not users:
        return None
    absolute = [path for path, _ in users if os.path.isabs(path)]
    root = ""
    if len(absolute) > 1:
        common = os.path.commonpath(absolute)
        root = common if common != os.sep and common not in absolute else ""
    rows = []
    for (path, sha256), names in users.items():
        runs_only = [n for n in names if n != "campaign"]
        if len(run_names) > 1 and runs_only == run_names:
            used = ["campaign"] * ("campaign" in names) + [f"all {len(run_names)} runs"]
        else:
            used = names
        shown = os.path.relpath(path, root) if root and os.path.isabs(path) else path
        rows.append((shown, sha256, ", ".join(used)))
    caption = "each file once, with the campaign or the runs that read it"
    if root:
        caption += f"; absolute paths are given relative to {root}"
    return Table.simple("input-files", "Input files", ("file", "SHA-256", "used by"), rows, caption + ".")


def provenance(ctx: Context, created_utc: str) -> Section:
    """Input files with SHA-256, campaign metadata and parameters, software."""
    meta = ctx.inputs.metadata
    runs = ctx.inputs.runs
    items = [
        ("Campaign file", ctx.inputs.campaign_path),
        ("Campaign created", iso_datetime(str(meta.get("created_utc", ""))) or "not stated"),
        ("Report created", iso_datetime(created_utc)),
        ("Robot description", robot_text(robot_toml_of(ctx.inputs))),
        ("Runs", ", ".join(r.name for r in runs) or "none"),
        ("Software", f"metro {software_version()}"),
    ]
    if ctx.spec.source:
        items.append(("Specification from", ctx.spec.source))
    for key, value in assumption(ctx).items():
        label = _LABELS.get(key, key.replace("_", " "))
        if isinstance(value, bool):
            value = "used" if value else "not used"
        elif key in ("constant_mm", "per_metre_mm"):
            with contextlib.suppress(TypeError, ValueError):
                value = f"{1000.0 * float(value):g}"
        items.append((f"Uncertainty assumption: {label}", units_text(str(value))))
    blocks: list[Any] = [KeyValues(tuple(items), "Campaign")]
    missing = []
    table = _input_files(ctx)
    if table is not None:
        blocks.append(table)
    else:
        missing.append("no input files with checksums are recorded")
    blocks += missing_paragraphs(missing)
    return Section("provenance", "Provenance", tuple(blocks), tuple(missing), appendix=True)
