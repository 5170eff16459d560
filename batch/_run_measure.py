"""The runner's per-run steps: campaign metadata, prune, and ingest + pose of every run on the executor.

Each worker measures its run and writes it into the campaign itself (its run files in
parallel with the other workers', the index update under the campaign lock); the runner
records the step and the run's summary.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

from metro.core import software_version

from ._context import (
    _RECIPE,
    CALIBRATED_FILE,
    RESIDUAL_MODEL_FILE,
    _blocked,
    _Context,
    _one_line,
    _stored_groups,
)
from ._exceptions import BatchError
from ._executors import DaskExecutor, LocalExecutor
from ._results import StepOutcome
from ._run_spec import RunSpec
from ._state import StepState, sha256_json
from ._steps import MeasureTask, TargetIds, measure_run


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
