"""models: the fast inference path (traced + frozen module, chunked input buffer) and the thread policy."""

from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch

from metro.models import ModelConfig, Predictor, RunSeries, SequenceNet, _nets, train

FAST = {"epochs": 12, "lr_decay_epoch": 8}


def _runs(rng, amplitudes=(10.0, 30.0, 50.0)):
    runs = []
    for amplitude in amplitudes:
        time_s = np.arange(120) / 4.0
        commanded = np.zeros((time_s.size, 6))
        commanded[:, 0] = amplitude * np.sin(2 * np.pi * 0.1 * time_s)
        commanded[:, 1] = 0.3 * amplitude * np.cos(2 * np.pi * 0.1 * time_s)
        commanded[:, 2] = 600.0
        error = np.zeros_like(commanded)
        error[:, 0] = 0.01 * commanded[:, 0] + 0.02 * np.sign(np.gradient(commanded[:, 0]))
        error[:, 4] = 0.001 * commanded[:, 1]
        noise = rng.normal(0, 0.005, error.shape)
        runs.append(RunSeries(f"r{amplitude:g}", time_s, commanded, error + noise))
    return runs


def _previous_prediction(predictor, time_s, commanded):
    """How predictions were computed before the fast path: the eager module on all windows at once."""
    prediction = np.zeros_like(commanded)
    if predictor.base is not None:
        prediction += predictor.base.predict(time_s, commanded)
    windows = torch.tensor(np.array(predictor.network_windows(time_s, commanded)), dtype=torch.float32)
    with torch.inference_mode():
        raw = predictor._net(windows).double().numpy()
    return prediction + predictor.target_normalisation.invert(raw)


@pytest.mark.parametrize("kind", ["cnn-gru", "gru", "recommended"])
def test_predictions_equal_the_eager_module_within_float32_rounding(kind, rng, monkeypatch):
    """Fixed seed: the traced, frozen module on buffered chunks predicts what the eager module did.

    Tolerance: 1e-6 of the target scale (the network computes in float32; the (B, C, T)
    input layout may pick another convolution kernel, measured differences ~1e-7).
    """
    runs = _runs(rng)
    if kind == "recommended":       # a regression base plus a network on pose + velocity windows
        net = train(runs, ModelConfig.for_kind("gru", inputs="pose+velocity", **FAST), seed=0)
        base = train(runs, ModelConfig.for_kind("linear"), seed=0).base
        predictor = Predictor(config=ModelConfig.for_kind("recommended", **FAST), base=base,
                              net_state=net.net_state, input_normalisation=net.input_normalisation,
                              target_normalisation=net.target_normalisation)
    else:
        predictor = train(runs, ModelConfig.for_kind(kind, **FAST), seed=0)
    assert predictor.uses_network
    test = _runs(rng, (20.0, 40.0))[1]
    expected = _previous_prediction(predictor, test.time_s, test.commanded)
    tolerance = 1e-6 * float(np.max(predictor.target_normalisation.std))
    np.testing.assert_allclose(predictor.predict(test.time_s, test.commanded), expected, rtol=0,
                               atol=tolerance)
    monkeypatch.setattr(_nets, "INFERENCE_CHUNK", 7)          # many chunks and a remainder
    np.testing.assert_allclose(predictor.predict(test.time_s, test.commanded), expected, rtol=0,
                               atol=tolerance)
    np.testing.assert_allclose(predictor.predict(test.time_s[:1], test.commanded[:1]),
                               _previous_prediction(predictor, test.time_s[:1], test.commanded[:1]),
                               rtol=0, atol=tolerance)
    copy = pickle.loads(pickle.dumps(predictor))              # to a worker process, after use
    np.testing.assert_array_equal(copy.predict(test.time_s, test.commanded),
                                  predictor.predict(test.time_s, test.commanded))


def test_frozen_module_is_the_module(rng):
    """The traced and frozen form gives the eager module's outputs for any batch size and layout."""
    torch.manual_seed(0)
    net = SequenceNet(12, (6, 3), 3, 6).eval()
    module = _nets.frozen(net, 10)
    for count in (1, 5, 300):
        windows = torch.tensor(rng.normal(size=(count, 10, 12)), dtype=torch.float32)
        with torch.inference_mode():
            expected = net(windows)
            torch.testing.assert_close(module(windows), expected, rtol=0, atol=1e-6)
            other_layout = windows.transpose(1, 2).contiguous().transpose(1, 2)
            torch.testing.assert_close(module(other_layout), expected, rtol=0, atol=1e-6)


