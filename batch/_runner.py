"""The campaign runner: ingest → pose → train → evaluate → compensate → refine → report.

Per-run steps run on an executor (in-process, a local process pool or Dask); the
runner is the only writer of the outputs and stores each result as it arrives.
Every step records the hash of its inputs (``state.json``, see ``_state``) after
its outputs are written, so a rerun skips what is up to date and a killed run is
completed by rerunning it.  Outputs under ``OUT``::

    campaign.h5                 the campaign HDF5 (metrology.Campaign)
    calibrated_robot.toml       the calibrated robot (plan.calibration)
    model.pt                    the trained error model (plan.model)
    compensated/<run>.<method>.csv  compensated commanded trajectories
    refined/<loop>.it<k>.csv    refined commands of each refinement loop (+ .lineage.json)
    reports/campaign.html|.pdf  the campaign report (+ campaign.dcc.xml, its DCC)
    summary.json                the summary table as data
    state.json                  step records (input hashes)
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from metro.core import atomic_path, file_sha256, software_version

from ._exceptions import BatchError, CampaignInterrupted
from ._executors import DaskExecutor, LocalExecutor
from ._manifest import STEPS, Manifest, RunSpec
from ._state import StepState, sha256_json
from ._steps import MeasureTask, TargetIds, measure_run

CAMPAIGN_FILE = "campaign.h5"
MODEL_FILE = "model.pt"
RESIDUAL_MODEL_FILE = "model_residual.pt"
CALIBRATED_FILE = "calibrated_robot.toml"
SUMMARY_FILE = "summary.json"
# Bump when a step's recipe changes in a way its inputs do not show.
_RECIPE = {"metadata": 1, "ingest": 2, "pose": 2, "calibrate": 1, "train": 1, "evaluate": 1,
           "compensate": 1, "refine": 1, "report": 2, "train residual": 1}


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


@contextlib.contextmanager
def _locked(out_dir: Path) -> Iterator[None]:
    out_dir.mkdir(parents=True, exist_ok=True)
    with (out_dir / ".lock").open("w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BatchError(f"{out_dir}: another `metro campaign run` is writing this folder") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _remove_stale_temporaries(out_dir: Path) -> None:
    # A process killed inside atomic_path leaves its temporary sibling behind: only those
    # (named by atomic_path, their process gone) are removed, never anyone else's files.
    from metro.core import remove_stale_temporaries

    for folder in (out_dir, out_dir / "reports", out_dir / "compensated"):
        remove_stale_temporaries(folder, folder=True)


class _Progress:
    """A tqdm bar per step on stderr (silent when ``enabled`` is false)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def bar(self, desc: str, total: int, unit: str = "run") -> Any:
        from tqdm import tqdm

        # disable=None turns the bars off when stderr is no terminal (batch logs stay clean)
        return tqdm(total=total, desc=f"{desc:<12}", unit=unit, disable=None if self.enabled else True,
                    file=sys.stderr, leave=True, dynamic_ncols=True)


@dataclass
class _Context:
    manifest: Manifest
    out_dir: Path
    state: StepState
    force: bool
    progress: _Progress
    file_hashes: dict[Path, str] = field(default_factory=dict)
    run_hash: dict[tuple[str, str], str] = field(default_factory=dict)
    run_info: dict[str, dict[str, Any]] = field(default_factory=dict)
    run_failure: dict[str, str] = field(default_factory=dict)
    outcomes: list[StepOutcome] = field(default_factory=list)
    step: str = "the campaign metadata"  # the step in progress (the interrupt line names it)

    @property
    def campaign_path(self) -> Path:
        return self.out_dir / CAMPAIGN_FILE

    def file_hash(self, path: Path | None) -> str | None:
        if path is None:
            return None
        if path not in self.file_hashes:
            self.file_hashes[path] = file_sha256(path) if path.exists() else "missing"
        return self.file_hashes[path]

    def current(self, step: str, run: str | None, digest: str) -> dict[str, Any] | None:
        return None if self.force else self.state.current(step, run, digest)

    def planned(self, step: str) -> bool:
        return step in self.manifest.plan.steps

    def fail_run(self, run: str, step: str, reason: str) -> None:
        self.run_failure.setdefault(run, f"{step}: {reason}")


def _output_hashes(*paths: Path) -> dict[str, str]:
    """SHA-256 of a step's output files, recorded with the step (checked by :func:`_intact`)."""
    return {path.name: file_sha256(path) for path in paths if path.exists()}


def _intact(record: dict[str, Any] | None, *paths: Path) -> bool:
    """Tell whether a current step record's output files exist with the SHA-256 recorded at write.

    A truncated or edited output is not up to date, however current its record.
    """
    if not record or not all(path.exists() for path in paths):
        return False
    hashes = record.get("outputs")
    return hashes is not None and all(hashes.get(path.name) == file_sha256(path) for path in paths)


