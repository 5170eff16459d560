"""Training: run-wise data, least-squares bases, and the network training loop.

The paper's protocol is thousands of tiny steps (500 epochs of batch 32), so the
loop is lean: the whole training set is one tensor on the device, an epoch is one
seeded permutation and a split into batches (no DataLoader), the loss is summed on
the device and read once per epoch, Adam is torch's fused implementation, and on
the CPU everything runs on one intra-op thread (the network is too small to split).
The same seed gives the same weights.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
import torch

from metro.core import software_version

from ._baselines import LinearBase
from ._config import ModelConfig, TrainingOptions
from ._dataset import Normalisation, RunSeries, causal_windows, input_features, split_runs
from ._nets import SequenceNet, resolve_device, single_thread
from ._predictor import Predictor, TrainingHistory

_LOSSES = {"mae": torch.nn.functional.l1_loss, "mse": torch.nn.functional.mse_loss}
#: the recommended model's residual network must beat its regression base by this epoch (a fraction
#: of the epochs), or it is dropped there and the remaining epochs are not run
PROBE_FRACTION = 0.2


class TrainingProgress(Protocol):
    """What :func:`train` reports while it works (the CLI prints it on stderr)."""

    def epoch(self, done: int, total: int, train_loss: float, validation_loss: float | None) -> None:
        """Take the epochs done and planned and the epoch's losses (normalised), after each epoch."""

    def note(self, text: str) -> None:
        """Take one line when a decision is made (before the time it saves is spent)."""


def library_versions() -> dict[str, str]:
    """Versions recorded in checkpoints.

    Returns
    -------
    dict of str to str
    """
    import scipy

    return {"metro": software_version(), "torch": str(torch.__version__), "numpy": str(np.__version__),
            "scipy": str(scipy.__version__)}


def as_run_series(runs: Sequence[object]) -> list[RunSeries]:
    """Accept :class:`RunSeries` or ``metrology.RunData`` items.

    Returns
    -------
    list of RunSeries
    """
    return [r if isinstance(r, RunSeries) else RunSeries.from_run_data(r) for r in runs]


def fit_network(config: ModelConfig, train_windows: np.ndarray, train_targets: np.ndarray,
                validation_windows: np.ndarray, validation_targets: np.ndarray, seed: int,
                progress: TrainingProgress | None = None,
                probe: Callable[[np.ndarray], bool] | None = None,
                probe_epochs: int = 0) -> tuple[dict, TrainingHistory]:
    """Train a :class:`SequenceNet` on normalised windows and targets.

    Parameters
    ----------
    config : ModelConfig
        Architecture, protocol and ``device``.
    train_windows : numpy.ndarray, shape (n, T, C)
    train_targets : numpy.ndarray, shape (n, 6)
    validation_windows : numpy.ndarray, shape (m, T, C)
        May be empty (m = 0): then no validation loss and no early stopping.
    validation_targets : numpy.ndarray, shape (m, 6)
    seed : int
        Seeds the initial weights (torch's initialisation) and the batch order.
    progress : TrainingProgress, optional
        Told the losses after every epoch.
    probe : callable, optional
        Called once, after ``probe_epochs`` epochs, with the network's (normalised)
        predictions of the validation targets, shape (m, 6); when it returns False,
        training stops there (the network is not going to be kept).
    probe_epochs : int

    Returns
    -------
    state_dict : dict of str to torch.Tensor
        Weights (float32, on the CPU) of the last epoch, or of the best validation
        epoch with early stopping.
    history : TrainingHistory
    """
    device = resolve_device(config.device)
    loss_fn = _LOSSES[config.loss]

    def load(array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(array), dtype=torch.float32, device=device)

    def weights() -> dict:
        return {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}

    with single_thread(device):
        torch.manual_seed(seed)
        generator = torch.Generator().manual_seed(seed)
        net = SequenceNet(config.input_channels, config.conv_filters, config.kernel_size,
                          config.gru_units).to(device)
        # fused Adam: one kernel updates every parameter (the per-parameter loop's
        # dispatch overhead is most of an optimiser step on a network this small)
        optimizer = torch.optim.Adam(net.parameters(), lr=config.learning_rate, fused=True)
        x_train, y_train = load(train_windows), load(train_targets)
        x_val, y_val = load(validation_windows), load(validation_targets)
        has_validation = validation_windows.shape[0] > 0
        n = train_windows.shape[0]
        train_loss, validation_loss, rates = [], [], []
        best_loss, best_epoch, best_state, stale = float("inf"), 0, None, 0
        start = time.perf_counter()
        for epoch in range(config.epochs):
            rate = config.learning_rate * (config.lr_decay_rate if epoch >= config.lr_decay_epoch else 1.0)
            for group in optimizer.param_groups:
                group["lr"] = rate
            order = torch.randperm(n, generator=generator).to(device)
            total = torch.zeros((), device=device)
            net.train()
            for x_batch, y_batch in zip(x_train[order].split(config.batch_size),
                                        y_train[order].split(config.batch_size), strict=True):
                optimizer.zero_grad(set_to_none=True)
                loss = loss_fn(net(x_batch), y_batch)
                loss.backward()
                optimizer.step()
                total += loss.detach() * x_batch.shape[0]
            train_loss.append(float(total) / n)                # one device sync per epoch
            rates.append(rate)
            if has_validation:
                net.eval()
                with torch.inference_mode():
                    validation_loss.append(float(loss_fn(net(x_val), y_val)))
            if progress is not None:
                progress.epoch(epoch + 1, config.epochs, train_loss[-1],
                               validation_loss[-1] if has_validation else None)
            if probe is not None and has_validation and epoch + 1 == probe_epochs:
                with torch.inference_mode():
                    if not probe(net(x_val).cpu().numpy().astype(np.float64)):
                        break  # the network is not beating the base: the caller drops it
            if config.early_stopping_patience and has_validation:
                if validation_loss[-1] < best_loss:
                    best_loss, best_epoch, stale = validation_loss[-1], epoch + 1, 0
                    best_state = weights()
                else:
                    stale += 1
                    if stale >= config.early_stopping_patience:
                        break
        wall_s = time.perf_counter() - start
        state = best_state if best_state is not None else weights()
    if best_state is None:
        best_epoch = len(train_loss)
    history = TrainingHistory(train_loss=tuple(train_loss), validation_loss=tuple(validation_loss),
                              learning_rate=tuple(rates), best_epoch=best_epoch,
                              epochs_run=len(train_loss), wall_s=wall_s)
    return state, history


