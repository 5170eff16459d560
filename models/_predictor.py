"""The trained predictor: ``kind`` and ``predict(time_s, commanded) -> (N, 6)``.

Every kind is the sum of an optional regression base (:class:`LinearBase`: offset,
linear) and an optional sequence network: the :class:`~models.SequenceNet` that was
trained and checkpointed, evaluated in PyTorch (:meth:`SequenceNet.predict`):

============  ===================  =====================================
kind          base                 network
============  ===================  =====================================
zero          —                    —
offset        intercept            —
linear        intercept + features —
cnn-gru, gru  —                    on the error (paper)
recommended   intercept + features on the base's residual (if it helps)
============  ===================  =====================================
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import torch

from ._baselines import LinearBase
from ._config import ModelConfig
from ._dataset import Normalisation, causal_windows, input_features
from ._exceptions import ModelError
from ._nets import SequenceNet, frozen, predict_windows, resolve_device


@dataclass(frozen=True)
class TrainingHistory:
    """What happened during training.

    Attributes
    ----------
    train_loss, validation_loss : tuple of float
        Per epoch, in normalised target units (empty for models without a network).
    learning_rate : tuple of float
        Per epoch.
    best_epoch : int
        Epoch (1-based) whose weights were kept; 0 without a network.
    epochs_run : int
    wall_s : float
        Training wall time.
    validation_mae_mm_deg : dict of str to float
        Validation MAE of the final model (``"final position_mm"``, mean over x, y, z, and
        ``"final orientation_deg"``, over alpha, beta, gamma) and, for the recommended model,
        of its base alone (``"base ..."``) and base + network (``"base+net ..."``).
    residual_net_kept : bool
        Recommended model only: whether the residual network lowered the validation MAE
        of the base alone (over the six DOF: the decision; reported per group above).
    """

    train_loss: tuple[float, ...] = ()
    validation_loss: tuple[float, ...] = ()
    learning_rate: tuple[float, ...] = ()
    best_epoch: int = 0
    epochs_run: int = 0
    wall_s: float = 0.0
    validation_mae_mm_deg: dict[str, float] = field(default_factory=dict)
    residual_net_kept: bool = False

    def to_dict(self) -> dict:
        """JSON-friendly mapping.

        Returns
        -------
        dict
        """
        return {"train_loss": list(self.train_loss), "validation_loss": list(self.validation_loss),
                "learning_rate": list(self.learning_rate), "best_epoch": self.best_epoch,
                "epochs_run": self.epochs_run, "wall_s": self.wall_s,
                "validation_mae_mm_deg": dict(self.validation_mae_mm_deg),
                "residual_net_kept": self.residual_net_kept}

    @classmethod
    def from_dict(cls, values: dict) -> TrainingHistory:
        """Inverse of :meth:`to_dict`.

        Returns
        -------
        TrainingHistory
        """
        return cls(train_loss=tuple(values["train_loss"]),
                   validation_loss=tuple(values["validation_loss"]),
                   learning_rate=tuple(values["learning_rate"]), best_epoch=int(values["best_epoch"]),
                   epochs_run=int(values["epochs_run"]), wall_s=float(values["wall_s"]),
                   validation_mae_mm_deg=dict(values["validation_mae_mm_deg"]),
                   residual_net_kept=bool(values["residual_net_kept"]))


@dataclass(frozen=True, eq=False)
class Predictor:
    """A trained trajectory-error predictor (any kind).

    Attributes
    ----------
    config : ModelConfig
    base : LinearBase or None
    net_state : dict of str to torch.Tensor, or None
        The network's exact (float32) state dict, as trained and as checkpointed;
        predictions load it into a :class:`SequenceNet` (CPU, float32).
    input_normalisation, target_normalisation : Normalisation or None
        Network input channels and network target (error or residual) scaling.
    history : TrainingHistory
    seed : int
    training_runs : tuple of str
    versions : dict of str to str
        Library versions at training time.
    config_differences : tuple of str
        Set by :func:`models.load_predictor`: stored config vs the expected one.
    device : str
        Where the network predicts: ``"cpu"`` (default), ``"cuda"`` or ``"auto"`` (CUDA
        when available).  Not saved: the weights are stored on the CPU whatever device
        trained them, so a checkpoint loads on any machine (:meth:`on` moves it).
    """

    config: ModelConfig
    base: LinearBase | None = None
    net_state: dict | None = None
    input_normalisation: Normalisation | None = None
    target_normalisation: Normalisation | None = None
    history: TrainingHistory = field(default_factory=TrainingHistory)
    seed: int = 0
    training_runs: tuple[str, ...] = ()
    versions: dict = field(default_factory=dict)
    config_differences: tuple[str, ...] = ()
    device: str = "cpu"

    def __post_init__(self) -> None:
        net = None
        if self.net_state is not None:
            config = self.config
            net = SequenceNet(config.input_channels, config.conv_filters, config.kernel_size,
                              config.gru_units)
            net.load_state_dict(self.net_state)
            net.requires_grad_(False).eval().to(resolve_device(self.device))
        object.__setattr__(self, "_net", net)
        object.__setattr__(self, "_frozen", None)

    def __getstate__(self) -> dict:
        # the traced module does not pickle (worker processes, Dask): it is traced again on use
        return {**self.__dict__, "_frozen": None}

    def _module(self) -> object:
        """Return the network traced and frozen on first use (:func:`models._nets.frozen`)."""
        if self._frozen is None:
            object.__setattr__(self, "_frozen", frozen(self._net, self.config.window))
        return self._frozen

    def on(self, device: str) -> Predictor:
        """Return the same predictor with its network on ``device`` (``auto``, ``cpu`` or ``cuda``).

        Parameters
        ----------
        device : str

        Returns
        -------
        Predictor
            ``self`` when the device is unchanged.

        Raises
        ------
        ModelError
            ``cuda`` without a CUDA device.
        """
        if device == self.device:
            return self
        return dataclasses.replace(self, device=device)

    @property
    def kind(self) -> str:
        """Model kind (``recommended``, ``cnn-gru``, ``gru``, ``linear``, ``offset``, ``zero``)."""
        return self.config.kind

    @property
    def uses_network(self) -> bool:
        """Whether predictions include a sequence network."""
        return self._net is not None

    def network_windows(self, time_s: np.ndarray, commanded: np.ndarray,
                        dtype: type = np.float64) -> np.ndarray:
        """Normalised causal input windows of the network.

        Parameters
        ----------
        time_s : numpy.ndarray, shape (N,)
        commanded : numpy.ndarray, shape (N, 6)
        dtype : numpy dtype
            Of the windows: the features are normalised in float64 and cast once per
            sample (predictions use the network's float32, 1/T of casting every window).

        Returns
        -------
        numpy.ndarray, shape (N, T, C)
            A read-only strided view.
        """
        features = self.input_normalisation.apply(input_features(time_s, commanded, self.config.inputs))
        return causal_windows(features.astype(dtype, copy=False), self.config.window)

    @property
    def context_samples(self) -> int:
        """How far back a prediction looks: the error at sample i depends on samples i - k ... i.

        The network's window (T samples, plus one where its inputs hold backward-difference
        velocities) and the base's features (one sample back for velocities); the times
        of those samples too.  Compensation re-predicts only the samples whose context
        changed (:func:`models.fixed_point`).
        """
        reach = 0
        if self._net is not None:
            reach = self.config.window - 1 + (self.config.inputs != "pose")
        if self.base is not None and self.base.feature_set not in (None, "pose"):
            reach = max(reach, 1)
        return reach

    def predict(self, time_s: np.ndarray, commanded: np.ndarray,
                rows: np.ndarray | None = None) -> np.ndarray:
        """Predicted pose error (measured − commanded) along a commanded trajectory.

        Parameters
        ----------
        time_s : array_like, shape (N,)
            Strictly increasing sample times in seconds.
        commanded : array_like, shape (N, 6)
            Commanded poses (mm, deg).
        rows : array_like of int, shape (B,), optional
            Predict only at these samples (the windows still come from the whole
            trajectory); default: every sample.

        Returns
        -------
        numpy.ndarray, shape (N, 6) or (B, 6)
            Per DOF: mm for x, y, z and deg for alpha, beta, gamma.
        """
        time_s = np.asarray(time_s, dtype=float).reshape(-1)
        commanded = np.asarray(commanded, dtype=float)
        if commanded.ndim != 2 or commanded.shape[1] != 6 or commanded.shape[0] != time_s.shape[0]:
            raise ModelError(f"predict: expected time_s (N,) and commanded (N, 6), got {time_s.shape} "
                             f"and {commanded.shape}")
        if not (np.isfinite(commanded).all() and np.isfinite(time_s).all()):
            raise ModelError("predict: commanded poses or time_s hold non-finite values")
        if time_s.shape[0] > 1 and np.any(np.diff(time_s) <= 0):
            raise ModelError("predict: time_s does not increase")
        if rows is not None:
            rows = np.asarray(rows, dtype=np.intp).reshape(-1)
        prediction = None
        if self.base is not None:
            base = self.base.predict(time_s, commanded)
            prediction = base if rows is None else base[rows]
        if self._net is not None:
            # the windows are a strided view of the features (cast once to the network's
            # float32): each chunk is copied into the network's input buffer, never the
            # whole (N, T, C) array
            bias = self._net.head.bias
            dtype = np.float64 if bias.dtype == torch.float64 else np.float32
            raw = predict_windows(self._module(), self.network_windows(time_s, commanded, dtype),
                                  bias, rows)
            network = self.target_normalisation.invert(raw)
            prediction = network if prediction is None else prediction + network
        if prediction is None:                                          # neither: a zero model
            prediction = np.zeros_like(commanded if rows is None else commanded[rows])
        return prediction