def _stored_groups(campaign_path: Path) -> set[str]:
    """Every group path of the campaign (to check that recorded outputs still exist)."""
    from metro import metrology

    if not campaign_path.exists():
        return set()
    return metrology.Campaign(campaign_path).group_paths()


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    message = text[0] if text else ""
    from metro.core import MetroError

    if isinstance(exc, MetroError | OSError):
        return message or type(exc).__name__
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


def run_campaign(manifest: Manifest | str | os.PathLike[str], out_dir: str | os.PathLike[str] | None = None,
                 *, executor: LocalExecutor | DaskExecutor | None = None, force: bool = False,
                 progress: bool | Any = False) -> CampaignResult:
    """Run (or resume) a campaign: every available step of the manifest's plan.

    Parameters
    ----------
    manifest : Manifest or path-like
        The campaign manifest (a path is loaded with :meth:`Manifest.from_toml`).
    out_dir : path-like, optional
        Output folder; default ``out/<campaign name>`` in the current folder.
    executor : LocalExecutor or DaskExecutor, optional
        Where the per-run steps run; default in-process.
    force : bool
        Redo every step even when its record is up to date.
    progress : bool or object with ``bar(desc, total, unit)``
        Show a progress bar per step on stderr (``True``: a tqdm bar on a terminal);
        or a factory of bars (the CLI's, which also writes plain lines to a log).

    Returns
    -------
    CampaignResult
        Per-run rows and per-step outcomes; ``result.ok`` is false when any run or
        step failed (the other runs are complete).
    """
    if not isinstance(manifest, Manifest):
        manifest = Manifest.from_toml(manifest)
    from ._checks import check_plan

    check_plan(manifest)  # what a run would reject after ingest and pose, refused before any work
    out = Path(out_dir) if out_dir is not None else Path("out") / manifest.campaign.name
    out = out.resolve()
    executor = executor or LocalExecutor(jobs=1)
    with _locked(out):
        _remove_stale_temporaries(out)
        ctx = _Context(manifest=manifest, out_dir=out, state=StepState(out), force=force,
                       progress=progress if hasattr(progress, "bar") else _Progress(bool(progress)))
        try:
            return _run_steps(ctx, executor)
        except CampaignInterrupted:
            raise
        except KeyboardInterrupt:  # Ctrl-C: the writes in progress were abandoned, say what is kept
            raise CampaignInterrupted(out, ctx.step, _kept(ctx)) from None


def _run_steps(ctx: _Context, executor: LocalExecutor | DaskExecutor) -> CampaignResult:
    """Run every step of the plan in order, then write ``summary.json`` (:func:`run_campaign`'s body)."""
    manifest, out = ctx.manifest, ctx.out_dir
    campaign_path = _step_metadata(ctx)
    with _timed(ctx, "prune"):
        _step_prune(ctx)
    with _timed(ctx, "ingest and pose"):
        _step_measure(ctx, executor)
    with _timed(ctx, "calibrate"):
        calibrated_path = _step_calibrate(ctx)
    with _timed(ctx, "train"):
        model_path = _step_train(ctx)
    with _timed(ctx, "evaluate"):
        predictions = _step_evaluate(ctx, model_path)
    with _timed(ctx, "train residual"):
        residual_path = _step_train_residual(ctx, calibrated_path)
    with _timed(ctx, "compensate"):
        compensated = _step_compensate(ctx, model_path, calibrated_path, residual_path)
    with _timed(ctx, "refine"):
        refined = _step_refine(ctx)
    with _timed(ctx, "report"):
        reports = _step_report(ctx, model_path)
    ctx.step = "the summary"
    result = CampaignResult(
        manifest=manifest.path, out_dir=out, campaign_path=campaign_path,
        model_path=model_path, calibrated_path=calibrated_path, compensated=tuple(compensated),
        refined=tuple(refined), reports=tuple(reports),
        runs=tuple(_run_summaries(ctx, predictions)), steps=tuple(ctx.outcomes),
        executor=executor.description)
    with atomic_path(out / SUMMARY_FILE) as tmp:
        tmp.write_text(json.dumps(result.to_dict(), indent=1) + "\n", encoding="utf-8")
    return result


#: what a step's items are called in the interrupt line
_ITEM_UNITS = {"ingest": "run", "pose": "run", "evaluate": "run", "compensate": "command",
               "refine": "iteration"}


def _count(n: int, unit: str) -> str:
    return f"{n} {unit}" + ("" if n == 1 else "s")


