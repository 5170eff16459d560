"""The campaign-level steps of the runner: calibrate, train, evaluate, compensate, refine, report."""

from __future__ import annotations

from pathlib import Path

from metro.core import software_version

from ._context import (
    _RECIPE,
    CALIBRATED_FILE,
    MODEL_FILE,
    RESIDUAL_MODEL_FILE,
    _blocked,
    _Context,
    _intact,
    _one_line,
    _output_hashes,
    _stored_groups,
)
from ._exceptions import BatchError
from ._results import RunSummary, StepOutcome
from ._run_spec import RunSpec
from ._state import sha256_json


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
