"""The recommended model decides about its residual network before spending the time (issue #20).

A residual that is pure noise cannot be learnt: the network is checked at
``PROBE_FRACTION`` of the epochs against the regression base's validation MAE and dropped
there, the remaining epochs not run; the rule is told before the first epoch and the
decision when it is made. Scores are position (mm) and orientation (deg) apart."""

from __future__ import annotations

import numpy as np
import pytest

from metro import models
from metro.models import ModelConfig, RunSeries


class _Recorder:
    def __init__(self) -> None:
        self.events: list[tuple] = []

    def epoch(self, done, total, train_loss, validation_loss) -> None:
        self.events.append(("epoch", done, total, train_loss, validation_loss))

    def note(self, text) -> None:
        self.events.append(("note", text))


def _runs(rng, error) -> list[RunSeries]:
    runs = []
    for amplitude in (10.0, 30.0, 50.0):
        time_s = np.arange(200) / 4.0
        commanded = np.zeros((200, 6))
        commanded[:, 0] = amplitude * np.sin(2 * np.pi * 0.1 * time_s)
        runs.append(RunSeries(f"s{amplitude:g}", time_s, commanded, error(commanded, time_s, rng)))
    return runs


def _linear_plus_noise(commanded, time_s, rng):  # noqa: ARG001 - the signature of the error maker
    error = np.zeros_like(commanded)
    error[:, 0] = 0.003 * commanded[:, 0]
    error[:, :3] += rng.uniform(-0.01, 0.01, (commanded.shape[0], 3))
    error[:, 3:] += rng.uniform(-0.001, 0.001, (commanded.shape[0], 3))
    return error


def test_a_network_with_nothing_to_learn_is_dropped_at_the_check_and_the_rest_not_run(rng):
    recorder = _Recorder()
    config = ModelConfig.for_kind("recommended", epochs=60, lr_decay_epoch=50)
    predictor = models.train(_runs(rng, _linear_plus_noise), config, seed=0, progress=recorder)
    notes = [i for i, event in enumerate(recorder.events) if event[0] == "note"]
    epochs = [event for event in recorder.events if event[0] == "epoch"]
    assert notes[0] == 0  # the rule comes before any epoch
    assert "checked at epoch 12 of 60" in recorder.events[0][1]
    assert recorder.events[-1][0] == "note"
    assert recorder.events[-1][1].startswith("residual network dropped at epoch 12 of 60: validation MAE "
                                             "with it position ")
    assert [e[1] for e in epochs] == list(range(1, 13))  # 12 epochs run, not 60
    assert all(e[2] == 60 for e in epochs)
    assert predictor.history.epochs_run == 12
    assert not predictor.history.residual_net_kept
    assert not predictor.uses_network
    scores = predictor.history.validation_mae_mm_deg
    assert set(scores) == {f"{label} {group}" for label in ("base", "base+net", "final")
                           for group in ("position_mm", "orientation_deg")}
    assert scores["final position_mm"] == scores["base position_mm"]
    # an independent reading: uniform +-0.01 mm noise has MAE 0.005 mm; +-0.001 deg: 0.0005 deg
    assert scores["base position_mm"] == pytest.approx(0.005, rel=0.25)
    assert scores["base orientation_deg"] == pytest.approx(0.0005, rel=0.25)
    summary = models.training_summary(predictor)
    assert "12 of 60 epochs in" in summary
    assert "the network was dropped" in summary
    assert "validation MAE (base): position " in summary
    assert " mm, orientation " in summary


def test_the_paper_models_train_every_epoch_and_report_each(rng):
    recorder = _Recorder()
    config = ModelConfig.for_kind("gru", epochs=8, lr_decay_epoch=6)
    predictor = models.train(_runs(rng, _linear_plus_noise), config, seed=0, progress=recorder)
    assert [e[1] for e in recorder.events if e[0] == "epoch"] == list(range(1, 9))
    assert all(e[4] is not None for e in recorder.events if e[0] == "epoch")  # validation loss too
    assert predictor.history.epochs_run == 8
    assert set(predictor.history.validation_mae_mm_deg) == {"final position_mm", "final orientation_deg"}
