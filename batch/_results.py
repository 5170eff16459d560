"""What a campaign run gives back: per-run rows, per-step outcomes, the summary table (summary.json)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class RunSummary:
    """One row of the summary table: measured values, and the model's prediction apart.

    Attributes
    ----------
    run : str
    roles : tuple of str
    frames, flagged : int or None
        Posed frames and frames with any flag set.
    measured_error_mm : float or None
        Measured: mean Euclidean position error |measured - desired| over valid frames, mm.
        The desired trajectory is the run's commands, the source run's desired trajectory
        for a compensated run, the loop's desired trajectory for a refinement run.
    predicted_residual_mm : float or None
        Predicted, not measured: the same after subtracting the model's predicted error
        (test runs), mm.
    status : str
        ``ok``, ``failed`` or ``pending`` (not processed).
    reason : str
        Why the run failed (``"ingest: ..."``), or notes.
    compensated_from : str
        For a run that executed a compensated command: the run it compensates.
    refinement : str
        For a run that executed an iteration of a refinement loop: the loop's name.
    iteration : int or None
        That iteration (0: the desired trajectory itself).
    """

    run: str
    roles: tuple[str, ...]
    frames: int | None
    flagged: int | None
    measured_error_mm: float | None
    predicted_residual_mm: float | None
    status: str
    reason: str = ""
    compensated_from: str = ""
    refinement: str = ""
    iteration: int | None = None

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> RunSummary:
        """Read a row of ``summary.json`` (also the older ``error_before_mm``/``error_after_mm`` keys)."""
        doc = dict(doc, roles=tuple(doc["roles"]))
        if "error_before_mm" in doc:
            doc["measured_error_mm"] = doc.pop("error_before_mm")
        if "error_after_mm" in doc:
            doc["predicted_residual_mm"] = doc.pop("error_after_mm")
        return cls(**doc)


@dataclass(frozen=True)
class StepOutcome:
    """What one step did in this invocation.

    Attributes
    ----------
    step : str
    status : str
        ``done`` (something computed), ``up to date`` (all skipped), ``failed``,
        ``partial`` (some runs failed), ``not in plan`` or ``blocked`` (an upstream
        step is missing or failed).
    detail : str
    computed, skipped, failed : int
        Counts of items (runs, models, reports).
    wall_s : float
        Seconds the step took in this invocation (ingest and pose share one figure).
    """

    step: str
    status: str
    detail: str = ""
    computed: int = 0
    skipped: int = 0
    failed: int = 0
    wall_s: float = 0.0


@dataclass(frozen=True)
class CampaignResult:
    """What ``run_campaign`` produced.

    Attributes
    ----------
    manifest : Path
    out_dir : Path
    campaign_path : Path or None
        The campaign HDF5.
    model_path : Path or None
    calibrated_path : Path or None
        The calibrated robot TOML.
    compensated : tuple of Path
    refined : tuple of Path
        The next command of each refinement loop.
    reports : tuple of Path
    runs : tuple of RunSummary
    steps : tuple of StepOutcome
    executor : str
    """

    manifest: Path
    out_dir: Path
    campaign_path: Path | None
    model_path: Path | None
    compensated: tuple[Path, ...]
    reports: tuple[Path, ...]
    runs: tuple[RunSummary, ...]
    steps: tuple[StepOutcome, ...]
    executor: str = ""
    calibrated_path: Path | None = None
    refined: tuple[Path, ...] = ()

    @property
    def ok(self) -> bool:
        """True when no run and no step failed."""
        return (not self.failed_runs
                and not any(s.status in ("failed", "partial") for s in self.steps))

    @property
    def failed_runs(self) -> tuple[RunSummary, ...]:
        """The runs that failed."""
        return tuple(r for r in self.runs if r.status == "failed")

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> CampaignResult:
        """Inverse of :meth:`to_dict` (reads ``summary.json``)."""
        def path(value: str | None) -> Path | None:
            return Path(value) if value else None

        return cls(manifest=Path(doc["manifest"]), out_dir=Path(doc["out_dir"]),
                   campaign_path=path(doc.get("campaign")), model_path=path(doc.get("model")),
                   compensated=tuple(Path(p) for p in doc.get("compensated", [])),
                   reports=tuple(Path(p) for p in doc.get("reports", [])),
                   runs=tuple(RunSummary.from_dict(r) for r in doc["runs"]),
                   steps=tuple(StepOutcome(**s) for s in doc["steps"]),
                   executor=doc.get("executor", ""), calibrated_path=path(doc.get("calibrated")),
                   refined=tuple(Path(p) for p in doc.get("refined", [])))

    def to_dict(self) -> dict[str, Any]:
        """Return the result as JSON-serialisable data (``summary.json``)."""
        return {
            "manifest": str(self.manifest), "out_dir": str(self.out_dir),
            "campaign": str(self.campaign_path) if self.campaign_path else None,
            "model": str(self.model_path) if self.model_path else None,
            "calibrated": str(self.calibrated_path) if self.calibrated_path else None,
            "compensated": [str(p) for p in self.compensated],
            "refined": [str(p) for p in self.refined],
            "reports": [str(p) for p in self.reports],
            "ok": self.ok, "executor": self.executor,
            "runs": [dict(vars(r), roles=list(r.roles)) for r in self.runs],
            "steps": [vars(s) for s in self.steps],
        }


def _fmt(value: float | int | None, spec: str = "") -> str:
    return "-" if value is None else format(value, spec)


def _role_text(row: RunSummary) -> str:
    if row.compensated_from:
        return f"compensated {row.compensated_from}"
    roles = ",".join(row.roles)
    if row.refinement:
        loop = f"refine {row.refinement}"
        return f"{roles},{loop}" if roles else loop
    return roles or "-"


def format_summary(result: CampaignResult) -> str:
    """Render the step list and the per-run summary table as plain text.

    The table holds measured errors only (desired vs achieved, per run and refinement
    iteration); the model's predicted residual, where there is one, stands in its own
    column labelled as a prediction.

    Parameters
    ----------
    result : CampaignResult

    Returns
    -------
    str
    """
    lines = ["Steps:"]
    width = max(len(s.step) for s in result.steps) if result.steps else 0
    for step in result.steps:
        counts = f" ({step.computed} computed, {step.skipped} up to date, {step.failed} failed)" \
            if step.computed + step.skipped + step.failed else ""
        detail = f": {step.detail}" if step.detail else ""
        wall = f" [{step.wall_s:.1f} s]" if step.wall_s >= 0.05 else ""
        lines.append(f"  {step.step:<{width}}  {step.status}{counts}{wall}{detail}")
    header = ("run", "role", "iteration", "frames", "flagged", "measured error mm",
              "predicted residual mm (model)", "status")
    rows = [(r.run, _role_text(r), _fmt(r.iteration), _fmt(r.frames), _fmt(r.flagged),
             _fmt(r.measured_error_mm, ".4f"), _fmt(r.predicted_residual_mm, ".4f"),
             {"ok": "ok", "failed": f"FAILED: {r.reason}"}.get(r.status, f"{r.status}: {r.reason}"))
            for r in result.runs]
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    right = {2, 3, 4, 5, 6}

    def line(cells: tuple[str, ...]) -> str:
        out = []
        for i, cell in enumerate(cells):
            last = i == len(cells) - 1
            out.append(cell if last else (cell.rjust(widths[i]) if i in right else cell.ljust(widths[i])))
        return "  ".join(out).rstrip()

    lines += ["", line(header), line(tuple("-" * w for w in widths))]
    lines += [line(row) for row in rows]
    lines.append("")
    lines.append("measured error = mean Euclidean position error |measured - desired| over valid frames "
                 "(measured); predicted residual = what the model predicts would remain once its "
                 "predicted error is removed (a prediction, not a measurement).")
    if any(r.compensated_from for r in result.runs):
        lines.append("A 'compensated X' run executed the compensated command of run X: its error is "
                     "measured against X's desired trajectory (the accuracy achieved).")
    if any(r.refinement for r in result.runs):
        lines.append("A 'refine L' run executed iteration k of refinement loop L: its error is measured "
                     "against L's desired trajectory, not against the command it executed.")
    failed = result.failed_runs
    if failed:
        lines.append(f"{len(failed)} of {len(result.runs)} run(s) FAILED: "
                     + "; ".join(f"{r.run} ({r.reason})" for r in failed))
    return "\n".join(lines)