def _kept(ctx: _Context) -> tuple[str, ...]:
    """List what is stored and recorded when Ctrl-C ended the run: completed steps, measured runs."""
    kept: list[str] = []
    total = len(ctx.manifest.runs)
    outcomes = {o.step: o for o in ctx.outcomes}
    for outcome in ctx.outcomes:
        if outcome.status not in ("done", "up to date", "partial") or outcome.step == "prune":
            continue
        if outcome.step == "pose" and "ingest" in outcomes:
            continue  # said with ingest
        items = outcome.computed + outcome.skipped
        name = "ingest and pose" if outcome.step == "ingest" and "pose" in outcomes else outcome.step
        unit = _ITEM_UNITS.get(outcome.step)
        kept.append(f"{name} ({_count(items, unit)})" if unit else name)
    if ctx.step == "ingest and pose":
        runs = [r.name for r in ctx.manifest.runs if r.name in ctx.run_info]
        if runs:
            names = f" ({', '.join(runs)})" if len(runs) <= 5 else ""
            what = "ingest and pose" if ctx.planned("pose") else "ingest"
            kept.append(f"{what} of {len(runs)} of {_count(total, 'run')}{names}")
    return tuple(kept)


@contextlib.contextmanager
def _timed(ctx: _Context, step: str) -> Iterator[None]:
    """Name ``step`` as the one in progress; set ``wall_s`` on the first outcome it appends."""
    ctx.step = step
    first = len(ctx.outcomes)
    start = time.perf_counter()
    yield
    if len(ctx.outcomes) > first:
        ctx.outcomes[first] = dataclasses.replace(ctx.outcomes[first],
                                                  wall_s=round(time.perf_counter() - start, 3))


# --------------------------------------------------------------------- steps
def _blocked(ctx: _Context, step: str, needs: tuple[str, ...] = ()) -> str | None:
    """Return why ``step`` cannot run now (and record the outcome), or None."""
    if not ctx.planned(step):
        ctx.outcomes.append(StepOutcome(step, "not in plan"))
        return "not in plan"
    for need in needs:
        done = {o.step: o for o in ctx.outcomes}.get(need)
        if done is None or done.status in ("not in plan", "blocked", "failed"):
            why = f"needs step {need} ({done.status if done else 'not run'})"
            ctx.outcomes.append(StepOutcome(step, "blocked", why))
            return why
    return None


def _step_metadata(ctx: _Context) -> Path:
    manifest = ctx.manifest
    from metro import metrology

    metadata = manifest.metadata()
    for key, path in (("robot_toml", manifest.robot), ("layout_toml", manifest.layout)):
        if path is not None and path.exists():
            metadata[key] = path.read_text(encoding="utf-8")
    digest = sha256_json({"recipe": _RECIPE["metadata"], "metadata": metadata,
                          "version": software_version()})
    camp = metrology.Campaign(ctx.campaign_path)
    if ctx.current("metadata", None, digest) and camp.exists():
        return ctx.campaign_path
    if camp.exists() and not ctx.force:
        camp.update_metadata(metadata)
    else:
        # --force starts a fresh file: runs that left the manifest leave the campaign too,
        # but never runs the runner did not make (no step record): those are refused by name.
        if camp.exists():
            named = {r.name for r in manifest.runs}
            foreign = [n for n in camp.run_names()
                       if n not in named and StepState.key("ingest", n) not in ctx.state.records]
            if foreign:
                raise BatchError(f"{ctx.campaign_path}: holds run(s) not made by this manifest's runs "
                                    f"({', '.join(foreign)}); starting afresh would delete them: move the "
                                    f"campaign file away or remove those runs first")
        metrology.Campaign.create(ctx.campaign_path, metadata, overwrite=True)
        ctx.state.records.clear()
    ctx.state.record("metadata", None, digest)
    return ctx.campaign_path


def _ingest_digest(ctx: _Context, run: RunSpec) -> str:
    return sha256_json({
        "recipe": _RECIPE["ingest"], "version": software_version(),
        "files": [ctx.file_hash(f) for f in run.files], "format": run.format,
        "format_options": run.format_options, "commands": ctx.file_hash(run.commands),
        "truth": ctx.file_hash(run.truth), "roles": run.roles, "trajectory": run.trajectory,
        "compensated_from": run.compensated_from, "compensation_method": run.compensation_method,
        "refinement": None if run.refinement is None else {
            "name": run.refinement.name, "iteration": run.refinement.iteration},
        # (only when given: the records of target runs stay current)
        **({"bodies": [run.platform_body, run.base_body]} if run.platform_body is not None else {})})


def _pose_digest(ctx: _Context, run: RunSpec, ingest_digest: str) -> str:
    manifest = ctx.manifest
    return sha256_json({
        "recipe": _RECIPE["pose"], "ingest": ingest_digest, "layout": ctx.file_hash(manifest.layout),
        "robot": ctx.file_hash(manifest.robot), "instrument": manifest.instrument.as_dict(),
        "pose": vars(manifest.plan.pose), "align": run.align})