def train(runs: Sequence[object], config: ModelConfig | None = None, seed: int = TrainingOptions.seed,
          progress: TrainingProgress | None = None) -> Predictor:
    """Train a predictor of the pose error on whole training runs.

    Parameters
    ----------
    runs : sequence of RunSeries or metrology.RunData
        The training runs (with measured error).  Test runs are not passed here:
        the train/test split is by run; inside these runs the chronological tail
        ``config.validation_fraction`` validates.
    config : ModelConfig, optional
        Defaults to the default kind's (:class:`TrainingOptions`, ``recommended``).
    seed : int
        Seeds the weights' initialisation and the batch order.
    progress : TrainingProgress, optional
        Told the losses after every epoch, and each decision as it is made: the
        recommended model's residual network is kept only when it lowers the
        regression base's validation MAE (:func:`_decision_mae`); this is checked
        after :data:`PROBE_FRACTION` of the epochs too, and a network that has not
        got there is dropped at that point (the other epochs are not run).

    Returns
    -------
    Predictor
    """
    config = config or TrainingOptions().config()
    series = as_run_series(runs)
    split = split_runs(series, config.validation_fraction)
    names = tuple(split.run_names)
    versions = library_versions()
    common = {"config": config, "seed": seed, "training_runs": names, "versions": versions}
    times = [r.time_s for r in series]
    commands = [r.commanded for r in series]
    errors = [r.error for r in series]
    if config.kind == "zero":
        return Predictor(**common)
    base = None
    if config.kind in ("offset", "linear", "recommended"):
        base = LinearBase.fit(times, commands, errors, list(split.train),
                              None if config.kind == "offset" else config.base_features)
    if not config.has_network:
        return Predictor(base=base, **common)

    base_predictions = [base.predict(t, c) if base is not None else np.zeros_like(c)
                        for t, c in zip(times, commands, strict=True)]
    targets = [e - b for e, b in zip(errors, base_predictions, strict=True)]
    features = [input_features(t, c, config.inputs) for t, c in zip(times, commands, strict=True)]
    input_norm = Normalisation.fit(np.concatenate([f[i] for f, i in zip(features, split.train,
                                                                          strict=True)]))
    target_norm = Normalisation.fit(np.concatenate([y[i] for y, i in zip(targets, split.train,
                                                                          strict=True)]))
    windows = [causal_windows(input_norm.apply(f), config.window) for f in features]

    def gather(parts: Sequence[np.ndarray], index: Sequence[np.ndarray]) -> np.ndarray:
        return np.concatenate([p[i] for p, i in zip(parts, index, strict=True)])

    scaled_targets = [target_norm.apply(y) for y in targets]
    recommended = config.kind == "recommended"
    residual = gather(targets, split.validation)      # what the base leaves on the validation data
    verdicts: list[bool] = []

    def helps(scaled_prediction: np.ndarray) -> bool:
        left = residual - target_norm.invert(scaled_prediction)
        verdicts.append(_decision_mae(left) < _decision_mae(residual))
        return verdicts[-1]

    probe = max(1, int(round(PROBE_FRACTION * config.epochs))) if recommended and residual.shape[0] else 0
    if probe and progress is not None:
        progress.note(f"residual network: kept only if it lowers the regression base's validation MAE "
                      f"(mean over the six DOF); checked at epoch {probe} of {config.epochs}, dropped "
                      f"there if it has not")
    state, history = fit_network(config, gather(windows, split.train), gather(scaled_targets, split.train),
                                 gather(windows, split.validation), gather(scaled_targets, split.validation),
                                 seed, progress, probe=helps if probe else None, probe_epochs=probe)
    predictor = Predictor(base=base, net_state=state, input_normalisation=input_norm,
                          target_normalisation=target_norm, history=history, **common)
    validation_error = gather(errors, split.validation)
    if validation_error.shape[0] == 0:
        return predictor
    validation_runs = [(t, c, i) for t, c, i in zip(times, commands, split.validation, strict=True)
                       if i.size]
    with_net = np.concatenate([predictor.predict(t, c)[i] for t, c, i in validation_runs])
    if not recommended:
        return _with_history(predictor, history, _scores("final", with_net, validation_error), kept=False)
    base_only = np.concatenate([base.predict(t, c)[i] for t, c, i in validation_runs])
    scores = {**_scores("base", base_only, validation_error),
              **_scores("base+net", with_net, validation_error)}
    stopped = bool(verdicts) and not verdicts[-1]
    kept = (not stopped
            and _decision_mae(with_net - validation_error) < _decision_mae(base_only - validation_error))
    if not kept:
        # The residual network did not help on held-out data: the recommended
        # model falls back to its regression base instead of adding noise.
        predictor = Predictor(base=base, history=history, **common)
    scores.update(_scores("final", base_only if not kept else with_net, validation_error))
    if progress is not None:
        progress.note(_decision_note(kept, stopped, history.epochs_run, config.epochs, scores))
    return _with_history(predictor, history, scores, kept=kept)


