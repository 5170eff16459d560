"""The campaign runner: ingest → pose → train → evaluate → compensate → refine → report.

Per-run steps run on an executor (in-process, a local process pool or Dask), and each
worker stores the run it measured into the campaign (``_run_measure``); the campaign-level
steps (``_campaign_steps``) run here. What a run returns is ``_results``; the state the
steps share (output names, locks, records) is ``_context``.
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

import json
import os
from pathlib import Path
from typing import Any

from metro.core import atomic_path

from ._campaign_steps import (
    _run_summaries,
    _step_calibrate,
    _step_compensate,
    _step_evaluate,
    _step_refine,
    _step_report,
    _step_train,
    _step_train_residual,
)
from ._context import SUMMARY_FILE, _Context, _kept, _locked, _Progress, _remove_stale_temporaries, _timed
from ._exceptions import CampaignInterrupted
from ._executors import DaskExecutor, LocalExecutor
from ._manifest import Manifest
from ._plan import STEPS
from ._results import CampaignResult, RunSummary, StepOutcome, format_summary
from ._run_measure import _step_measure, _step_metadata, _step_prune
from ._state import StepState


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


__all__ = ["STEPS", "CampaignResult", "RunSummary", "StepOutcome", "format_summary", "run_campaign"]
