"""Read a campaign file (metrology.Campaign) into :class:`reports.ReportInputs`.

What is read (docs/hdf5-layout.md, docs/architecture.md):

- ``/metadata`` and the root ``created_utc``;
- per run: ``errors`` (measured, commanded, valid: the frames ``metro evaluate``
  scores), else ``poses`` alone; the pose flags, expanded uncertainty and
  covariance; ``truth``; stored ``predictions``; the ``provenance`` sources;
- ``/compensation/<run>/<method>`` (the model-predicted residual of a compensated
  command) and runs with the attribute ``compensated_from = "<run>"`` (a
  compensated command measured again);
- ``/calibration/<name>`` groups whose attribute ``summary`` holds
  ``kinematics.CalibrationResult.summary()``.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from metro import metrology, models
from metro.core import file_sha256

from ._exceptions import ReportError
from ._inputs import (
    CalibrationInput,
    CompensationPair,
    PredictedCompensation,
    ReportInputs,
    RunInput,
    SourceFile,
)

if TYPE_CHECKING:
    from metro.models import TrainingHistory


def _sources(attrs: dict) -> tuple[SourceFile, ...]:
    provenance = attrs.get("provenance") or {}
    if isinstance(provenance, str):
        try:
            provenance = json.loads(provenance)
        except json.JSONDecodeError:
            return ()
    out = []
    for item in provenance.get("sources", []) if isinstance(provenance, dict) else []:
        if isinstance(item, dict) and "path" in item:
            out.append(SourceFile(str(item["path"]), str(item.get("sha256", ""))))
    return tuple(out)


def _on_frames(series_frames: np.ndarray | None, pose_frames: np.ndarray, values: np.ndarray | None,
               n: int) -> np.ndarray | None:
    """Per-pose-frame values re-indexed onto the error series' frames."""
    if values is None:
        return None
    if values.shape[0] == n and (series_frames is None or np.array_equal(series_frames, pose_frames)):
        return values
    if series_frames is None:
        return None
    index = np.searchsorted(pose_frames, series_frames)
    index = np.clip(index, 0, len(pose_frames) - 1)
    if not np.array_equal(pose_frames[index], series_frames):
        return None
    return values[index]


def _run_input(data: Any) -> RunInput:
    errors, poses = data.errors, data.poses
    flags = reasons = u = cov = None
    if errors is not None:
        time_s = np.asarray(errors.time_s, dtype=float)
        measured = np.asarray(errors.measured, dtype=float)
        commanded = np.asarray(errors.commanded, dtype=float)
        valid = np.asarray(errors.valid, dtype=bool) & np.all(np.isfinite(commanded), axis=1)
        frames = None if errors.frame is None else np.asarray(errors.frame)
        if poses is not None:
            pose_frames = np.asarray(poses.frame)
            n = time_s.shape[0]
            flags = _on_frames(frames, pose_frames, poses.flags, n)
            u = _on_frames(frames, pose_frames, poses.expanded_uncertainty, n)
            cov = _on_frames(frames, pose_frames, poses.covariance, n)
            reasons = poses.flag_reasons
    elif poses is not None:
        time_s = np.asarray(poses.time_s, dtype=float)
        measured = np.asarray(poses.poses, dtype=float)
        commanded = None
        valid = np.asarray(poses.valid, dtype=bool)
        flags, u, cov, reasons = poses.flags, poses.expanded_uncertainty, poses.covariance, poses.flag_reasons
    else:
        return RunInput(name=data.name, attrs=dict(data.attrs), sources=_sources(data.attrs))
    truth = None
    if data.truth is not None and len(data.truth) > 1:
        truth = np.column_stack([np.interp(time_s, data.truth.time_s, data.truth.poses[:, j])
                                 for j in range(6)])
    predictions = {m: np.asarray(p, dtype=float) for m, p in data.predictions.items()
                   if np.shape(p) == (time_s.shape[0], 6)}
    parts = None
    if poses is not None and cov is not None:
        stored = (poses.parameters or {}).get("covariance_parts")
        parts = dict(stored) if isinstance(stored, dict) else None
    return RunInput(name=data.name, attrs=dict(data.attrs), time_s=time_s, measured=measured,
                    commanded=commanded, valid=valid, flags=flags, flag_reasons=dict(reasons or {}),
                    expanded_uncertainty=u, covariance=cov, truth=truth, predictions=predictions,
                    sources=_sources(data.attrs), covariance_parts=parts)


def _model_inputs(model: str | Path, runs: list[RunInput]) -> tuple[
        list[RunInput], tuple[str, TrainingHistory] | None, str, tuple[str, ...]]:
    """Predictions of a checkpoint on every run with errors, and its training history."""
    path = Path(model)
    if not path.is_file():
        raise ReportError(f"model {path}: no such file")
    predictor = models.load_predictor(path)
    name = f"{predictor.kind} ({path.name})"
    out = []
    for run in runs:
        if run.commanded is None:
            out.append(run)
            continue
        rows = np.flatnonzero(np.all(np.isfinite(run.commanded), axis=1))
        predicted = np.full((run.n_frames, 6), np.nan)
        if rows.size:
            predicted[rows] = predictor.predict(run.time_s[rows], run.commanded[rows])
        out.append(dataclasses.replace(run, predictions={**run.predictions, name: predicted}))
    history = (name, predictor.history) if predictor.history.train_loss else None
    return out, history, name, tuple(getattr(predictor, "training_runs", ()))


