"""Trajectory-error predictors (CNN-GRU, GRU, baselines), training, evaluation, compensation maths.

Reading campaigns and files is the job of :mod:`workflows`; models never imports metrology.

>>> from metro.models import ModelConfig
>>> ModelConfig.for_kind("cnn-gru").gru_units
6
"""

from ._baselines import LinearBase
from ._checkpoint import SCHEMA, SCHEMA_VERSION, load_predictor, save_predictor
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
from ._config import MODEL_KINDS, ModelConfig, config_from_sources, parse_int_list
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
from ._nets import SequenceNet, resolve_device
from ._predictor import Predictor, TrainingHistory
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
from ._train import fit_network, library_versions, train

__all__ = [
    "write_metrics_json",
    "training_summary",
    "parse_int_list",
    "config_from_sources",
    "MODEL_KINDS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "EvaluationResult",
    "LinearBase",
    "ModelConfig",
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
