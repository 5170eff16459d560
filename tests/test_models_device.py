"""``--device auto|cpu|cuda``: one-line refusal without CUDA, checkpoints that load on any device.

This machine (and CI) has no GPU: the CUDA side itself is not exercised here; what is
tested is that ``auto`` falls back to the CPU, that ``cuda`` is refused in one line
before any work, and that a checkpoint recording a GPU training loads and predicts on
the CPU.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from test_models_cli import _write_campaign
from test_models_inference import _runs

from metro.cli.main import metro
from metro.models import ModelConfig, ModelError, load_predictor, save_predictor, train

no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")


@no_cuda
@pytest.mark.parametrize("command", [
    ["train", "{campaign}", "--runs", "sine_10", "-o", "{tmp}/m.pt", "--epochs", "2"],
    ["evaluate", "{model}", "{campaign}", "--runs", "sine_20"],
    ["compensate", "{model}", "--trajectory", "{trajectory}", "--method", "iterative", "-o", "{tmp}/c.csv"],
    ["reproduce", "prediction", "--epochs", "2", "--cycles", "2"],
])
def test_device_cuda_without_cuda_is_one_line(command, tmp_path, rng):
    campaign = tmp_path / "camp.h5"
    _write_campaign(campaign, rng)
    model = tmp_path / "model.pt"
    save_predictor(train(_runs(rng), ModelConfig.for_kind("linear")), model)
    trajectory = tmp_path / "desired.csv"
    trajectory.write_text("time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg\n0,0,0,600,0,0,0\n"
                          "0.25,1,0,600,0,0,0\n")
    args = [a.format(campaign=campaign, model=model, trajectory=trajectory, tmp=tmp_path) for a in command]
    result = CliRunner().invoke(metro, [*args, "--device", "cuda"])
    assert result.exit_code != 0
    assert result.output.strip().splitlines() == [
        "Error: --device cuda: no CUDA device is available (torch "
        f"{torch.__version__}, {'built without CUDA' if torch.version.cuda is None else 'no GPU visible'})"]
    assert not (tmp_path / "m.pt").exists()
    assert not (tmp_path / "c.csv").exists()


def test_auto_is_the_cpu_without_cuda_and_the_default(rng, tmp_path):
    from metro.models import resolve_device

    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert ModelConfig().device == "auto"
    campaign = tmp_path / "camp.h5"
    _write_campaign(campaign, rng)
    model = tmp_path / "m.pt"
    result = CliRunner().invoke(metro, ["train", str(campaign), "--runs", "sine_10,sine_30", "--model",
                                        "gru", "--epochs", "2", "--lr-decay-epoch", "1", "--no-progress",
                                        "-o", str(model)])
    assert result.exit_code == 0, result.output
    assert load_predictor(model).config.device == "auto"


@no_cuda
def test_a_checkpoint_trained_on_a_gpu_loads_and_predicts_on_the_cpu(rng, tmp_path):
    """Weights are stored on the CPU whatever trained them; the recorded device is only provenance."""
    runs = _runs(rng)
    predictor = train(runs, ModelConfig.for_kind("cnn-gru", epochs=3, lr_decay_epoch=2, device="cpu"), seed=0)
    path = save_predictor(predictor, tmp_path / "cpu.pt")
    checkpoint = torch.load(path, weights_only=True)
    assert all(value.device.type == "cpu" for value in checkpoint["state_dict"].values())
    gpu = tmp_path / "gpu.pt"         # what a GPU machine writes: the same file with device = cuda
    torch.save(dict(checkpoint, config={**checkpoint["config"], "device": "cuda"}), gpu)
    run = runs[0]
    expected = predictor.predict(run.time_s, run.commanded)
    for device in ("cpu", "auto"):
        loaded = load_predictor(gpu, device=device)
        assert loaded.config.device == "cuda"
        np.testing.assert_array_equal(loaded.predict(run.time_s, run.commanded), expected)
    assert predictor.on("cpu") is predictor
    with pytest.raises(ModelError, match="no CUDA device"):
        predictor.on("cuda")
    with pytest.raises(ModelError, match="no CUDA device"):
        load_predictor(path, device="cuda")