def _decision_note(kept: bool, stopped: bool, epochs_run: int, epochs: int, scores: dict[str, float]) -> str:
    """Return the line that says whether the residual network was kept, and the MAEs that decided."""
    where = f" at epoch {epochs_run} of {epochs}" if stopped else ""
    return (f"residual network {'kept' if kept else 'dropped'}{where}: validation MAE with it "
            f"position {scores['base+net position_mm']:.5f} mm, orientation "
            f"{scores['base+net orientation_deg']:.5f} deg; regression base alone "
            f"{scores['base position_mm']:.5f} mm, {scores['base orientation_deg']:.5f} deg")


def _decision_mae(error: np.ndarray) -> float:
    """Return the keep-or-drop statistic of the residual network: the MAE over the six DOF.

    mm and deg alike: the decision metro has always made (it weighs a DOF by its error's
    size, so the millimetre-sized position errors decide; a per-DOF normalised loss let an
    immaterial 1e-5 deg gain keep a network that made positions worse and extrapolated
    badly, tests/test_models_paper.py); it is never printed as a result: the
    summaries give position and orientation apart (:func:`_scores`).
    """
    return float(np.mean(np.abs(error)))


def _scores(label: str, prediction: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """Return the MAE of position (mean over x, y, z; mm) and of orientation (alpha, beta, gamma; deg)."""
    error = np.abs(prediction - target)
    return {f"{label} position_mm": float(np.mean(error[:, :3])),
            f"{label} orientation_deg": float(np.mean(error[:, 3:]))}


def _with_history(predictor: Predictor, history: TrainingHistory, scores: dict[str, float],
                  kept: bool) -> Predictor:
    history = dataclasses.replace(history, validation_mae_mm_deg=scores, residual_net_kept=kept)
    return dataclasses.replace(predictor, history=history)
