"""One-file checkpoints (``torch.save`` of plain data, loaded with ``weights_only=True``).

Layout (schema ``metro-model``, version 1)::

    schema, schema_version, kind, created_utc
    columns (the 6 DOF names), units ("mm,mm,mm,deg,deg,deg")
    config            ModelConfig.to_dict()
    state_dict        network weights (float32 tensors) or None
    base              {feature_set, mean, std, coef} (float64 tensors) or None
    input_normalisation, target_normalisation   {mean, std} or None
    history           TrainingHistory.to_dict()
    seed, training_runs, versions (metro, torch, numpy, scipy)

Predictions of a loaded checkpoint are bit-identical to the saved predictor's.
Checkpoints written before the NumPy training engine was removed carry a
``trainer`` entry in ``config``; it is ignored (the layout is otherwise the same).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from metro.core import POSE_COLUMNS, POSE_UNIT_ATTR, atomic_path, read_input, utc_timestamp

from ._baselines import LinearBase
from ._config import ModelConfig
from ._dataset import Normalisation
from ._exceptions import ModelError
from ._predictor import Predictor, TrainingHistory

CHECKPOINT_SCHEMA = "metro-model"
CHECKPOINT_SCHEMA_VERSION = 1


def _norm_to_dict(norm: Normalisation | None) -> dict | None:
    if norm is None:
        return None
    return {"mean": torch.from_numpy(np.array(norm.mean, dtype=np.float64)),
            "std": torch.from_numpy(np.array(norm.std, dtype=np.float64))}


def _norm_from_dict(values: dict | None) -> Normalisation | None:
    if values is None:
        return None
    return Normalisation(mean=values["mean"].numpy(), std=values["std"].numpy())


def save_predictor(predictor: Predictor, path: str | Path) -> Path:
    """Write a predictor to one checkpoint file, atomically.

    Parameters
    ----------
    predictor : Predictor
    path : str or Path

    Returns
    -------
    Path
    """
    base = None
    if predictor.base is not None:
        base = {"feature_set": predictor.base.feature_set,
                "coef": torch.from_numpy(np.array(predictor.base.coef, dtype=np.float64)),
                "normalisation": _norm_to_dict(predictor.base.normalisation)}
    checkpoint = {
        "schema": CHECKPOINT_SCHEMA, "schema_version": CHECKPOINT_SCHEMA_VERSION, "kind": predictor.kind,
        "created_utc": utc_timestamp(),
        "columns": list(POSE_COLUMNS), "units": POSE_UNIT_ATTR,
        "config": predictor.config.to_dict(),
        "state_dict": predictor.net_state,
        "base": base,
        "input_normalisation": _norm_to_dict(predictor.input_normalisation),
        "target_normalisation": _norm_to_dict(predictor.target_normalisation),
        "history": predictor.history.to_dict(),
        "seed": int(predictor.seed), "training_runs": list(predictor.training_runs),
        "versions": {str(k): str(v) for k, v in predictor.versions.items()},
    }
    path = Path(path)
    with atomic_path(path) as tmp:
        torch.save(checkpoint, tmp)
    return path


def load_predictor(path: str | Path, expected: ModelConfig | None = None, device: str = "cpu") -> Predictor:
    """Load any metro checkpoint (cnn-gru, gru, linear, offset, zero, recommended).

    Parameters
    ----------
    path : str or Path
    expected : ModelConfig, optional
        The configuration the caller expects; the differences between it (default:
        the kind's current defaults) and the stored one are listed in
        ``predictor.config_differences``.
    device : str
        Where the network predicts (``cpu``, ``cuda``, ``auto``); the weights are read
        onto the CPU first, so a model trained on a GPU loads on a CPU-only machine and
        the other way round.

    Returns
    -------
    Predictor
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    try:
        # one read: the hash a command stores as the model's provenance (core.file_sha256)
        # then comes from these bytes, not from a second open
        source = read_input(path)
    except OSError as exc:
        raise ModelError(f"{path}: cannot read the model file ({exc.strerror})") from None
    try:
        checkpoint = torch.load(source.stream(), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means "not a checkpoint"
        raise ModelError(f"{path}: not a metro model checkpoint "
                         f"({type(exc).__name__})") from None
    if not isinstance(checkpoint, dict) or checkpoint.get("schema") != CHECKPOINT_SCHEMA:
        raise ModelError(f"{path}: not a metro model checkpoint (schema field is "
                         f"{checkpoint.get('schema') if isinstance(checkpoint, dict) else None!r})")
    version = checkpoint.get("schema_version")
    if version != CHECKPOINT_SCHEMA_VERSION:
        raise ModelError(f"{path}: schema_version {version!r} is not supported (this metro reads "
                         f"{CHECKPOINT_SCHEMA_VERSION})")
    if list(checkpoint.get("columns", [])) != list(POSE_COLUMNS):
        raise ModelError(f"{path}: field columns = {checkpoint.get('columns')!r}; this metro predicts "
                         f"{', '.join(POSE_COLUMNS)}")
    if checkpoint.get("units") != POSE_UNIT_ATTR:
        raise ModelError(f"{path}: field units = {checkpoint.get('units')!r}; expected "
                         f"{POSE_UNIT_ATTR!r}")
    try:
        stored_config = dict(checkpoint["config"])
        # Checkpoints of metro 0.1.0 record the removed training-engine switch; the
        # weights and everything else are unchanged, so they load as they are.
        stored_config.pop("trainer", None)
        config = ModelConfig.from_dict(stored_config, source=f"{path}: field config")
        base = None
        if checkpoint["base"] is not None:
            stored = checkpoint["base"]
            base = LinearBase(stored["feature_set"], _norm_from_dict(stored["normalisation"]),
                              stored["coef"].numpy())
        history = TrainingHistory.from_dict(checkpoint["history"])
        reference = expected or ModelConfig.for_kind(config.kind)
        predictor = Predictor(
            config=config, base=base, net_state=checkpoint["state_dict"],
            input_normalisation=_norm_from_dict(checkpoint["input_normalisation"]),
            target_normalisation=_norm_from_dict(checkpoint["target_normalisation"]),
            history=history, seed=int(checkpoint["seed"]),
            training_runs=tuple(checkpoint["training_runs"]), versions=dict(checkpoint["versions"]),
            config_differences=tuple(reference.differences(config)), device=device)
    except KeyError as exc:
        raise ModelError(f"{path}: checkpoint misses field {exc.args[0]!r}") from None
    if predictor.net_state is not None and set(predictor.net_state) != _expected_keys(config):
        raise ModelError(f"{path}: field state_dict does not match the {config.kind} network of its "
                         f"config")
    _check_shapes(path, predictor)
    return predictor


def _check_shapes(path: Path, predictor: Predictor) -> None:
    """Refuse coefficients and weights whose shapes do not fit the stored configuration."""
    base = predictor.base
    if base is not None:
        rows = 1 + (len(np.ravel(base.normalisation.mean)) if base.normalisation is not None else 0)
        coef = np.asarray(base.coef)
        if coef.shape != (rows, 6):
            raise ModelError(f"{path}: field base.coef has shape {coef.shape}, expected ({rows}, 6) for "
                             f"its features")
    if predictor.net_state is not None:
        from ._nets import SequenceNet

        config = predictor.config
        net = SequenceNet(config.input_channels, config.conv_filters, config.kernel_size, config.gru_units)
        for key, value in net.state_dict().items():
            got = tuple(predictor.net_state[key].shape)
            if got != tuple(value.shape):
                raise ModelError(f"{path}: field state_dict.{key} has shape {got}, expected "
                                 f"{tuple(value.shape)} for the network of its config")


def _expected_keys(config: ModelConfig) -> set[str]:
    from ._nets import SequenceNet

    net = SequenceNet(config.input_channels, config.conv_filters, config.kernel_size, config.gru_units)
    return set(net.state_dict())
