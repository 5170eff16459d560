"""Frozen model and training configuration, from defaults, keyword overrides or TOML.

The defaults of ``cnn-gru`` and ``gru`` are the paper's Table 2 (Zhou et al. 2025):
two Conv1d layers of 3-wide kernels with 6 and 3 filters, a GRU of 6 units, a fully
connected output; Adam with learning rate 0.01, multiplied by 0.1 at epoch 400, 500
epochs, batch 32, MAE loss.  The paper does not state the window length; metro uses
10 samples (2.5 s, a quarter of a 0.1 Hz cycle at 4 Hz).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import tomllib

from ._exceptions import ModelError

MODEL_KINDS: tuple[str, ...] = ("recommended", "cnn-gru", "gru", "linear", "offset", "zero")
"""Model kinds ``metro train --model`` accepts; ``recommended`` is the default."""

NET_KINDS: tuple[str, ...] = ("recommended", "cnn-gru", "gru")
"""Kinds that contain a trained sequence network."""

INPUT_SETS: tuple[str, ...] = ("pose", "pose+velocity")
BASE_FEATURE_SETS: tuple[str, ...] = ("pose", "pose+velocity", "pose+velocity+quadratic")
LOSSES: tuple[str, ...] = ("mae", "mse")
DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda")


@dataclass(frozen=True)
class ModelConfig:
    """Every hyperparameter of a metro error predictor and of its training.

    Build one with :meth:`for_kind` (per-kind defaults), then :meth:`replace` or
    :meth:`from_toml` to change fields; the constructor validates every field.

    Attributes
    ----------
    kind : str
        One of :data:`MODEL_KINDS`.
    window : int
        Samples per input window (causal: the window ends at the predicted sample).
    inputs : str
        Network input channels: ``"pose"`` (6, the paper) or ``"pose+velocity"`` (12).
    conv_filters : tuple of int
        Filters of each Conv1d layer; empty for the plain GRU.
    kernel_size : int
        Conv1d kernel width (samples).
    gru_units : int
        Hidden units of the GRU.
    base_features : str
        Regression features of ``linear`` and of the recommended model's base, one of
        :data:`BASE_FEATURE_SETS` (an intercept is always included).
    learning_rate : float
        Initial Adam learning rate.
    lr_decay_epoch : int
        Epoch at which the learning rate is multiplied by ``lr_decay_rate``.
    lr_decay_rate : float
    epochs : int
    batch_size : int
    loss : str
        ``"mae"`` (the paper) or ``"mse"``.
    validation_fraction : float
        Chronological tail of every training run held out for validation (0.4 = 3:2).
    early_stopping_patience : int
        Stop after this many epochs without a better validation loss; 0 disables it.
        The weights of the best validation epoch are kept either way when it is on.
    device : str
        Where the network trains: ``"auto"`` (CUDA when present), ``"cpu"`` or
        ``"cuda"`` (``metro train --device``); recorded in the checkpoint as provenance,
        the weights themselves are stored on the CPU.
    """

    kind: str = "recommended"
    window: int = 10
    inputs: str = "pose+velocity"
    conv_filters: tuple[int, ...] = ()
    kernel_size: int = 3
    gru_units: int = 6
    base_features: str = "pose+velocity+quadratic"
    learning_rate: float = 0.01
    lr_decay_epoch: int = 400
    lr_decay_rate: float = 0.1
    epochs: int = 500
    batch_size: int = 32
    loss: str = "mae"
    validation_fraction: float = 0.4
    early_stopping_patience: int = 0
    device: str = "auto"

    def __post_init__(self) -> None:
        object.__setattr__(self, "conv_filters", tuple(int(f) for f in self.conv_filters))
        choices = {"kind": MODEL_KINDS, "inputs": INPUT_SETS, "base_features": BASE_FEATURE_SETS,
                   "loss": LOSSES, "device": DEVICES}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ModelError(f"model config: {name} = {getattr(self, name)!r}; expected one of "
                                 f"{', '.join(allowed)}")
        positive = ("window", "kernel_size", "gru_units", "epochs", "batch_size", "lr_decay_epoch")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ModelError(f"model config: {name} must be a positive integer, got {value!r}")
        if any(f < 1 for f in self.conv_filters):
            raise ModelError(f"model config: conv_filters must be positive, got {self.conv_filters}")
        if self.kernel_size % 2 == 0:
            raise ModelError(f"model config: kernel_size must be odd (same padding), got "
                             f"{self.kernel_size}")
        if not 0.0 < self.validation_fraction < 1.0:
            raise ModelError(f"model config: validation_fraction must be in (0, 1), got "
                             f"{self.validation_fraction}")
        if not (self.learning_rate > 0.0 and self.lr_decay_rate > 0.0):
            raise ModelError("model config: learning_rate and lr_decay_rate must be positive")
        if self.early_stopping_patience < 0:
            raise ModelError("model config: early_stopping_patience must be >= 0")

    @classmethod
    def for_kind(cls, kind: str, **overrides: Any) -> ModelConfig:
        """Defaults of one model kind, with optional field overrides.

        ``cnn-gru`` and ``gru`` take the paper's Table 2 with pose-only windows;
        ``linear`` regresses on pose and velocity; ``recommended`` is a regression
        base on pose, velocity and pose products (quadratic) plus a GRU on the
        residual (pose + velocity windows) with the same training protocol.

        Parameters
        ----------
        kind : str
            One of :data:`MODEL_KINDS`.
        **overrides
            Field values that replace the defaults.

        Returns
        -------
        ModelConfig

        Examples
        --------
        >>> ModelConfig.for_kind("cnn-gru").conv_filters
        (6, 3)
        >>> ModelConfig.for_kind("gru", epochs=20).epochs
        20
        """
        if kind not in MODEL_KINDS:
            raise ModelError(f"model kind {kind!r} unknown; expected one of {', '.join(MODEL_KINDS)}")
        defaults: dict[str, Any] = {"kind": kind}
        if kind == "cnn-gru":
            defaults.update(inputs="pose", conv_filters=(6, 3))
        elif kind == "gru":
            defaults.update(inputs="pose", conv_filters=())
        elif kind == "linear":
            defaults.update(base_features="pose+velocity")
        defaults.update(overrides)
        return cls(**defaults)

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "model config") -> ModelConfig:
        """Config from a mapping; unknown keys are refused, naming ``source``.

        Parameters
        ----------
        values : dict
            Field values; ``kind`` selects the per-kind defaults (default ``recommended``).
        source : str
            Where the values came from (a file name), for error messages.

        Returns
        -------
        ModelConfig
        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ModelError(f"{source}: unknown field(s) {', '.join(unknown)}; expected "
                             f"{', '.join(sorted(names))}")
        values = dict(values)
        kind = values.pop("kind", cls.kind)
        try:
            return cls.for_kind(kind, **values)
        except TypeError as exc:
            raise ModelError(f"{source}: {exc}") from None
        except ModelError as exc:
            raise ModelError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path, **overrides: Any) -> ModelConfig:
        """Read a config TOML (fields at top level or under ``[model]``).

        Parameters
        ----------
        path : str or Path
        **overrides
            Values that win over the file (the CLI's explicit options).

        Returns
        -------
        ModelConfig
        """
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ModelError(f"{path}: no such file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ModelError(f"{path}: not valid TOML ({exc})") from None
        values = doc.get("model", doc)
        if not isinstance(values, dict):
            raise ModelError(f"{path}: [model] must be a table")
        return cls.from_dict({**values, **overrides}, source=str(path))

    def replace(self, **changes: Any) -> ModelConfig:
        """Copy with some fields changed (validated again).

        Returns
        -------
        ModelConfig
        """
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON- and TOML-friendly mapping of every field.

        Returns
        -------
        dict
        """
        out = dataclasses.asdict(self)
        out["conv_filters"] = list(self.conv_filters)
        return out

    def differences(self, other: ModelConfig) -> list[str]:
        """Fields where ``other`` differs from this config, as ``name: mine -> other``.

        Parameters
        ----------
        other : ModelConfig

        Returns
        -------
        list of str
        """
        mine, theirs = self.to_dict(), other.to_dict()
        return [f"{k}: {mine[k]!r} -> {theirs[k]!r}" for k in mine if mine[k] != theirs[k]]

    @property
    def has_network(self) -> bool:
        """Whether this kind trains a sequence network."""
        return self.kind in NET_KINDS

    @property
    def input_channels(self) -> int:
        """Channels of the network input (6 for ``pose``, 12 for ``pose+velocity``)."""
        return 6 if self.inputs == "pose" else 12


@dataclass(frozen=True)
class TrainingOptions:
    """What a training run starts from besides the hyperparameters: the kind and the seed.

    ``metro train``, a manifest's ``[plan.model]`` and :func:`train` take these defaults
    (the hyperparameters' defaults are :class:`ModelConfig`'s, per kind), so the same runs
    trained from the CLI and from a manifest that gives no settings get the same weights.

    Attributes
    ----------
    kind : str
        Model kind (:data:`MODEL_KINDS`), the default :class:`ModelConfig`'s.
    seed : int
        Seeds the weights' initialisation and the batch order.

    Examples
    --------
    >>> TrainingOptions().kind, TrainingOptions().seed
    ('recommended', 0)
    """

    kind: str = ModelConfig.kind
    seed: int = 0

    def config(self, **overrides: Any) -> ModelConfig:
        """Return the kind's :class:`ModelConfig` with field overrides."""
        return ModelConfig.for_kind(self.kind, **overrides)


def parse_int_list(text: str, name: str = "value") -> tuple[int, ...]:
    """Parse ``"6,3"`` (or ``"none"`` / ``""`` for no items) into integers.

    Parameters
    ----------
    text : str
    name : str
        Option name for the error message.

    Returns
    -------
    tuple of int

    Examples
    --------
    >>> parse_int_list("6,3"), parse_int_list("none")
    ((6, 3), ())
    """
    text = str(text).strip()
    if text.lower() in ("", "none"):
        return ()
    try:
        return tuple(int(item) for item in text.split(","))
    except ValueError:
        raise ModelError(f"{name} {text!r}: expected comma-separated integers or 'none'") from None


def config_from_sources(toml_path: str | Path | None, overrides: dict[str, Any]) -> ModelConfig:
    """Config from an optional TOML file and explicit overrides (overrides win).

    Parameters
    ----------
    toml_path : str or Path or None
    overrides : dict
        Field values (``kind`` included); without a file, the kind's defaults apply
        (``recommended`` when no kind is given).

    Returns
    -------
    ModelConfig
    """
    if toml_path is not None:
        return ModelConfig.from_toml(toml_path, **overrides)
    return ModelConfig.from_dict(dict(overrides), source="options")