def _step_measure(ctx: _Context, executor: LocalExecutor | DaskExecutor) -> None:
    if _blocked(ctx, "ingest"):
        if ctx.planned("pose"):
            _blocked(ctx, "pose", ("ingest",))
        return
    from metro import metrology

    manifest = ctx.manifest
    do_pose = ctx.planned("pose")
    target_ids = TargetIds.from_layout_toml(manifest.layout) if manifest.layout else None
    campaign = metrology.Campaign(ctx.campaign_path)
    stored = set(campaign.run_names())
    # Runs that left the manifest leave the campaign: its content follows the manifest. Only
    # runs this runner made (with a step record) are touched; others (`metro ingest`) are kept.
    for name in sorted(stored - {r.name for r in manifest.runs}):
        if StepState.key("ingest", name) in ctx.state.records:
            _drop_run(campaign, name, stored)
    tasks: list[tuple[RunSpec, str, str | None]] = []
    skipped = 0
    for run in manifest.runs:
        ingest_digest = _ingest_digest(ctx, run)
        pose_digest = _pose_digest(ctx, run, ingest_digest) if do_pose else None
        ctx.run_hash[("ingest", run.name)] = ingest_digest
        if pose_digest:
            ctx.run_hash[("pose", run.name)] = pose_digest
        last = ("pose", pose_digest) if pose_digest else ("ingest", ingest_digest)
        record = ctx.current(last[0], run.name, last[1])
        if record is not None and run.name in stored:
            ctx.run_info[run.name] = dict(record.get("summary", {}))
            skipped += 1
        else:
            tasks.append((run, ingest_digest, pose_digest))
    failed = 0
    # Each worker writes its own run into the campaign (its run files at the same time as the
    # other workers', only the index update under the lock) and returns the run's summary:
    # the data never travels back to this process. Step records follow each stored run.
    task_objects = [MeasureTask(run=run, target_ids=target_ids, layout=manifest.layout,
                                robot=manifest.robot,
                                instrument=manifest.instrument, pose=manifest.plan.pose,
                                do_pose=do_pose, campaign=campaign.path) for run, _, _ in tasks]
    pending: list[tuple[Any, str, str | None]] = []  # (StoredRun, digests)

    def flush() -> None:
        if not pending:
            return
        for m, ingest_digest, pose_digest in pending:
            stored.add(m.run)
            summary = m.summary
            ctx.run_info[m.run] = summary
            ctx.state.record("ingest", m.run, ingest_digest, summary=summary)
            if pose_digest:
                ctx.state.record("pose", m.run, pose_digest, summary=summary)
        pending.clear()

    # closing: an interrupt stops the workers here, not when the generator is collected at exit
    with ctx.progress.bar("ingest+pose", len(tasks)) as bar, \
            contextlib.closing(executor.map_unordered(measure_run, task_objects)) as results:
        for index, result in results:
            run, ingest_digest, pose_digest = tasks[index]
            if isinstance(result, BaseException):
                failed += 1
                reason = _one_line(result)
                _drop_run(campaign, run.name, stored)
                step = _failed_step(result)
                ctx.fail_run(run.name, step, reason)
                ctx.state.forget("pose", run.name)
                ctx.state.record("ingest", run.name, ingest_digest, status="failed",
                                 reason=f"{step}: {reason}")
            else:
                pending.append((result, ingest_digest, pose_digest))
                flush()  # the worker stored the run: its step records follow at once
            bar.update(1)
        flush()
    computed = len(tasks) - failed
    status = "done" if computed else ("up to date" if not failed else "failed")
    if failed and computed + skipped:
        status = "partial"
    detail = f"on {executor.description}" if tasks else ""
    ctx.outcomes.append(StepOutcome("ingest", status, detail, computed, skipped, failed))
    if ctx.planned("pose"):
        ctx.outcomes.append(StepOutcome("pose", status, "with ingest, per run", computed, skipped, failed))


def _failed_step(exc: BaseException) -> str:
    return getattr(exc, "step", "ingest")