def test_training_runs_on_one_thread_and_restores_the_setting(rng, monkeypatch):
    """A library call sets one intra-op thread once for the whole training and restores the caller's."""
    seen = []
    forward = SequenceNet.forward

    def recording(self, windows):
        seen.append(torch.get_num_threads())
        return forward(self, windows)

    monkeypatch.setattr(SequenceNet, "forward", recording)
    caller = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        predictor = train(_runs(rng), ModelConfig.for_kind("gru", epochs=3, lr_decay_epoch=2, device="cpu"),
                          seed=0)
        assert torch.get_num_threads() == 2                # restored after the library call
        assert seen
        assert set(seen) == {1}                            # every step and validation pass: one thread
        predictor.predict(np.arange(5.0), np.zeros((5, 6)) + 1.0)
        assert torch.get_num_threads() == 2                # inference restores it as well
    finally:
        torch.set_num_threads(caller)


def test_batches_are_shared_among_the_callers_threads_one_intra_op_thread_each(rng, monkeypatch):
    """The caller on 2 threads: a large batch runs as chunks in 2 threads, one intra-op thread each."""
    import threading

    torch.manual_seed(0)
    net = SequenceNet(6, (6, 3), 3, 6).eval()
    windows = rng.normal(size=(600, 10, 6))
    monkeypatch.setattr(_nets, "INFERENCE_CHUNK", 64)
    monkeypatch.setattr(_nets, "PARALLEL_CHUNK", 50)
    serial_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        expected = net.predict(windows)                  # the caller on one thread: one thread
    finally:
        torch.set_num_threads(serial_threads)
    seen = []
    forward = SequenceNet.forward

    def recording(self, batch):
        seen.append((threading.get_ident(), torch.get_num_threads(), batch.shape[0]))
        return forward(self, batch)

    monkeypatch.setattr(SequenceNet, "forward", recording)
    caller = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        got = net.predict(windows)
        assert torch.get_num_threads() == 2              # restored
    finally:
        torch.set_num_threads(caller)
    assert len({ident for ident, _, _ in seen}) == 2
    assert {threads for _, threads, _ in seen} == {1}
    assert sum(size for _, _, size in seen) == 600
    assert max(size for _, _, size in seen) <= 64
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("kind", ["cnn-gru", "recommended", "linear"])
def test_predictions_at_some_rows_and_the_context_they_depend_on(kind, rng):
    """``predict(rows=...)`` gives the full prediction at those rows; a command moved at sample j
    changes the predictions at j ... j + context_samples only (bit for bit elsewhere)."""
    runs = _runs(rng)
    if kind == "recommended":       # a regression base plus a network on pose + velocity windows
        net = train(runs, ModelConfig.for_kind("gru", inputs="pose+velocity", **FAST), seed=0)
        predictor = Predictor(config=ModelConfig.for_kind("recommended", **FAST),
                              base=train(runs, ModelConfig.for_kind("linear"), seed=0).base,
                              net_state=net.net_state, input_normalisation=net.input_normalisation,
                              target_normalisation=net.target_normalisation)
    else:
        predictor = train(runs, ModelConfig.for_kind(kind, **FAST), seed=0)
    expected_reach = {"cnn-gru": 9, "recommended": 10, "linear": 1}[kind]
    assert predictor.context_samples == expected_reach
    test = _runs(rng, (20.0,))[0]
    full = predictor.predict(test.time_s, test.commanded)
    rows = np.array([0, 3, 4, 50, 119])
    tolerance = 1e-6 * float(np.max(predictor.target_normalisation.std)) if predictor.uses_network else 1e-12
    np.testing.assert_allclose(predictor.predict(test.time_s, test.commanded, rows=rows), full[rows],
                               rtol=0, atol=tolerance)
    moved = test.commanded.copy()
    moved[40] += 0.5
    changed = np.any(predictor.predict(test.time_s, moved) != full, axis=1)
    assert not changed[:40].any()
    assert not changed[41 + expected_reach:].any()
    assert changed[40 + expected_reach]                  # the context is not overstated


def test_freezing_does_not_import_the_tracer_check():
    """Freezing skips the tracer's re-run check, whose comparison imports sympy (0.7 s per process)."""
    code = ("import sys, torch\n"
            "from metro.models import SequenceNet, _nets\n"
            "_nets.frozen(SequenceNet(12, (6, 3), 3, 6), 10)\n"
            "print(sorted(m for m in ('sympy', 'torch.distributed.tensor') if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
