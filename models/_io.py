"""Outputs of trained models: the metrics JSON and a training summary."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from metro.core import atomic_path

from ._evaluate import EvaluationResult

if TYPE_CHECKING:  # the predictor needs torch (models/__init__.py loads it on first use)
    from ._predictor import Predictor


def write_metrics_json(result: EvaluationResult, path: str | Path) -> Path:
    """Write ``result.to_json_dict()`` atomically (NaN written as null).

    Parameters
    ----------
    result : EvaluationResult
    path : str or Path

    Returns
    -------
    Path
    """
    def clean(value: object) -> object:
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, float) and value != value:
            return None
        return value

    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(clean(result.to_json_dict()), indent=2) + "\n", encoding="utf-8")
    return path


def training_summary(predictor: Predictor) -> str:
    """Describe in a few lines what was trained.

    Parameters
    ----------
    predictor : Predictor

    Returns
    -------
    str
    """
    history = predictor.history
    lines = [f"model {predictor.kind} trained on {', '.join(predictor.training_runs)} "
             f"(seed {predictor.seed})"]
    dropped = predictor.kind == "recommended" and not history.residual_net_kept
    if history.epochs_run:
        kept = "the network was dropped" if dropped else f"kept epoch {history.best_epoch}"
        lines.append(f"  {history.epochs_run} of {predictor.config.epochs} epochs in {history.wall_s:.1f} s; "
                     f"{kept}; final train loss {history.train_loss[-1]:.4g}"
                     + (f", validation loss {history.validation_loss[-1]:.4g}"
                        if history.validation_loss else ""))
    scores = history.validation_mae_mm_deg
    labels = [label for label in ("base", "base+net", "final") if f"{label} position_mm" in scores]
    for label in labels:
        lines.append(f"  validation MAE ({label}): position {scores[f'{label} position_mm']:.5f} mm, "
                     f"orientation {scores[f'{label} orientation_deg']:.5f} deg (mean over x, y, z and "
                     f"over alpha, beta, gamma)")
    if scores and not labels:  # a checkpoint of an older metro: one number over mm and deg
        lines.append("  validation MAE: not shown (this checkpoint stores it averaged over mm and deg; "
                     "retrain to see position and orientation apart)")
    if predictor.kind == "recommended":
        lines.append("  residual network " + ("kept: it lowered the validation MAE of the regression base"
                                              if history.residual_net_kept else
                                              "dropped: it did not lower the validation MAE of the "
                                              "regression base, which predicts alone"))
    return "\n".join(lines)