def _step_prune(ctx: _Context) -> None:
    """Remove what this folder's runner made for an earlier plan that the current plan no longer makes.

    Only outputs with a step record of this output folder are candidates (never a group a
    user added by hand): compensated commands of methods no longer planned or of runs no
    longer compensated, predictions of another model kind or of runs no longer evaluated,
    the calibration when the plan has none, the residual model when no method needs it.
    Left in the campaign they would be reported as results of this plan. Their groups go
    in one atomic rewrite, their files and records with them; an outcome line ``prune``
    lists them (no line when nothing went).
    """
    if ctx.campaign_path is None or not ctx.campaign_path.exists() or not ctx.state.records:
        return
    plan, manifest = ctx.manifest.plan, ctx.manifest
    methods = set(plan.compensation.methods) if plan.compensation is not None else set()
    compensated = {r.name for r in manifest.runs_with_role("compensate") if r.commands is not None}
    kind = plan.model.kind if plan.model is not None else None
    evaluated = {r.name for r in (*manifest.runs_with_role("test"), *manifest.runs_with_role("compensate"))}
    groups, files, records = [], [], []
    for key, record in sorted(ctx.state.records.items()):
        step, _, name = key.partition("/")
        if step == "compensate":
            run, _, method = name.rpartition(".")
            if method not in methods or run not in compensated:
                groups.append(f"compensation/{run}/{method}")
                files.append(ctx.out_dir / "compensated" / f"{name}.csv")
                records.append((step, name))
        elif step == "evaluate" and record.get("model_kind") is not None:  # older records: kind unknown
            if record["model_kind"] != kind or name not in evaluated:
                groups.append(f"runs/{name}/predictions/{record['model_kind']}")
                records.append((step, name))
        elif step == "calibrate" and plan.calibration is None:
            groups.append("calibration/campaign")
            files.append(ctx.out_dir / CALIBRATED_FILE)
            records.append((step, None))
        elif step == "train-residual" and "calibrated+residual" not in methods:
            files.append(ctx.out_dir / RESIDUAL_MODEL_FILE)
            records.append((step, None))
    if not records:
        return
    from metro import metrology

    stored = _stored_groups(ctx.campaign_path)
    present = [g for g in groups if g in stored]
    if present:
        metrology.Campaign(ctx.campaign_path).delete([f"/{g}" for g in present])
    for path in files:
        path.unlink(missing_ok=True)
    for step, name in records:
        ctx.state.forget(step, name)
    removed = present + [p.name for p in files if p.name in (RESIDUAL_MODEL_FILE, CALIBRATED_FILE)]
    listed = ", ".join(removed) if removed else "records only"
    ctx.outcomes.append(StepOutcome("prune", "done", f"removed outputs of an earlier plan: {listed}",
                                    computed=len(records)))


def _drop_run(campaign: Any, name: str, stored: set[str]) -> None:
    """Remove a run whose inputs now fail, so no stale data stays in the campaign."""
    if name in stored:
        campaign.delete_run(name)
        stored.discard(name)




def _good_runs(ctx: _Context, role: str) -> list[RunSpec]:
    return [r for r in ctx.manifest.runs_with_role(role)
            if r.name not in ctx.run_failure and ("pose", r.name) in ctx.run_hash]


def _step_calibrate(ctx: _Context) -> Path | None:
    if _blocked(ctx, "calibrate", ("ingest", "pose")):
        return None
    from ._steps import calibrate_robot

    plan = ctx.manifest.plan.calibration
    runs = _good_runs(ctx, "train")
    held = _good_runs(ctx, "test") if plan.validate else []
    if not runs:
        ctx.outcomes.append(StepOutcome("calibrate", "failed", "no training run was ingested and posed",
                                        failed=1))
        return None
    digest = sha256_json({"recipe": _RECIPE["calibrate"], "version": software_version(),
                          "runs": {r.name: ctx.run_hash[("pose", r.name)] for r in runs},
                          "validate": {r.name: ctx.run_hash[("pose", r.name)] for r in held},
                          "robot": ctx.file_hash(ctx.manifest.robot), "plan": vars(plan)})
    target = ctx.out_dir / CALIBRATED_FILE
    record = ctx.current("calibrate", None, digest)
    if _intact(record, target) and "calibration/campaign" in _stored_groups(ctx.campaign_path):
        ctx.run_hash[("calibrate", "")] = digest
        ctx.outcomes.append(StepOutcome("calibrate", "up to date", record.get("detail", ""), skipped=1))
        return target
    with ctx.progress.bar("calibrate", 1, unit="robot") as bar:
        try:
            detail = calibrate_robot(ctx.campaign_path, [r.name for r in runs], [r.name for r in held],
                                     ctx.manifest.robot, plan, target)
        except Exception as exc:  # noqa: BLE001 - reported in the summary
            ctx.state.forget("calibrate")
            ctx.outcomes.append(StepOutcome("calibrate", "failed", _one_line(exc), failed=1))
            return None
        bar.update(1)
    ctx.state.record("calibrate", None, digest, detail=detail, outputs=_output_hashes(target))
    ctx.run_hash[("calibrate", "")] = digest
    ctx.outcomes.append(StepOutcome("calibrate", "done", detail, computed=1))
    return target


def _train_digest(ctx: _Context, train_runs: list[RunSpec]) -> str:
    plan = ctx.manifest.plan.model
    return sha256_json({"recipe": _RECIPE["train"], "version": software_version(),
                        "runs": {r.name: ctx.run_hash[("pose", r.name)] for r in train_runs},
                        "model": vars(plan)})


