"""Trajectory-error predictors (CNN-GRU, GRU, baselines), training, evaluation, compensation maths.

Reading campaigns and files is the job of :mod:`workflows`; models never imports metrology.

>>> from metro.models import ModelConfig
>>> ModelConfig.for_kind("cnn-gru").gru_units
6

Torch is imported in this one place, and only when it is needed: the names of
:data:`_NEEDS_TORCH` (the network, training, the predictor and its checkpoints) are
loaded from their modules on first use (``core.lazy_exports``: a module ``__getattr__``,
PEP 562). Importing ``metro.models`` (and so ``metro.workflows``, ``metro.reports`` ...)
costs no torch import (about 3 s), so commands that load or train no model start fast; code that
needs a model writes ``models.load_predictor(...)`` / ``models.train(...)`` at the
call, never ``from metro.models import train`` at module level (tests/test_cold_start.py
checks which commands import torch).
"""

from typing import TYPE_CHECKING

from metro.core import lazy_exports

from ._baselines import LinearBase
from ._compensation import (
    COMPENSATION_METHODS,
    DUAL_LOOP_FORMS,
    CompensationConfig,
    CompensationError,
    CompensationResult,
    KinematicErrorModel,
    SinusoidFit,
    SumErrorModel,
    check_within_stroke,
    compensate,
    estimate_frequency_hz,
    fit_sinusoid,
)
from ._config import MODEL_KINDS, ModelConfig, TrainingOptions, config_from_sources, parse_int_list
from ._dataset import (
    Normalisation,
    RunSeries,
    SplitIndices,
    base_features,
    causal_windows,
    input_features,
    split_runs,
)
from ._evaluate import EvaluationResult, RunEvaluation, Scores, evaluate
from ._exceptions import ModelError
from ._io import training_summary, write_metrics_json
from ._refine import (
    REFINE_STATUSES,
    ErrorStats,
    RefineConfig,
    RefineError,
    RefinementResult,
    check_time_base,
    detect_period_samples,
    plant_jacobian,
    pose_fingerprint,
    refine_command,
)

#: name -> module of the names that import torch (loaded on first use, core.lazy_exports)
_NEEDS_TORCH: dict[str, str] = {
    "SequenceNet": "._nets",
    "Predictor": "._predictor",
    "TrainingHistory": "._predictor",
    "CHECKPOINT_SCHEMA": "._checkpoint",
    "CHECKPOINT_SCHEMA_VERSION": "._checkpoint",
    "load_predictor": "._checkpoint",
    "save_predictor": "._checkpoint",
    "fit_network": "._train",
    "library_versions": "._train",
    "resolve_device": "._nets",
    "train": "._train",
}


__getattr__, __dir__ = lazy_exports(__name__, _NEEDS_TORCH)

if TYPE_CHECKING:  # the names loaded on first use, as type checkers see them
    from ._checkpoint import CHECKPOINT_SCHEMA, CHECKPOINT_SCHEMA_VERSION, load_predictor, save_predictor
    from ._nets import SequenceNet, resolve_device
    from ._predictor import Predictor, TrainingHistory
    from ._train import fit_network, library_versions, train

__all__ = [
    "write_metrics_json",
    "training_summary",
    "parse_int_list",
    "config_from_sources",
    "MODEL_KINDS",
    "CHECKPOINT_SCHEMA",
    "CHECKPOINT_SCHEMA_VERSION",
    "EvaluationResult",
    "LinearBase",
    "ModelConfig",
    "TrainingOptions",
    "ModelError",
    "Normalisation",
    "Predictor",
    "RunEvaluation",
    "RunSeries",
    "Scores",
    "SequenceNet",
    "SplitIndices",
    "TrainingHistory",
    "base_features",
    "causal_windows",
    "evaluate",
    "fit_network",
    "input_features",
    "library_versions",
    "load_predictor",
    "resolve_device",
    "save_predictor",
    "split_runs",
    "train",
    "COMPENSATION_METHODS",
    "DUAL_LOOP_FORMS",
    "CompensationConfig",
    "CompensationError",
    "CompensationResult",
    "KinematicErrorModel",
    "SinusoidFit",
    "SumErrorModel",
    "check_within_stroke",
    "compensate",
    "estimate_frequency_hz",
    "fit_sinusoid",
    "REFINE_STATUSES",
    "ErrorStats",
    "RefineConfig",
    "RefineError",
    "RefinementResult",
    "check_time_base",
    "detect_period_samples",
    "plant_jacobian",
    "pose_fingerprint",
    "refine_command",
]