def _compensation(store: Any, names: list[str], runs: list[RunInput]) -> tuple[
        list[CompensationPair], list[PredictedCompensation]]:
    pairs = []
    for run in runs:
        source = run.attrs.get("compensated_from")
        if source and str(source) in names:
            pairs.append(CompensationPair(str(source), str(source), run.name,
                                          str(run.attrs.get("compensation_method", ""))))
    predicted = []
    try:
        group = store.read_group("/compensation")
    except metrology.CampaignError:
        return pairs, predicted
    keys = sorted({tuple(k.split("/")[:2]) for k in group.datasets if k.count("/") >= 2})
    for run_name, method in keys:
        if run_name not in names:
            continue
        prefix = f"{run_name}/{method}/"
        try:
            residual = np.asarray(group.datasets[prefix + "residual"], dtype=float)
            time_s = np.asarray(group.datasets[prefix + "time_s"], dtype=float)
        except KeyError:
            continue
        predicted.append(PredictedCompensation(run_name, method, time_s, residual))
    return pairs, predicted


def _calibration(store: Any) -> CalibrationInput | None:
    try:
        group = store.read_group("/calibration")
    except metrology.CampaignError:
        return None
    summary = group.attrs.get("summary")
    if summary is None:
        subgroups = sorted({k.split("/")[0] for k in group.datasets if "/" in k})
        for name in subgroups:
            summary = store.read_group(f"/calibration/{name}").attrs.get("summary")
            if summary is not None:
                break
    if summary is None:
        return None
    if isinstance(summary, str):
        summary = json.loads(summary)
    return CalibrationInput.from_summary(summary)


def inputs_from_campaign(campaign_path: str | Path, runs: Sequence[str] | None = None,
                         model: str | Path | None = None,
                         calibration: str | Path | None = None) -> ReportInputs:
    """Read everything a report shows from a campaign file.

    Parameters
    ----------
    campaign_path : str or Path
    runs : sequence of str, optional
        Runs to report (default: all, in file order).
    model : str or Path, optional
        A model checkpoint: its predictions on every run with commands are added
        (and its training curves).
    calibration : str or Path, optional
        A calibration summary JSON (``metro calibrate``) to report when the
        campaign holds none.

    Returns
    -------
    ReportInputs
    """
    path = Path(campaign_path)
    if not path.is_file():
        raise ReportError(f"{path}: no such campaign file")
    store = metrology.Campaign(path)
    try:
        known = store.run_names()
        metadata = dict(store.metadata())
        root = store.root_attrs()
    except metrology.MetrologyError as exc:
        raise ReportError(str(exc)) from None
    names = list(known) if runs is None else list(runs)
    missing = [n for n in names if n not in known]
    if missing:
        raise ReportError(f"{path}: no run {missing[0]!r} (runs: {', '.join(known) or 'none'})")
    metadata.setdefault("created_utc", root.get("created_utc", ""))
    run_inputs = [_run_input(store.read_run(n, parts=("poses", "commands", "errors", "truth",
                                                      "predictions"))) for n in names]
    sources = [SourceFile(str(path), file_sha256(path))]
    histories = []
    training: dict[str, tuple[str, ...]] = {}
    if model is not None:
        run_inputs, history, name, training_runs = _model_inputs(model, run_inputs)
        sources.append(SourceFile(str(model), file_sha256(model)))
        if history is not None:
            histories.append(history)
        training[name] = training_runs
    pairs, predicted = _compensation(store, names, run_inputs)
    cal = _calibration(store)
    if cal is None and calibration is not None:
        cal_path = Path(calibration)
        try:
            cal = CalibrationInput.from_summary(json.loads(cal_path.read_text(encoding="utf-8")))
        except FileNotFoundError:
            raise ReportError(f"calibration summary {cal_path}: no such file") from None
        except json.JSONDecodeError as exc:
            raise ReportError(f"{cal_path}: line {exc.lineno}: not valid JSON ({exc.msg})") from None
        sources.append(SourceFile(str(cal_path), file_sha256(cal_path)))
    # closed-loop refinement: each loop's measured iterations among the reported runs
    refinement = {desired: tuple(s for s in steps if s.run in names)
                  for desired, steps in metrology.refinement_history(store).items()}
    return ReportInputs(campaign_path=str(path), metadata=metadata, runs=tuple(run_inputs),
                        histories=tuple(histories), compensation=tuple(pairs),
                        predicted_compensation=tuple(predicted), calibration=cal,
                        sources=tuple(sources), training_runs=training,
                        refinement={k: v for k, v in refinement.items() if v})