def _step_train(ctx: _Context) -> Path | None:
    if _blocked(ctx, "train", ("ingest", "pose")):
        return None
    from ._steps import train_model

    train_runs = _good_runs(ctx, "train")
    if not train_runs:
        ctx.outcomes.append(StepOutcome("train", "failed", "no training run was ingested and posed",
                                        failed=1))
        return None
    digest = _train_digest(ctx, train_runs)
    model_path = ctx.out_dir / MODEL_FILE
    if _intact(ctx.current("train", None, digest), model_path):
        ctx.run_hash[("train", "")] = digest
        ctx.outcomes.append(StepOutcome("train", "up to date", skipped=1))
        return model_path
    with ctx.progress.bar("train", 1, unit="model") as bar:
        try:
            detail = train_model(ctx.campaign_path, [r.name for r in train_runs],
                                 ctx.manifest.plan.model, model_path)
        except Exception as exc:  # noqa: BLE001 - reported in the summary
            ctx.state.forget("train")
            ctx.outcomes.append(StepOutcome("train", "failed", _one_line(exc), failed=1))
            return None
        bar.update(1)
    ctx.state.record("train", None, digest, runs=[r.name for r in train_runs],
                     outputs=_output_hashes(model_path))
    ctx.run_hash[("train", "")] = digest
    ctx.outcomes.append(StepOutcome("train", "done", detail, computed=1))
    return model_path


def _step_evaluate(ctx: _Context, model_path: Path | None) -> dict[str, float | None]:
    after: dict[str, float | None] = {}
    if _blocked(ctx, "evaluate", ("train",)) or model_path is None:
        return after
    from ._steps import evaluate_runs

    runs = _good_runs(ctx, "test") + [r for r in _good_runs(ctx, "compensate")
                                      if not r.has_role("test")]
    todo, skipped = [], 0
    digests = {}
    groups = _stored_groups(ctx.campaign_path)
    kind = ctx.manifest.plan.model.kind
    for run in runs:
        digests[run.name] = sha256_json({"recipe": _RECIPE["evaluate"],
                                         "train": ctx.run_hash[("train", "")],
                                         "pose": ctx.run_hash[("pose", run.name)]})
        record = ctx.current("evaluate", run.name, digests[run.name])
        if record is not None and f"runs/{run.name}/predictions/{kind}" in groups:
            after[run.name] = record.get("error_after_mm")
            skipped += 1
        else:
            todo.append(run)
    failed = 0
    if todo:
        with ctx.progress.bar("evaluate", len(todo)) as bar:
            try:
                results = evaluate_runs(ctx.campaign_path, model_path, [r.name for r in todo])
            except Exception as exc:  # noqa: BLE001 - reported in the summary
                ctx.outcomes.append(StepOutcome("evaluate", "failed", _one_line(exc),
                                                skipped=skipped, failed=len(todo)))
                return after
            for run in todo:
                value = results.get(run.name)
                after[run.name] = value
                ctx.state.record("evaluate", run.name, digests[run.name], error_after_mm=value,
                                 model_kind=kind)
                bar.update(1)
    status = "done" if todo else "up to date"
    ctx.outcomes.append(StepOutcome("evaluate", status, "", len(todo), skipped, failed))
    return after


def _step_train_residual(ctx: _Context, calibrated: Path | None) -> Path | None:
    """Train the residual model of ``calibrated+residual`` (only when that method is planned).

    Trained like the plan's model, on the training runs' errors minus what the calibrated
    robot predicts for their commands; its own outcome line ``train residual``.
    """
    plan = ctx.manifest.plan
    if plan.compensation is None or "calibrated+residual" not in plan.compensation.methods:
        return None
    step = "train residual"
    if not (ctx.planned("train") and ctx.planned("compensate")):
        ctx.outcomes.append(StepOutcome(step, "not in plan", "needs steps train and compensate"))
        return None
    if calibrated is None or ("calibrate", "") not in ctx.run_hash:
        ctx.outcomes.append(StepOutcome(step, "blocked", "needs step calibrate"))
        return None
    from ._steps import train_residual_model

    train_runs = _good_runs(ctx, "train")
    digest = sha256_json({"recipe": _RECIPE["train residual"], "version": software_version(),
                          "calibrate": ctx.run_hash[("calibrate", "")],
                          "runs": {r.name: ctx.run_hash[("pose", r.name)] for r in train_runs},
                          "model": vars(plan.model)})
    target = ctx.out_dir / RESIDUAL_MODEL_FILE
    if _intact(ctx.current("train-residual", None, digest), target):
        ctx.run_hash[("train-residual", "")] = digest
        ctx.outcomes.append(StepOutcome(step, "up to date", skipped=1))
        return target
    with ctx.progress.bar(step, 1, unit="model") as bar:
        try:
            detail = train_residual_model(ctx.campaign_path, [r.name for r in train_runs], plan.model,
                                          ctx.manifest.robot, calibrated, target)
        except Exception as exc:  # noqa: BLE001 - reported in the summary
            ctx.state.forget("train-residual")
            ctx.outcomes.append(StepOutcome(step, "failed", _one_line(exc), failed=1))
            return None
        bar.update(1)
    ctx.state.record("train-residual", None, digest, runs=[r.name for r in train_runs],
                     outputs=_output_hashes(target))
    ctx.run_hash[("train-residual", "")] = digest
    ctx.outcomes.append(StepOutcome(step, "done", detail, computed=1))
    return target


def _step_compensate(ctx: _Context, model_path: Path | None, calibrated: Path | None,
                     residual: Path | None = None) -> list[Path]:
    paths: list[Path] = []
    if _blocked(ctx, "compensate", ("train",)) or model_path is None:
        return paths
    from ._steps import compensate_run

    plan = ctx.manifest.plan.compensation
    computed = skipped = failed = 0
    runs = [r for r in _good_runs(ctx, "compensate") if r.commands is not None]
    jobs = [(run, method) for run in runs for method in plan.methods]
    reasons = []
    groups = _stored_groups(ctx.campaign_path)
    with ctx.progress.bar("compensate", len(jobs), unit="command") as bar:
        for run, method in jobs:
            target = ctx.out_dir / "compensated" / f"{run.name}.{method}.csv"
            source = {"calibrated": ("calibrate", ""), "calibrated+residual": ("train-residual", "")}.get(
                method, ("train", ""))
            digest = sha256_json({"recipe": _RECIPE["compensate"], "model": ctx.run_hash.get(source),
                                  "commands": ctx.file_hash(run.commands),
                                  "robot": ctx.file_hash(ctx.manifest.robot), "method": method,
                                  "options": plan.options})
            if (_intact(ctx.current("compensate", f"{run.name}.{method}", digest), target)
                    and f"compensation/{run.name}/{method}" in groups):
                skipped += 1
            else:
                try:
                    if method == "calibrated+residual" and residual is None:
                        raise BatchError("needs the residual model (step train residual)")
                    compensate_run(ctx.campaign_path, residual if method == "calibrated+residual"
                                   else model_path, run.name, run.commands, method, plan.options,
                                   ctx.manifest.robot, target, calibrated)
                except Exception as exc:  # noqa: BLE001 - reported in the summary
                    failed += 1
                    reasons.append(f"{run.name}/{method}: {_one_line(exc)}")
                    ctx.state.forget("compensate", f"{run.name}.{method}")
                    bar.update(1)
                    continue
                ctx.state.record("compensate", f"{run.name}.{method}", digest,
                                 outputs=_output_hashes(target))
                computed += 1
            paths.append(target)
            bar.update(1)
    status = "failed" if failed and not (computed + skipped) else "partial" if failed else \
        "done" if computed else "up to date"
    detail = "; ".join(reasons) if reasons else ("no run has role 'compensate' with commands"
                                                 if not jobs else "")
    ctx.outcomes.append(StepOutcome("compensate", status, detail, computed, skipped, failed))
    return paths


def _step_refine(ctx: _Context) -> list[Path]:
    """Compute the next command of each refinement loop from its measured iterations.

    Every measured iteration is refined in order (iteration k's run gives the command of
    iteration k + 1 and its record under ``/refinement/<loop>``), so the campaign holds the
    whole history; the command after the last measured iteration is the loop's next one.
    """
    loops: dict[str, list[RunSpec]] = {}
    for run in ctx.manifest.runs:
        if run.refinement is not None:
            loops.setdefault(run.refinement.name, []).append(run)
    if _blocked(ctx, "refine", ("ingest", "pose")) or not loops:
        return []
    from metro import models
    from metro.workflows import refine_run

    plan = ctx.manifest.plan.refinement
    paths: list[Path] = []
    computed = skipped = failed = 0
    details, reasons = [], []
    groups = _stored_groups(ctx.campaign_path)
    with ctx.progress.bar("refine", sum(len(v) for v in loops.values()), unit="iteration") as bar:
        for loop, runs in loops.items():
            runs = sorted(runs, key=lambda r: r.refinement.iteration)
            desired = runs[0].refinement.desired
            measured: list[tuple[int, float]] = []
            for run in runs:
                k = run.refinement.iteration
                target = ctx.out_dir / "refined" / f"{loop}.it{k + 1}.csv"
                if run.name in ctx.run_failure or ("pose", run.name) not in ctx.run_hash:
                    failed += 1
                    reasons.append(f"{loop} iteration {k}: run {run.name} was not measured")
                    bar.update(1)
                    continue
                digest = sha256_json({"recipe": _RECIPE["refine"], "version": software_version(),
                                      "pose": ctx.run_hash[("pose", run.name)],
                                      "desired": ctx.file_hash(desired),
                                      "robot": ctx.file_hash(ctx.manifest.robot), "gain": plan.gain,
                                      "before": [ctx.run_hash.get(("pose", r.name)) for r in runs
                                                 if r.refinement.iteration < k]})
                record = ctx.current("refine", f"{loop}.{k}", digest)
                if (record is not None and target.exists()
                        and f"refinement/{loop}/iteration_{k + 1}" in groups):
                    skipped += 1
                    mean = record.get("measured_error_mm")
                else:
                    try:
                        out = refine_run(ctx.campaign_path, run.name, desired, target,
                                         config=models.RefineConfig(gain=plan.gain),
                                         robot=ctx.manifest.robot, name=loop)
                    except Exception as exc:  # noqa: BLE001 - reported in the summary
                        failed += 1
                        reasons.append(f"{loop} iteration {k} ({run.name}): {_one_line(exc)}")
                        ctx.state.forget("refine", f"{loop}.{k}")
                        bar.update(1)
                        continue
                    mean = out.result.stats.mean_position_mm
                    ctx.state.record("refine", f"{loop}.{k}", digest, measured_error_mm=mean,
                                     verdict=out.result.status)
                    computed += 1
                ctx.run_info.setdefault(run.name, {})["error_vs_desired_mm"] = mean
                measured.append((k, mean))
                paths.append(target)
                bar.update(1)
            if measured:
                trend = " -> ".join(f"it{k} {m:.4f}" for k, m in measured)
                details.append(f"{loop}: measured mean error {trend} mm; next command "
                               f"refined/{loop}.it{measured[-1][0] + 1}.csv")
    status = "failed" if failed and not (computed + skipped) else "partial" if failed else \
        "done" if computed else "up to date"
    ctx.outcomes.append(StepOutcome("refine", status, "; ".join(reasons + details), computed, skipped,
                                    failed))
    return paths


def _step_report(ctx: _Context, model_path: Path | None) -> list[Path]:
    if _blocked(ctx, "report", ("ingest",)):
        return []
    from ._steps import build_reports

    plan = ctx.manifest.plan.report
    stem = ctx.out_dir / "reports" / "campaign"
    targets = [stem.with_suffix(f".{fmt}") for fmt in plan.formats]
    upstream = {k[0] + "/" + k[1]: v for k, v in sorted(ctx.run_hash.items())}
    evaluated = {k: v for k, v in ctx.state.records.items()
                 if k.startswith(("evaluate/", "compensate/"))}
    digest = sha256_json({"recipe": _RECIPE["report"], "upstream": upstream,
                          "evaluated": {k: v.get("hash") for k, v in sorted(evaluated.items())},
                          "failed": sorted(ctx.run_failure), "plan": vars(plan),
                          "model": model_path is not None})
    record = ctx.current("report", None, digest)
    dcc = stem.with_name(stem.name + ".dcc.xml")  # beside the PDF when the campaign states what a DCC needs
    if record and dcc.name in (record.get("outputs") or {}):
        targets.append(dcc)
    if _intact(record, *targets):
        ctx.outcomes.append(StepOutcome("report", "up to date", skipped=1))
        return targets
    with ctx.progress.bar("report", 1, unit="report") as bar:
        try:
            written = build_reports(ctx.campaign_path, stem, plan, model_path,
                                    [r.name for r in ctx.manifest.runs if r.name not in ctx.run_failure])
        except Exception as exc:  # noqa: BLE001 - reported in the summary
            ctx.state.forget("report")
            ctx.outcomes.append(StepOutcome("report", "failed", _one_line(exc), failed=1))
            return []
        bar.update(1)
    ctx.state.record("report", None, digest, outputs=_output_hashes(*written))
    ctx.outcomes.append(StepOutcome("report", "done", computed=1))
    return written


def _run_summaries(ctx: _Context, after: dict[str, float | None]) -> list[RunSummary]:
    rows = []
    for run in ctx.manifest.runs:
        info = ctx.run_info.get(run.name, {})
        failure = ctx.run_failure.get(run.name)
        status, reason = ("failed", failure) if failure else ("ok", "")
        if not failure and run.name not in ctx.run_info:
            status, reason = "pending", "not processed"
        measured = info.get("error_mm")
        if run.refinement is not None:
            # the stored errors are measured - executed command; the loop is scored against its desired
            measured = info.get("error_vs_desired_mm")
        rows.append(RunSummary(run=run.name, roles=run.roles, frames=info.get("frames"),
                               flagged=info.get("flagged"), measured_error_mm=measured,
                               predicted_residual_mm=after.get(run.name), status=status, reason=reason,
                               compensated_from=run.compensated_from or "",
                               refinement=run.refinement.name if run.refinement else "",
                               iteration=run.refinement.iteration if run.refinement else None))
    return rows


__all__ = ["STEPS", "CampaignResult", "RunSummary", "StepOutcome", "format_summary", "run_campaign"]
